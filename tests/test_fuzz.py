"""Property-based fuzz of the scenario schema: every generated `--set` either runs (briefly) to an
honest ending or is rejected with exit 2, one line, and no file written. Never a traceback.

Keys come from the schema itself (`microrobot keys`), with stage names filled in, plus unknown and
replaced keys; values are TOML literals of every kind, including integers beyond float range, NaN,
infinities, odd strings, arrays and tables. A run that validates is shortened to 200 steps (a
generated duration_s of years would otherwise take years) and must end with exit 0 or 1 and a
metrics.json saying how it ended.

CI runs a fixed, derandomized set (about 40 s); MICROROBOT_FUZZ_EXAMPLES=N runs N random examples.
"""
import json
import os

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from microrobot.interface import cli
from microrobot.schema import scenario as scenario_mod
from microrobot.schema.params import ScenarioError

BASES = ["openloop_stickslip", "force_servo_10khz", "motion_point_to_point", "robot_touchdown_gantry",
         "pick_and_place_gantry"]
AXES = ["x", "y", "z", "theta", "grip", "q"]
DEFAULTS = {key: default for key, _, _, default, _ in scenario_mod.schema_keys()}
SCHEMA_KEYS = list(DEFAULTS)
EXTRA_KEYS = ["nonsense", "axes.x.mass_kg", "layout.axes.x", "layout", "control", "moves[0]", "layout.axes.x.friction",
              "task.parts[0].slot", "", ".", "a..b", "layout.parts.pull_off_n.finger"]
EXAMPLES = int(os.environ.get("MICROROBOT_FUZZ_EXAMPLES", "0"))

keys = st.one_of(
    st.sampled_from(SCHEMA_KEYS).flatmap(lambda k: st.sampled_from(AXES).map(lambda a: k.replace(".A.", f".{a}."))),
    st.sampled_from(EXTRA_KEYS),
)
numbers = st.one_of(
    st.integers(min_value=-10 ** 450, max_value=10 ** 450).map(str),
    st.integers(min_value=-3, max_value=10 ** 6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(lambda v: repr(v).replace("e+", "e")),
    st.sampled_from(["0", "-0.0", "1e-30", "1e308", "1e-320", "5e-6", "0.002", "2e-5", "1" + "0" * 5000]),
)
scalars = st.one_of(numbers, st.booleans().map(lambda b: "true" if b else "false"),
                    st.text(max_size=12).map(json.dumps), st.text(max_size=12))
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=3).map(lambda v: "[" + ", ".join(v) + "]"),
    st.dictionaries(st.sampled_from(["to", "x", "slot", "site", "kind", "dwell_s"]), scalars, max_size=2)
      .map(lambda d: "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}"),
    st.sampled_from(['[{to = {x = 0.001}}]', '[{kind = "sine", axis = "x", amplitude = 1e-3}]',
                     '[{slot = "0_0", site = "a"}]', '{}', '[]']),
)


def _near_default(key: str):
    """Values a designer might set: the default scaled, or negated (most of them are valid)."""
    d = DEFAULTS.get(key.replace(".x.", ".A.").replace(".y.", ".A.").replace(".z.", ".A.")
                     .replace(".theta.", ".A.").replace(".grip.", ".A.").replace(".q.", ".A."))
    if isinstance(d, bool) or not isinstance(d, (int, float)):
        return values
    return st.sampled_from([0.5, 0.9, 1.1, 2.0, 10.0, -1.0, 0.0]).map(
        lambda f: repr(int(d * f)) if isinstance(d, int) else repr(d * f))


pairs = keys.flatmap(lambda k: st.one_of(_near_default(k), values).map(lambda v: f"{k}={v}"))
sets = st.lists(pairs, min_size=1, max_size=3)


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _shortened(base: str, items: list[str]) -> list[str] | None:
    """The same --set items with the run cut to 200 steps if it validates, else None (rejected)."""
    try:
        s = scenario_mod.load(base, scenario_mod.parse_set(items))
    except ScenarioError:
        return None
    if s.n_steps <= 200:
        return items
    return items + [f"duration_s={repr(200 * s.dt_s)}"]


@settings(max_examples=EXAMPLES or 60, derandomize=not EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(base=st.sampled_from(BASES), items=sets)
def test_every_generated_set_runs_or_is_one_line_exit_2(tmp_path_factory, capsys, base, items):
    root = tmp_path_factory.mktemp("fuzz")
    out = root / "run"
    capsys.readouterr()
    short = _shortened(base, items)
    args = ["run", base, "--no-record", "--out", str(out)]
    for item in (short if short is not None else items):
        args += ["--set", item]
    code = cli.main(args)  # an uncaught exception here fails the test: never a traceback
    err = capsys.readouterr().err
    event(f"exit {code}")
    if short is None:
        assert code == 2, (items, err)
        assert len(err.strip().splitlines()) == 1 and err.startswith("error: "), (items, err)
        assert _files(root) == [], items  # nothing written
        return
    if code == 2:  # valid, yet the run could not start (the model does not build): still one line
        assert len(err.strip().splitlines()) == 1 and _files(root) == [], (items, err)
        return
    assert code in (0, 1), (items, code, err)
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == ("ok" if code == 0 else "failed"), (items, m["message"])
    assert (code == 0) == (m["message"] == ""), (items, m["message"])


@pytest.mark.parametrize("item", ["duration_s=1" + "0" * 400, "duration_s=1" + "0" * 5000,
                                  "moves=[{to={x=1" + "0" * 400 + "}}]", "layout.parts.rows=" + "1" + "0" * 30])
def test_the_edges_found_by_hand_are_rejected_in_one_line(capsys, tmp_path, item):
    base = "robot_corners_gantry" if "moves" in item or "parts" in item else "openloop_stickslip"
    assert cli.main(["run", base, "--out", str(tmp_path / "run"), "--set", item]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and not any(tmp_path.iterdir())
