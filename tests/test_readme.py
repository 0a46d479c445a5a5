"""README and docs document the public interface: every scenario key, every output column, and the
worked example runs as written."""
import re
import tomllib

import pytest

from conftest import REPO, cli, cli_in_process
from microrobot.interface.cli import keys_reference
from microrobot.kernel.columns import (AXIS_COLUMNS, CONTACT_COLUMN, CONTROL_COLUMNS, DESIRED_COLUMN, GRIP_COLUMN,
                                MEASURED_COLUMN, PART_COLUMNS, reference_table)

README = (REPO / "README.md").read_text()


def test_docs_keys_is_the_generated_key_reference():
    assert (REPO / "docs" / "keys.md").read_text() == keys_reference()


def test_every_column_is_documented():
    outputs = (REPO / "docs" / "outputs.md").read_text()
    assert all(f"`A.{c.key}`" in outputs for c in AXIS_COLUMNS + CONTROL_COLUMNS)
    assert all(f"`{c.key}`" in outputs for c in (CONTACT_COLUMN, MEASURED_COLUMN, DESIRED_COLUMN, GRIP_COLUMN,
                                                  *PART_COLUMNS))
    for line in reference_table().splitlines():  # the reference's table is `microrobot columns`, row for row
        assert f"  {line}" in outputs, line


@pytest.mark.xdist_group("pick_and_place_ideal")  # the demo's ideal-sensor run, shared with test_pick_and_place.py
def test_every_metrics_json_key_is_documented(run_scenario):
    """docs/outputs.md describes every key a run writes to metrics.json (a short run of each kind)."""
    import json

    outputs = (REPO / "docs" / "outputs.md").read_text()
    for name, sets in (("openloop_presliding", {"duration_s": 1.0}), ("force_servo_10khz", {"duration_s": 5.5}),
                       ("pick_and_place_gantry", {"sensors.ideal": True})):  # runs other tests make too
        record = json.loads((run_scenario(name, **sets).out_dir / "metrics.json").read_text())
        keys = set(record) | set(record["metrics"]) | set(record.get("summary", {}))
        keys |= {k for p in record.get("parts", []) for k in p}
        keys |= {k for c in record["contacts"].values() for k in c} | set(record["contacts"])
        keys |= {k for e in record["events"] for k in e}
        per_axis = outputs.replace("`A.", "`")  # A.<metric>: documented once for every stage;
        # obstacle_K_tool / _part: once for every obstacle body K (world/obstacles.py)
        keys = {re.sub(r"^obstacle_\d+_", "obstacle_K_", k) for k in keys}
        undocumented = sorted(k for k in keys if f"`{k}`" not in outputs  # _rad for _m on a rotary stage
                              and f"`{k.split('.', 1)[-1]}`" not in per_axis
                              and f"`{k.split('.', 1)[-1].replace('_rad', '_m')}`" not in per_axis)
        assert not undocumented, (name, undocumented)


def test_readme_links_to_files_that_exist():
    for target in re.findall(r"\]\(((?:docs|scenarios|scripts)/[^)#]+)", README):
        assert (REPO / target).exists(), target


def test_readme_gives_the_two_commands_ci_runs():
    ci = (REPO / ".ci" / "run").read_text()
    setup = "python3 -m venv .venv && .venv/bin/pip install -e '.[dev]' && .venv/bin/microrobot run"
    test = ".venv/bin/python -m pytest"
    assert setup in README and test in README
    assert setup in ci and test in ci
    assert "rm -rf" not in ci.replace('rm -rf "$ci"', ""), ".ci/run deletes nothing but its own temporary copy"


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _toml(table: dict, prefix: str = "") -> str:
    import json

    plain = [f"{k} = {json.dumps(v)}" for k, v in table.items() if not isinstance(v, dict)]
    out = ([f"[{prefix}]"] if prefix and plain else []) + plain
    for k, v in table.items():
        if isinstance(v, dict):
            out.append(_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out) + "\n"


def test_the_worked_example_runs_as_written(tmp_path):
    """README's scenario block touches down at 50 uN as written; its layout block builds, and what README
    says of a scenario on it holds (force.axis is required; the paper's gains run the tip into the wafer;
    its third block, the same layout under control.tuning = "auto", settles at 10 kHz and 1 kHz). The first
    command starts as a user's does; the rest run in this process (the same main())."""
    import json

    blocks = re.findall(r"```toml\n(.*?)```", README, re.S)
    scenario, layout_patch = blocks[0], blocks[1]
    (tmp_path / "my_touchdown.toml").write_text(scenario)
    r = cli("run", "my_touchdown.toml", "--no-record", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "runs" / "my_touchdown" / "metrics.json").read_text())["metrics"]
    assert m["settle_time_s"] is not None and abs(m["steady_force_mean_n"] - 50e-6) < 2.5e-6, m

    gantry = tomllib.loads((REPO / "scenarios" / "layouts" / "gantry.toml").read_text())
    (tmp_path / "my_gantry.toml").write_text(_toml(_merge(gantry, tomllib.loads(layout_patch))))
    r = cli_in_process("model", "my_gantry.toml", cwd=tmp_path)
    assert r.returncode == 0 and "zf" in r.stdout, r.stderr
    own = ("--set", 'layout.file="my_gantry.toml"')
    r = cli_in_process("run", "my_touchdown.toml", "--no-record", *own, cwd=tmp_path)
    assert r.returncode == 2 and "force.axis" in r.stderr  # two stages along the approach
    r = cli_in_process("run", "my_touchdown.toml", "--no-record", *own, "--set", 'force.axis="zf"', cwd=tmp_path)
    assert r.returncode == 1 and "collision" in r.stderr and "tip_wafer" in r.stderr, r.stderr

    # ... and under control.tuning = "auto" the fine stage touches down first try, at 10 kHz and 1 kHz.
    fine = blocks[2]
    assert 'tuning = "auto"' in fine and 'file = "my_gantry.toml"' in fine
    (tmp_path / "my_fine_touchdown.toml").write_text(fine)
    for period in ("1e-4", "1e-3"):
        r = cli_in_process("run", "my_fine_touchdown.toml", "--no-record", "--set", f"control.sample_period_s={period}",
                cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        m = json.loads((tmp_path / "runs" / "my_fine_touchdown" / "metrics.json").read_text())["metrics"]
        assert m["settle_time_s"] is not None and abs(m["steady_force_mean_n"] - 50e-6) < 2.5e-6, (period, m)
    r = cli_in_process("analyze", "my_fine_touchdown.toml", cwd=tmp_path)
    assert r.returncode == 0 and "STABLE" in r.stdout and "gains of zf (from auto)" in r.stdout, r.stdout
