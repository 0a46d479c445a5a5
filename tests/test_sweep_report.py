"""The sweep report (microrobot/sweeps/report.py): metrics against a grid key's values, variants named as in
sweep.csv, readable distributions of discrete and spread-less values, and rankings that say when they cannot
be told from chance."""
import csv
import re

import numpy as np
import pytest

from microrobot.schema import scenario
from microrobot.sweeps import driver, report, spec as spec_mod
from microrobot.sweeps.store import Store

ONE_KEY = """
name = "one_key"
scenarios = ["openloop_presliding", "{other}"]
[set]
duration_s = 0.3
[grid]
"drive.amplitude_n" = [0.8, 1.0]
[sample]
count = 2
seed = 3
[sample.uniform]
"layout.axes.x.friction.F_c" = {{relative = 0.05}}
[pass]
"x.peak_abs_pos_m" = {{max = 1.3e-5}}  # 0.8 N passes (11 um), 1 N fails (16 um)
"""


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_a_one_key_sweep_reports_each_metric_against_the_keys_values(tmp_path):
    other = tmp_path / "my_presliding.toml"  # a variant given as a file: sweep.csv and report.md name it alike
    other.write_text(scenario.resolve_path("openloop_presliding").read_text()
                     .replace('name = "openloop_presliding"', 'name = "my_presliding"'))
    path = tmp_path / "sweep.toml"
    path.write_text(ONE_KEY.format(other=other.name))
    spec = spec_mod.load(path)
    driver.run_sweep(spec, tmp_path / "out", jobs=1, progress=False)
    md = report.write_report([tmp_path / "out"]).read_text()
    with open(tmp_path / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["variant"] for r in rows} == {"openloop_presliding", "my_presliding"}
    assert {r["scenario"] for r in rows} == {"openloop_presliding", str(other)}
    section = md.split("### `drive.amplitude_n`")[1].split("\n## ")[0]
    assert "vs_drive.amplitude_n.png" in section and (tmp_path / "out" / "vs_drive.amplitude_n.png").is_file()
    table = [_cells(line) for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    head, body = table[0], table[1:]
    assert head[:4] == ["variant", "`drive.amplitude_n` [N]", "cases", "passed"]  # SI: 1 N is no micro-force
    assert len(body) == 4  # 2 variants x 2 values
    col = head.index("`x.peak_abs_pos_m` [um] mean [min, max]")
    for variant in ("openloop_presliding", "my_presliding"):
        for value in ("0.8", "1"):
            line = next(c for c in body if c[0] == variant and c[1] == value)
            cases = [r for r in rows if r["variant"] == variant and float(r["drive.amplitude_n"]) == float(value)]
            vals = np.array([float(r["x.peak_abs_pos_m"]) for r in cases]) * 1e6
            assert line[2] == "2"
            assert line[col] == f"{vals.mean():.4g} [{vals.min():.4g}, {vals.max():.4g}]"
            k = sum(r["passed"] == "1" for r in cases)
            assert line[3].startswith(f"{k}/2")
            assert line[col + 1].startswith(f"{sum(v <= 13.0 for v in vals)}/2")
    # A larger drive moves the stage further: the table's means grow with the value.
    means = [float(next(c for c in body if c[0] == "openloop_presliding" and c[1] == v)[col].split()[0])
             for v in ("0.8", "1")]
    assert means[1] > means[0]
    marks = {c[1]: c[3] for c in body if c[0] == "openloop_presliding"}
    assert marks == {"0.8": "2/2 all pass", "1": "0/2 all fail"}, marks
    assert "| my_presliding |" in md.split("## Per variant")[1]


def _synthetic_store(out, metric_of, n=24, seed=11, text=None):
    """A results store of n cases of one variant with three uniform parameters and metric_of(params, rng)."""
    text = text or """
name = "synthetic"
scenarios = ["v"]
[sample]
count = 24
seed = 1
[sample.uniform]
"a" = {low = 0.0, high = 1.0}
"b" = {low = 0.0, high = 1.0}
"c" = {low = 0.0, high = 1.0}
[pass]
"err_m" = {max = 1.0}
"""
    out.mkdir(parents=True)
    store = Store(out)
    rng = np.random.default_rng(seed)
    try:
        store.set_info(name="synthetic", file="synthetic.toml", text=text)
        for k in range(n):
            values = {"a": float(rng.uniform()), "b": float(rng.uniform()), "c": float(rng.uniform()),
                      "sensors.seed": int(rng.integers(0, 2**31))}
            err = float(metric_of(values, rng))
            case = spec_mod.Case(f"case{k:04d}", k, "v", k, values)
            store.add(case, {"status": "ok", "message": "", "metrics": {"err_m": err}, "wall_s": 0.0}, err <= 1.0)
    finally:
        store.close()


def _verdict(md: str) -> str:
    return next(line for line in md.splitlines() if line.startswith("**v, `err_m`**"))


def test_a_metric_of_pure_noise_cannot_be_told_from_chance(tmp_path):
    _synthetic_store(tmp_path / "noise", lambda v, rng: rng.normal(0.5, 0.1))
    md = report.write_report([tmp_path / "noise"]).read_text()
    verdict = _verdict(md)
    assert report.CHANCE in verdict and "Told from chance" not in verdict, verdict
    assert "`sensors.seed`" not in md.split("## Which parameters matter")[1], "a seed is not ranked"


def test_a_strong_planted_dependence_is_named(tmp_path):
    _synthetic_store(tmp_path / "planted", lambda v, rng: 0.3 + 0.5 * v["b"] + rng.normal(0.0, 0.02))
    md = report.write_report([tmp_path / "planted"]).read_text()
    verdict = _verdict(md)
    assert verdict.split(": ", 1)[1].startswith("Told from chance"), verdict
    named = re.findall(r"`([a-z.]+)` \(rho", verdict)
    assert named == ["b"], verdict


def test_holm_and_the_permutation_test():
    assert report.holm([0.01, 0.04, 0.03]).tolist() == pytest.approx([0.03, 0.06, 0.06])
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(30, 2))
    y = x[:, 0] + 0.01 * rng.normal(size=30)
    rho, p = report.spearman_permutation(x, y, n=999)
    from scipy.stats import spearmanr

    assert rho[0] == pytest.approx(spearmanr(x[:, 0], y)[0]) and rho[1] == pytest.approx(spearmanr(x[:, 1], y)[0])
    assert p[0] == pytest.approx(1 / 1000) and p[1] > 0.05


def test_discrete_and_spreadless_distributions_are_bars_at_integers_and_a_note(tmp_path):
    text = """
name = "synthetic"
scenarios = ["v"]
[sample]
count = 24
seed = 1
[sample.uniform]
"a" = {low = 0.0, high = 1.0}
[pass]
"successes" = {min = 4}
"""
    out = tmp_path / "discrete"
    out.mkdir()
    store = Store(out)
    try:
        store.set_info(name="synthetic", file="synthetic.toml", text=text)
        for k, (variant, successes) in enumerate([("g", 4), ("g", 3), ("g", 4), ("w", 4), ("w", 4), ("w", 4)]):
            case = spec_mod.Case(f"c{k}", k if variant == "g" else 3 + k, variant, k % 3, {"a": 0.1 * k})
            store.add(case, {"status": "ok", "message": "", "metrics": {"successes": successes}, "wall_s": 0.0},
                      successes >= 4)
    finally:
        store.close()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [{"variant": v, "metrics": {"successes": s}} for v, s in [("g", 4), ("g", 3), ("g", 4), ("w", 4),
                                                                     ("w", 4), ("w", 4)]]
    captured = []
    real_subplots = plt.subplots

    def spy(*a, **k):
        fig, ax = real_subplots(*a, **k)
        captured.append(ax)
        return fig, ax

    plt.subplots = spy
    try:
        name, notes = report._distribution_plot(rows, ["g", "w"], "successes", (4, None), tmp_path, plt)
    finally:
        plt.subplots = real_subplots
    ax = captured[0]
    bars = [(round(p.get_x() + p.get_width() / 2, 6), p.get_height()) for p in ax.patches]
    centres = sorted({round(c) for c, _ in bars})
    assert centres == [3, 4], bars  # at the integers, not spread over 3.6 .. 4.4
    assert sorted(h for _, h in bars) == [0, 1, 2, 3]  # g: 1 x 3, 2 x 4; w: 0 x 3, 3 x 4
    assert [t.get_text() for t in ax.get_xticklabels()] == ["3", "4"]
    assert notes == ["- `successes`: w: no spread, all 3 cases 4"]
    md = report.write_report([out]).read_text()
    assert "w: no spread, all 3 cases 4" in md


def test_seed_draws_give_each_sample_its_own_integer_seed_the_same_on_every_variant(tmp_path):
    text = """
scenarios = ["openloop_presliding", "openloop_ripple"]
[sample]
count = 3
seed = 5
[sample.uniform]
"sensors.seed" = {seed = true}
"""
    path = tmp_path / "seeds.toml"
    path.write_text(text)
    cases = spec_mod.load(path).cases()
    seeds = {(c.variant, c.sample): c.values["sensors.seed"] for c in cases}
    assert all(isinstance(v, int) and 0 <= v < spec_mod.SEED_RANGE for v in seeds.values())
    assert [seeds[("openloop_presliding", k)] for k in range(3)] == [seeds[("openloop_ripple", k)] for k in range(3)]
    assert len({seeds[("openloop_presliding", k)] for k in range(3)}) == 3
    path.write_text(text.replace("{seed = true}", "{seed = 1}"))
    with pytest.raises(spec_mod.ScenarioError, match="seed = true"):
        spec_mod.load(path)


def test_a_micro_force_knob_is_shown_in_uN_and_a_value_that_never_touched_says_so(tmp_path):
    """A grid over force.desired_n (tens of uN) beside force metrics in uN: the knob in uN too; the cases of
    one value never touched (first_contact_s None, status ok): their cell says why instead of a bare dash,
    in the grid table and the per-variant table, and the figure is still drawn."""
    text = """
name = "knob"
scenarios = ["v"]
[grid]
"force.desired_n" = [2e-5, 5e-5]
"""
    out = tmp_path / "knob"
    out.mkdir()
    store = Store(out)
    try:
        store.set_info(name="knob", file="knob.toml", text=text)
        for k, f in enumerate((2e-5, 2e-5, 5e-5, 5e-5)):
            case = spec_mod.Case(f"case{k:04d}", k, "v", -1, {"force.desired_n": f})
            touched = f > 3e-5
            store.add(case, {"status": "ok", "message": "", "wall_s": 0.0,
                             "metrics": {"first_contact_s": 0.3 + 0.01 * k if touched else None,
                                         "peak_force_n": 2 * f if touched else 0.0}}, None)
    finally:
        store.close()
    md = report.write_report([out]).read_text()
    section = md.split("### `force.desired_n`")[1].split("\n## ")[0]
    rows = [_cells(line) for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    head, body = rows[0], rows[1:]
    assert head[1] == "`force.desired_n` [uN]"
    assert [c[1] for c in body] == ["20", "50"]
    col = head.index("`first_contact_s` [ms] mean [min, max]")
    assert body[0][col] == "– (none in 2/2: not reached in the run)", body[0]
    assert body[1][col] == "325 [320, 330]", body[1]  # 0.32 and 0.33 s
    per_variant = md.split("## Per variant")[1].split("\n## ")[0]
    assert "(none in 2/4: not reached in the run)" in per_variant
    assert (out / "vs_force.desired_n.png").is_file()
