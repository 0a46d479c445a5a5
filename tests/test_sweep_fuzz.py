"""Property-based fuzz of sweep files, as tests/test_fuzz.py does for scenarios: every generated sweep
file either runs (briefly) to a results store, or is rejected with exit 2, one line naming the file,
and nothing created. Never a traceback.

Files are built from the sweep schema (spec.py: scenarios, set, grid, sample, pass, stop, keep_runs, name)
with good and bad values of every kind (unknown keys, wrong types, empty arrays, ranges with huge or
zero counts, non-finite numbers, patterns that match nothing, unknown metrics). The bases are fast
open-loop and motion scenarios whose runs [set] cuts to a few hundred steps, and a file that would
make more than MAX_RUN cases is checked for validity without running it.

CI runs a fixed, derandomized set (about 30 s); MICROROBOT_FUZZ_EXAMPLES=N runs N random examples.
"""
import json
import os

from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from microrobot.interface import cli
from microrobot.schema.params import ScenarioError
from microrobot.sweeps import spec as spec_mod

EXAMPLES = int(os.environ.get("MICROROBOT_FUZZ_EXAMPLES", "0"))
MAX_RUN = 4  # cases a generated file may run (more: validated only)
SHORT = 'duration_s = 0.004\n'  # 400 steps of the open-loop bench

BASES = ["openloop_presliding", "openloop_ripple", "motion_point_to_point", "no_such_scenario", "missing.toml", ""]
NUMERIC_KEYS = ["drive.amplitude_n", "drive.frequency_hz", "layout.axes.x.friction.F_c", "layout.axes.x.friction.sigma_0",
                "control.gains.K_p", "uncertainty.scale", "sensors.encoder_resolution_m", "sensors.seed"]
KEYS = NUMERIC_KEYS + ["bogus.key", "layout.axes.q.friction.F_c", "control.mode", "name", "", "a..b", "layout"]
PATTERNS = ["layout.axes.*.friction.F_[cs]", "layout.axes.x.friction.sigma_0", "drive.amplitude_n", "nothing.*", "*",
            "[", "layout.axes.*.ripple.A_r1"]
METRICS = ["x.peak_abs_pos_m", "x.rms_error_m", "max_force_n", "no_such_metric", ""]

toml_str = st.text(max_size=8).map(json.dumps)
numbers = st.one_of(
    st.sampled_from(["0", "1", "-1", "0.5", "1.0", "2", "1e-3", "1e308", "-0.0", "1" + "0" * 30]),
    st.floats(allow_nan=True, allow_infinity=True).map(lambda v: repr(v).replace("e+", "e")),
    st.integers(min_value=-3, max_value=10 ** 7).map(str),
)
scalars = st.one_of(numbers, st.booleans().map(lambda b: "true" if b else "false"), toml_str)
arrays = st.lists(scalars, max_size=3).map(lambda v: "[" + ", ".join(v) + "]")


def inline(d: dict) -> str:
    return "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}"


ranges = st.fixed_dictionaries({"from": numbers, "to": numbers, "count": st.sampled_from(
    ["1", "2", "3", "0", "-1", "1.5", "true", "1" + "0" * 12, "1" + "0" * 30])},
    optional={"log": st.sampled_from(["true", "false", "1"])}).map(inline)
grid_values = st.one_of(
    st.lists(st.sampled_from(["0.8", "1.0", "1.2", "0.9"]), min_size=1, max_size=2).map(lambda v: "[" + ", ".join(v) + "]"),
    arrays, ranges,
    st.lists(numbers, max_size=3).map(lambda v: "{scale = [" + ", ".join(v) + "]}"),
    scalars, st.just("{}"), st.just("{scale = 2}"),
)
distributions = st.one_of(
    st.sampled_from(["0.05", "0.5", "0", "1", "2", "-0.1", "nan"]).map(lambda r: f"{{relative = {r}}}"),
    st.tuples(numbers, numbers).map(lambda ab: f"{{low = {ab[0]}, high = {ab[1]}}}"),
    st.just("{seed = true}"), scalars, st.just("{}"),
)
bounds = st.one_of(
    st.fixed_dictionaries({}, optional={"min": numbers, "max": numbers}).map(inline),
    st.just("{under = 1}"), scalars,
)


def q(key: str) -> str:
    return json.dumps(key)


def mostly(draw, good, bad, odds: int = 4):
    """A good value `odds - 1` times in `odds`, else a bad one (most generated files should run)."""
    return draw(good) if draw(st.integers(0, odds - 1)) else draw(bad)


good_grid = st.one_of(
    st.lists(st.sampled_from(["0.8", "1.0", "1.2"]), min_size=1, max_size=2, unique=True)
      .map(lambda v: "[" + ", ".join(v) + "]"),
    st.sampled_from(["{from = 0.8, to = 1.0, count = 2}", "{scale = [0.9, 1.1]}", "{scale = [1.0]}"]))
good_dist = st.sampled_from(["{relative = 0.05}", "{low = 1.8e5, high = 2.2e5}", "{relative = 0.5}"])
good_bound = st.sampled_from(["{max = 1.0}", "{min = 0.0}", "{min = -1, max = 1e-9}"])


@st.composite
def sweep_files(draw) -> str:
    lines = []
    if draw(st.integers(0, 3)) == 0:
        lines.append(f"name = {draw(st.one_of(st.just(json.dumps('fuzz')), toml_str, numbers))}")
    scenarios = mostly(draw, st.lists(st.sampled_from(BASES[:3]), min_size=1, max_size=2, unique=True).map(json.dumps),
                       st.one_of(st.lists(st.sampled_from(BASES), max_size=2).map(json.dumps), scalars,
                                 st.just("[1, 2]")))
    lines.append(f"scenarios = {scenarios}")
    if draw(st.integers(0, 9)) == 0:
        lines.append(f"{draw(st.sampled_from(['bogus_top', 'keep_runs', 'description']))} = {draw(scalars)}")
    # [set]: the run made short (no generated key sets duration_s or dt_s), and maybe more keys
    set_lines = [SHORT]
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=1 if draw(st.integers(0, 2)) == 0 else 0)):
        set_lines.append(f"{q(key)} = {draw(st.one_of(scalars, arrays))}")
    lines.append("[set]\n" + "\n".join(set_lines))
    grid = list(dict.fromkeys(mostly(draw, st.sampled_from(NUMERIC_KEYS[:3]), st.sampled_from(KEYS))
                              for _ in range(draw(st.sampled_from([0, 1, 1, 2])))))
    if grid:
        lines.append("[grid]\n" + "\n".join(f"{q(k)} = {mostly(draw, good_grid, grid_values)}" for k in grid))
    if draw(st.booleans()):
        count = mostly(draw, st.sampled_from(["1", "2"]), st.sampled_from(["0", "-1", "1.5", "true", "1" + "0" * 7]))
        sample = [f"count = {count}"]
        if draw(st.booleans()):
            sample.append(f"seed = {mostly(draw, st.sampled_from(['0', '7', '2026']), st.one_of(numbers, toml_str))}")
        if draw(st.integers(0, 9)) == 0:
            sample.append(f"bogus = {draw(scalars)}")
        uniform = list(dict.fromkeys(mostly(draw, st.sampled_from(PATTERNS[:3]), st.sampled_from(PATTERNS))
                                     for _ in range(draw(st.integers(1, 2)))))
        lines.append("[sample]\n" + "\n".join(sample))
        if draw(st.integers(0, 5)):
            lines.append("[sample.uniform]\n" + "\n".join(f"{q(p)} = {mostly(draw, good_dist, distributions)}"
                                                           for p in uniform))
    criteria = [mostly(draw, st.sampled_from(METRICS[:2]), st.sampled_from(METRICS)) for _ in range(draw(st.integers(0, 1)))]
    if criteria:
        lines.append("[pass]\n" + "\n".join(f"{q(m)} = {mostly(draw, good_bound, bounds)}" for m in criteria))
    if draw(st.integers(0, 3)) == 0:  # a stop rule (stopping.py)
        metric = q(mostly(draw, st.sampled_from(METRICS[:2]), st.sampled_from(METRICS)))
        stop = [mostly(draw, st.sampled_from([f"compare = [{metric}]", f"half_width = {{{metric} = 1e-6}}"]),
                       st.sampled_from([f"compare = {metric}", "compare = []", f"half_width = {{{metric} = -1}}",
                                        f"compare = [{metric}]\nhalf_width = {{{metric} = 1.0}}", ""]))]
        for key, good, bad in (("test", '"t"', '"ks"'), ("alpha", "0.05", "1.5"), ("min_samples", "2", "0"),
                               ("round", "1", "2.5"), ("bogus", None, "1")):
            if draw(st.integers(0, 2)) == 0:
                stop.append(f"{key} = {mostly(draw, st.just(good), st.just(bad)) if good else bad}")
        lines.append("[stop]\n" + "\n".join(stop))
    return "\n".join(lines) + "\n"


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


# Found by this fuzz, kept: a range of 1e12 values (a 7 TiB array), a grid or samples that repeat a
# case (stored once: "1/2 cases"), the same scenario twice, more cases than MAX_CASES from samples,
# a scenario file that does not exist (the error named it, not the sweep file), a [set] value that
# breaks a cross-check of the base (F_c above the base's F_s: the error named the base), a drive
# of 1e308 Hz (a traceback in the metrics), an integer beyond SQLite's 64 bits (a traceback in the store).
FOUND = ['scenarios = ["openloop_presliding"]\n[set]\n' + SHORT +
         '[grid]\n"drive.amplitude_n" = {from = 0, to = 1, count = 1000000000000}\n',
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT +
         '[grid]\n"drive.amplitude_n" = {from = 0, to = 0, count = 2}\n',
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '[grid]\n"drive.amplitude_n" = [1.0, 1]\n',
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '[sample]\ncount = 2\n',
         'scenarios = ["openloop_presliding", "openloop_presliding"]\n[set]\n' + SHORT,
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '[sample]\ncount = 100000000000000\n'
         '[sample.uniform]\n"drive.amplitude_n" = {relative = 0.1}\n',
         'scenarios = ["missing.toml"]\n[set]\n' + SHORT,
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '"layout.axes.x.friction.F_c" = 2.0\n',
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '"drive.frequency_hz" = 1e308\n',
         'scenarios = ["openloop_presliding"]\n[set]\n' + SHORT + '"drive.amplitude_n" = 1' + '0' * 30 + '\n']


@settings(max_examples=EXAMPLES or 40, derandomize=not EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=sweep_files())
@example(text=FOUND[0]).via("found")
@example(text=FOUND[1]).via("found")
@example(text=FOUND[2]).via("found")
@example(text=FOUND[3]).via("found")
@example(text=FOUND[4]).via("found")
@example(text=FOUND[5]).via("found")
@example(text=FOUND[6]).via("found")
@example(text=FOUND[7]).via("found")
@example(text=FOUND[8]).via("found")
@example(text=FOUND[9]).via("found")
def test_every_generated_sweep_file_runs_or_is_one_line_exit_2(tmp_path_factory, capsys, text):
    root = tmp_path_factory.mktemp("sweepfuzz")
    path = root / "sweep.toml"
    path.write_text(text)
    out = root / "out"
    try:  # would it run more than a few cases? Then check that it is valid, but do not run it.
        n = len(spec_mod.load(path).cases())
    except ScenarioError:
        n = 0
    if n > MAX_RUN:
        event("valid, not run")
        return
    capsys.readouterr()
    code = cli.main(["sweep", str(path), "--out", str(out), "--jobs", "1"])  # a traceback fails the test
    captured = capsys.readouterr()
    event(f"exit {code}")
    if code == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (text, captured.err)
        assert str(path) in lines[0] or "--" in lines[0], (text, lines[0])  # names the file (or the option)
        assert _files(root) == ["sweep.toml"], (text, _files(root))  # nothing created
        return
    assert code == 0, (text, code, captured.err)
    assert (out / "results.sqlite").is_file() and (out / "sweep.csv").is_file(), text
    assert f"{n}/{n} cases" in captured.out, (text, captured.out)
