"""Command line: microrobot run | list | bench | analyze | sweep | compare | plot | model | view | keys | columns.

Exit codes (README, "Commands"): 0 done; 1 the simulation failed (diverged, joint
limit, crash, MuJoCo instability; outputs kept); 2 bad input or an unusable output
directory (one line, nothing written); 3 the outputs could not be written (a full
disk; what could be written is kept); 130 interrupted by SIGINT (Ctrl-C), 143 by
SIGTERM (outputs kept, metrics.json says "interrupted").
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
from pathlib import Path

from microrobot.schema import scenario as scenario_mod
from microrobot.schema.params import ScenarioError
from microrobot.results.rundir import RunDirError
from microrobot.tasks.table import fmt as _fmt


def _load_scenario(args):
    """The scenario named on the command line with its --set values, or None after printing why not."""
    try:
        return scenario_mod.load(args.scenario, scenario_mod.parse_set(args.set or []))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


EXIT_CODES = {"done": 0, "simulation": 1, "output": 3, "SIGINT": 130, "SIGTERM": 143}
CONNECT_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")


def viewer_executable() -> str | None:
    """The Rerun viewer that came with rerun-sdk (the binary itself, not the venv's bin/rerun wrapper:
    a signal to the wrapper would orphan the viewer), else the one beside this interpreter (a venv's
    bin/, which need not be on PATH), else the one on PATH."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")


def _cmd_run(args) -> int:
    scenario = _load_scenario(args)
    if scenario is None:
        return 2
    if args.connect is not None and (not args.connect.startswith(CONNECT_SCHEMES)
                                     or "://" not in args.connect or not args.connect.split("://", 1)[1]):
        print(f"error: --connect: expected a Rerun gRPC URL ({', '.join(CONNECT_SCHEMES)}...; e.g. "
              f"rerun+http://127.0.0.1:9876/proxy), got {args.connect!r}", file=sys.stderr)
        return 2
    viewer = None
    if args.spawn:
        viewer = viewer_executable()
        if viewer is None:
            print(f"error: --spawn: no Rerun viewer beside {sys.executable} or on PATH (it comes with rerun-sdk; "
                  f"or write the recording and open it with `rerun FILE.rrd`)", file=sys.stderr)
            return 2
    from microrobot.results.runner import SetupError, run  # imports numba/mujoco: input is good
    from microrobot.tasks.drive import RunInterrupted, request_stop

    # Ctrl-C and SIGTERM only ask the run to stop; it stops at its next kernel-call boundary (< 1 s),
    # where nothing is half written, and says so in metrics.json.
    previous = {sig: signal.signal(sig, lambda signum, frame: request_stop(signal.Signals(signum).name))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    out_dir = Path(args.out) if args.out else Path("runs") / scenario.name
    try:
        result = run(scenario, out_dir, record=not args.no_record, spawn=args.spawn, connect_url=args.connect,
                     viewer=viewer)
    except SetupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, RunInterrupted) as exc:  # before the run began: nothing was written
        name = exc.signal_name if isinstance(exc, RunInterrupted) else "SIGINT"
        print(f"interrupted by {name} before the run began; nothing written", file=sys.stderr)
        return EXIT_CODES[name]
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if result.replaced:  # a crashed run there is replaced like any other (a live one refuses)
        print(f"note: {out_dir}: replaced a run that had {result.replaced}", file=sys.stderr)
    if result.status != "ok":
        print(f"{'interrupted' if result.status == 'interrupted' else 'error'}: {scenario.name}: {result.message}",
              file=sys.stderr)
        print(f"outputs so far kept in {out_dir} (metrics.json: status {result.status!r})", file=sys.stderr)
        return EXIT_CODES.get(result.ending, 1)
    t_end = json.loads((out_dir / "metrics.json").read_text())["t_end_s"]
    print(f"{scenario.name}: {t_end:g} s simulated in {result.wall_time_s:.2f} s -> {out_dir}")
    if result.table:
        print(result.table)
        return 0
    metrics = json.loads((out_dir / "metrics.json").read_text())
    for key, value in result.metrics.items():
        print(f"  {key} = {_fmt(value, none='none (not reached in the run)')}")
    for line in _headlines(metrics):
        print(f"  {line}")
    return 0


# The numbers a run of these features is for, printed beside the metrics (metrics.json keeps them all).
HEADLINE_CONTACT_KEYS = ("snap_in_gap_m", "pull_off_force_n")
HEADLINE_THERMAL_KEYS = ("delta_t_k", "tip_wafer_drift_x_m", "tip_wafer_drift_y_m", "tip_wafer_drift_z_m",
                         "drift_per_k_x_m_per_k", "drift_per_k_y_m_per_k", "drift_per_k_z_m_per_k")


def _headlines(metrics: dict) -> list[str]:
    """The adhesion pairs' snap-in and pull-off (contacts.<pair>) and the thermal drift (thermal.*) of a run
    that has them, as `key = value` lines."""
    out = []
    for pair, stats in (metrics.get("contacts") or {}).items():
        for key in HEADLINE_CONTACT_KEYS:
            if isinstance(stats, dict) and key in stats:
                out.append(f"contacts.{pair}.{key} = {_fmt(stats[key], none='none (not seen in the run)')}")
    thermal = metrics.get("thermal") or {}
    for key in HEADLINE_THERMAL_KEYS:
        if key in thermal:
            out.append(f"thermal.{key} = {_fmt(thermal[key], none='none (members with their own histories)')}")
    return out


def _cmd_columns(args) -> int:
    """The time-series column reference as a Markdown table."""
    from microrobot.kernel.columns import reference_table

    print(reference_table())
    return 0


def _cmd_list(args) -> int:
    shipped = scenario_mod.shipped_scenarios()
    width = max(map(len, shipped), default=0)  # one column for any name length
    for name, path in shipped.items():
        try:  # a scenario built on another (base = ...) may take its description from it
            description = str(scenario_mod.read_with_bases(path)[0].get("description", ""))
        except ScenarioError:
            description = "(unreadable)"
        print(f"{name:{width}s}  {description}".rstrip())
    return 0


def _cmd_bench(args) -> int:
    from microrobot.interface.bench import BENCH_SCENARIOS, CYCLE_MODELS, bench_model

    if args.steps < 1:
        print(f"error: --steps: expected an integer >= 1, got {args.steps}", file=sys.stderr)
        return 2
    if args.parts is not None and not 0 <= args.parts <= 10_000:
        print(f"error: --parts: expected an integer in [0, 10000], got {args.parts}", file=sys.stderr)
        return 2
    names = [args.model] if args.model else list(BENCH_SCENARIOS)
    try:
        overrides = scenario_mod.parse_set(args.set or [])
        for name in names:  # a bad value is one line before anything runs
            if name in BENCH_SCENARIOS:
                scenario_mod.load(BENCH_SCENARIOS[name], overrides)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name in names:
        if name not in BENCH_SCENARIOS:
            print(f"error: --model: expected one of {', '.join(BENCH_SCENARIOS)}, got {name!r}", file=sys.stderr)
            return 2
        if name in CYCLE_MODELS and args.parts == 0:
            print("error: --parts: the pick-and-place models need at least 1 part", file=sys.stderr)
            return 2
        print(json.dumps(bench_model(name, steps=args.steps, parts=args.parts, overrides=overrides)), flush=True)
    return 0


ANALYZE_DEFAULT = "robot_touchdown_gantry"  # the robot's force loop (the default run is not a force scenario)


def _cmd_analyze(args) -> int:
    if args.scenario is None:
        args.scenario = ANALYZE_DEFAULT
    scenario = _load_scenario(args)
    if scenario is None:
        return 2
    if scenario.control.mode != "force":
        print(f"error: {scenario.name}: control.mode: expected \"force\" (analyze linearizes the in-contact "
              f"force loop), got {scenario.control.mode!r}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.max_period) and args.max_period >= scenario.dt_s):
        print(f"error: --max-period: expected a finite period >= the scenario's dt_s = {scenario.dt_s:g} s (the "
              f"search runs from dt_s up to it), got {args.max_period!r}", file=sys.stderr)
        return 2
    freqs = args.frequency or []
    limit = 0.5 / scenario.control.sample_period_s
    for f in freqs:
        if not (math.isfinite(f) and 0 < f < limit):
            print(f"error: --frequency: expected a frequency in (0, {limit:g}) Hz (below the Nyquist frequency of "
                  f"the {scenario.control.sample_period_s:g} s control sample), got {f!r}", file=sys.stderr)
            return 2
    from microrobot.design.analysis import report, summary
    from microrobot.design.tuning import bandwidth_line, resolve, source_of

    given = scenario.control
    try:
        scenario, tuning = resolve(scenario)  # control.tuning = "auto": analyze the gains it computes
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    axis = scenario.force_axis
    where = source_of(tuning, axis, f"control.axes.{axis}.gains" if axis in given.axes else "control.gains")
    if args.json:
        out = summary(scenario, max_period_s=args.max_period, frequencies_hz=freqs)
        out["gains_source"] = where
        out["tuned_force_bandwidth_rad_s"] = tuning.force_bandwidth_rad_s if tuning is not None else None
        print(json.dumps(out))
        return 0
    print(report(scenario, max_period_s=args.max_period, frequencies_hz=freqs))
    g = scenario.control.gains_of(axis)
    print(f"  gains of {axis} (from {where}): phi = {g.phi:.6g}, lambda = {g.lambda_:.6g}, eps = {g.eps:.6g}, "
          f"eta = {g.eta:.6g}, k = {g.k:.6g}, K_p = {g.K_p:.6g}, K_i = {g.K_i:.6g}")
    line = bandwidth_line(tuning)
    if line:
        print("  " + line)
    return 0


def _cmd_sweep_file(args) -> int:
    """`microrobot sweep SWEEP_FILE`: a sweep file's cases, in parallel, resumable (sweeps/)."""
    from microrobot.sweeps import driver, spec as spec_mod

    if args.vary or args.set:
        print("error: --vary/--set: a sweep file says what it varies ([grid], [sample], [set]); they go with a "
              "scenario", file=sys.stderr)
        return 2
    if args.jobs is not None and not 1 <= args.jobs <= 256:
        print(f"error: --jobs: expected an integer in [1, 256], got {args.jobs}", file=sys.stderr)
        return 2
    if args.executor == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("error: --executor dask: needs Dask's distributed scheduler: pip install -e '.[distributed]'",
                  file=sys.stderr)
            return 2
    elif args.scheduler:
        print("error: --scheduler: goes with --executor dask", file=sys.stderr)
        return 2
    tls, problem = _tls_options(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        spec = spec_mod.load(Path(args.scenario))
        out_dir = Path(args.out) if args.out else Path("runs") / f"sweep_{spec.name}"
        jobs = args.jobs or min(2, os.cpu_count() or 1)
        result = driver.run_sweep(spec, out_dir, jobs=jobs, executor=args.executor, scheduler=args.scheduler,
                                  tls=tls, all_cases=args.all_cases)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RunDirError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from microrobot.sweeps.store import Store

    store = Store(out_dir)
    _, rows = store.table()
    store.close()
    failed = sum(r["status"] != "ok" for r in rows)
    line = (f"{spec.name}: {len(rows)}/{result.cases} cases in {out_dir / 'results.sqlite'} ({result.ran} run now "
            f"with {jobs} job(s) in {result.wall_s:.1f} s, {result.cases_per_minute:.2f} cases/min; "
            f"{result.skipped} already there; {failed} failed)")
    if spec.criteria:
        passed = sum(r["passed"] == 1 for r in rows)
        line += f"; passed {passed}/{len(rows)}"
    print(line)
    if result.stop is not None:
        print(f"stop rule: {result.stop.summary()}")
    elif spec.stop is not None and args.all_cases:
        print("stop rule: not applied (--all-cases)")
    print(f"-> {out_dir / 'sweep.csv'}; report: microrobot compare {out_dir}")
    if result.recovered:
        print(f"note: {out_dir}: resumed a sweep that had crashed ({result.recovered})", file=sys.stderr)
    if args.scheduler and not args.scheduler.startswith("tls://"):
        print(f"warning: --scheduler {args.scheduler}: tcp:// is neither encrypted nor authenticated: anyone who "
              f"can reach that port can run code as the workers' user (TLS: --tls-ca-file/--tls-cert/--tls-key "
              f"with a tls:// address; docs/sweeps.md)", file=sys.stderr)
    if result.interrupted:
        print(f"interrupted: run the same command again to finish the {result.cases - len(rows)} missing cases",
              file=sys.stderr)
        return 130
    return 0


TLS_OPTIONS = (("tls_ca_file", "--tls-ca-file"), ("tls_cert", "--tls-cert"), ("tls_key", "--tls-key"))


def _tls_options(args):
    """(execute.Tls or None, a one-line problem or None) from --tls-ca-file/--tls-cert/--tls-key and
    --scheduler; the certificates are loaded here, so a bad file is refused before anything is created."""
    given = [flag for attr, flag in TLS_OPTIONS if getattr(args, attr, None)]
    scheme = (args.scheduler or "").split("://", 1)[0] if "://" in (args.scheduler or "") else ""
    if not given:
        if scheme == "tls" and args.executor == "dask":
            import dask

            if dask.config.get("distributed.comm.tls.ca-file", None):  # Dask's own configuration file has them
                return None, None
            return None, (f"--scheduler {args.scheduler}: a tls:// scheduler needs --tls-ca-file, --tls-cert and "
                          f"--tls-key, or Dask's configuration distributed.comm.tls (docs/sweeps.md)")
        return None, None
    if args.executor != "dask":
        return None, f"{given[0]}: goes with --executor dask"
    if len(given) != len(TLS_OPTIONS):
        missing = [flag for attr, flag in TLS_OPTIONS if not getattr(args, attr, None)]
        return None, f"{given[0]}: expected --tls-ca-file, --tls-cert and --tls-key together (missing {', '.join(missing)})"
    if args.scheduler and scheme != "tls":
        return None, f"--scheduler: expected a tls:// address with the TLS options, got {args.scheduler!r}"
    import ssl

    for attr, flag in TLS_OPTIONS:
        path = Path(getattr(args, attr))
        if not path.is_file():
            return None, f"{flag}: expected a PEM file, got {str(path)!r} (no such file)"
    try:
        ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH, cafile=args.tls_ca_file)
    except (ssl.SSLError, OSError, ValueError) as exc:
        return None, f"--tls-ca-file: expected a PEM certificate authority, got {args.tls_ca_file!r} ({exc})"
    try:
        ctx.load_cert_chain(args.tls_cert, args.tls_key)
    except (ssl.SSLError, OSError, ValueError) as exc:
        return None, (f"--tls-cert/--tls-key: expected a PEM certificate and its private key, got {args.tls_cert!r} "
                      f"and {args.tls_key!r} ({exc})")
    from microrobot.sweeps.execute import Tls

    return Tls(args.tls_ca_file, args.tls_cert, args.tls_key), None


def _cmd_sweep(args) -> int:
    from microrobot.sweeps.grid import parse_vary, sweep
    from microrobot.sweeps.spec import is_sweep_file

    if is_sweep_file(args.scenario):
        return _cmd_sweep_file(args)
    if not args.vary:
        print(f"error: {args.scenario}: expected a sweep file (a .toml with scenarios = [...]) or a scenario with "
              "--vary KEY=V1,V2,...", file=sys.stderr)
        return 2
    if args.all_cases:
        print("error: --all-cases: goes with a sweep file that has a [stop] rule (a --vary grid runs every case)",
              file=sys.stderr)
        return 2
    if args.executor != "local" or args.scheduler or any(getattr(args, attr) for attr, _ in TLS_OPTIONS):
        print("error: --executor/--scheduler/--tls-*: go with a sweep file (the --vary grid runs on this machine, "
              "--jobs N in N processes; a sweep file's [grid] runs on a Dask cluster: docs/sweeps.md)",
              file=sys.stderr)
        return 2
    if args.jobs is not None and not 1 <= args.jobs <= 256:
        print(f"error: --jobs: expected an integer in [1, 256], got {args.jobs}", file=sys.stderr)
        return 2
    try:
        vary = parse_vary(args.vary)
        base = scenario_mod.parse_set(args.set or [])
        name = scenario_mod.load(args.scenario, base).name
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out_dir = Path(args.out) if args.out else Path("runs") / f"sweep_{name}"
    try:
        sweep(args.scenario, vary, base, out_dir, jobs=args.jobs or 1)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"-> {out_dir / 'sweep.csv'}")
    return 0


def _cmd_plot(args) -> int:
    run_dir = Path(args.run_dir)
    if not (run_dir / "scenario.json").is_file() or not any(
            (run_dir / f).is_file() for f in ("timeseries.parquet", "timeseries.csv")):
        print(f"error: {run_dir}: expected a run directory with scenario.json and timeseries.parquet (or .csv)",
              file=sys.stderr)
        return 2
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("error: plot needs matplotlib: pip install -e '.[plot]'", file=sys.stderr)
        return 2
    from microrobot.interface.plot import PlotError, plot_run
    from microrobot.results.rundir import read_status

    state = read_status(run_dir)  # "crashed": metrics.json says running, yet no process holds the run
    try:
        paths = plot_run(run_dir)
    except PlotError as exc:
        hint = ""
        if state is not None and state["status"] == "crashed":
            hint = (f" (the run {state['message']}; its Parquet file was never finished: with record.csv = true "
                    f"its timeseries.csv keeps every whole row)")
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    if state is not None and state["status"] in ("crashed", "running"):
        print(f"note: {run_dir}: the run {state['message']}; plotted the rows written", file=sys.stderr)
    for path in paths:
        print(path)
    return 0


def _model_target(args):
    """The scenario a `model`/`view` TARGET names, or None after printing why not."""
    from microrobot.interface import standalone

    try:
        return standalone.target_scenario(args.target, scenario_mod.parse_set(args.set or []))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def _cmd_model(args) -> int:
    from microrobot.interface import standalone

    s = _model_target(args)
    if s is None:
        return 2
    if args.xml is None:
        try:
            print(standalone.summary(s, gains=not standalone.is_layout(args.target)))
        except ScenarioError as exc:  # control.tuning = "auto" found no gains
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    path = Path(args.xml)
    if path.is_dir() or not path.parent.is_dir():
        print(f"error: --xml: expected a file path in an existing directory, got {args.xml!r}", file=sys.stderr)
        return 2
    try:
        standalone.write_xml(s, path)
    except OSError as exc:
        print(f"error: --xml: cannot write {args.xml!r} ({exc.strerror or exc})", file=sys.stderr)
        return 3
    print(f"{path}: layout {s.layout.name}, standalone MJCF (python -c \"import mujoco; "
          f"mujoco.MjModel.from_xml_path('{path}')\")")
    return 0


def _cmd_view(args) -> int:
    from microrobot.interface import standalone

    s = _model_target(args)
    if s is None:
        return 2
    problem = standalone.display_problem()
    if problem is not None:
        print(f"error: view: MuJoCo's viewer needs a display: {problem}. Without one: `microrobot model "
              f"{args.target} --xml robot.xml` writes the model for another machine, and a run's recording "
              "opens in a browser (`rerun --web-viewer --bind 127.0.0.1 runs/NAME/recording.rrd`; from another machine "
              "through ssh -L)", file=sys.stderr)
        return 2
    standalone.view(s)
    return 0


def _cmd_compare(args) -> int:
    try:
        import matplotlib  # noqa: F401
        import SALib  # noqa: F401
    except ImportError:
        print("error: compare needs matplotlib and SALib: pip install -e '.[report]'", file=sys.stderr)
        return 2
    from microrobot.sweeps.report import ReportError, write_report

    try:
        path = write_report([Path(d) for d in args.dirs], Path(args.out) if args.out else None)
    except ReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from microrobot.sweeps.driver import sweep_status

    for d in args.dirs:  # a sweep killed outright, or one still writing: the report holds only what is stored
        state = sweep_status(Path(d))
        if state is not None and state["status"] in ("crashed", "running"):
            print(f"note: {d}: the sweep {state['message']}; the report covers those", file=sys.stderr)
    print(path)
    return 0


def _toml_literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


KEYS_HEADER = """# Scenario keys

Every key of a scenario file, generated by `microrobot keys` (a test keeps this file equal to its
output). `A` stands for a stage name (`x`, `y`, `z`, `theta`, `grip` in the shipped layouts). Keys
under `layout.` may be set in a layout file (without the `layout.` prefix), in the scenario's
`[layout]` table, or with `--set layout....`; the scenario wins over its layout file, `--set` over
both. Units: SI; an axis's units follow its stage kind (m, N on linear stages and the gripper; rad,
N*m on rotary ones).

Note on `F_s`: the paper's Eq. 5 prints `F_s + F_c` inside g(v); its Eq. 19 and the standard LuGre
model use `F_s - F_c`, which is what this simulator implements (with `F_s + F_c` the breakaway
force would be 2.8 N instead of 1.6 N).

`base = "NAME"` (a shipped scenario, or a scenario file, relative paths from the file's directory)
builds a scenario on another: the file holds only the keys that differ; tables merge key by key,
arrays of tables (`[[moves]]`, `[[task.parts]]`, `[[task.sites]]`) replace the base's as a whole,
`name` is not inherited ([scenarios.md](scenarios.md)).

Keys an earlier version had are rejected with a message naming the key that replaces them (for
example `axes.x.mass_kg` -> `layout.axes.x.carriage_mass_kg`, `contact.initial_gap_m` ->
`layout.tool.clearance_m`, `model` -> `layout.file`, `trajectory.*` -> `[[moves]]`).
"""


def keys_reference() -> str:
    """docs/keys.md: the scenario key reference (Markdown)."""
    lines = [KEYS_HEADER, "| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for key, tp, unit, default, doc in scenario_mod.schema_keys():
        lines.append(f"| `{key}` | {tp} | {unit} | `{_toml_literal(default)}` | {doc} |")
    return "\n".join(lines) + "\n"


def _cmd_identify(args) -> int:
    """LuGre and ripple parameters of one axis fitted to identification data (docs/identify.md): one JSON
    object on stdout; --out: the layout's [axes.A.friction] and [axes.A.ripple]; a PNG of data vs model."""
    from microrobot.identification.data import DataError, parse_columns

    if args.mass is not None and not (math.isfinite(args.mass) and args.mass > 0):
        print(f"error: --mass: expected a finite moving mass > 0 [kg, kg*m^2 on a rotary stage], got {args.mass!r}",
              file=sys.stderr)
        return 2
    for option, value in (("--out", args.out), ("--figure", args.figure)):
        if value is not None and (Path(value).is_dir() or not Path(value).resolve().parent.is_dir()):
            print(f"error: {option}: expected a file path in an existing directory, got {value!r}", file=sys.stderr)
            return 2
    try:
        columns = parse_columns(args.columns)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from microrobot.identification.identify import figure, identify

    from microrobot.results.rundir import read_status

    # Run directories among the data killed outright: "crashed" (metrics.json still says "running").
    states = {d: read_status(Path(d)) for d in args.data if Path(d).is_dir()}
    crashed = {d: st for d, st in states.items() if st is not None and st["status"] in ("crashed", "running")}
    try:
        result = identify(args.data, args.axis, args.layout, columns, args.mass)
    except DataError as exc:
        hint = "".join(f" ({d}: the run {st['message']})" for d, st in crashed.items())
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    for d, st in crashed.items():
        print(f"note: {d}: the run {st['message']}; fitted to the rows written", file=sys.stderr)
    if args.out:
        Path(args.out).write_text(result.toml())
    picture = Path(args.figure) if args.figure else (Path(args.out).with_suffix(".png") if args.out
                                                      else Path(f"identify_{args.axis}.png"))
    written = figure(result, picture)
    print(json.dumps(result.as_json(str(written) if written else None), indent=2))
    return 0


def _cmd_keys(args) -> int:
    """The scenario key reference (docs/keys.md) as Markdown."""
    sys.stdout.write(keys_reference())
    return 0


def _versions() -> str:
    """microrobot's version and what a run's numbers depend on (installed distributions; nothing imported)."""
    import platform
    from importlib import metadata

    def v(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"
    return (f"microrobot {v('microrobot')} (mujoco {v('mujoco')}, rerun-sdk {v('rerun-sdk')}, numba {v('numba')}, "
            f"numpy {v('numpy')}, Python {platform.python_version()})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="microrobot", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=_versions(),
                        help="the package's version and those of MuJoCo, Rerun, numba and Python, then exit")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scenario (default: %s)" % scenario_mod.DEFAULT_SCENARIO)
    p.add_argument("scenario", nargs="?", help="scenario file path or shipped scenario name")
    p.add_argument("--out", help="output directory (default: runs/<scenario name>/)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value by dotted key, e.g. layout.axes.x.friction.F_s=1.5 (repeatable)")
    p.add_argument("--no-record", action="store_true", help="write no Rerun recording")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer (gRPC URL)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("list", help="list the shipped scenarios")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("bench", help="per-step cost of the full loop against bare mj_step (JSON lines)")
    p.add_argument("--model", help="benchmark one model only")
    p.add_argument("--steps", type=int, default=200_000, help="physics steps per timing (default 200000)")
    p.add_argument("--parts", type=int, help="micro-parts on the tray (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("analyze", help="linearized in-contact closed-loop poles and stability of a force scenario")
    p.add_argument("scenario", nargs="?", help=f"scenario file path or shipped scenario name (default: {ANALYZE_DEFAULT})")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.add_argument("--max-period", type=float, default=2e-3,
                   help="largest sample period [s] searched for the stability limit (default 2e-3)")
    p.add_argument("--frequency", type=float, action="append", metavar="F",
                   help="add the closed-loop gain and phase from desired to contact force at F [Hz] (repeatable)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with every number of the report (per-frequency values as lists "
                        "aligned with frequency_hz)")
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("sweep", help="run a sweep file's cases in parallel into a results store (resumable); "
                                     "or a scenario over a --vary grid")
    p.add_argument("scenario", help="a sweep file (scenarios/sweeps/), or a scenario file path or shipped name")
    p.add_argument("--vary", action="append", metavar="KEY=V1,V2,...",
                   help="with a scenario: a grid axis, dotted key and comma-separated values (repeatable)")
    p.add_argument("--jobs", type=int, help="worker processes: a sweep file's (default: 2, or the CPU count if "
                   "smaller), a --vary grid's (default: 1)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="sweep file: local processes, or a Dask cluster (pip install -e '.[distributed]')")
    p.add_argument("--scheduler", metavar="ADDRESS", help="with --executor dask: a running scheduler, e.g. "
                                                          "tls://10.0.0.5:8786 (default: a local cluster on 127.0.0.1)")
    p.add_argument("--tls-ca-file", metavar="PEM", help="with --executor dask: Dask TLS, the CA that signed every "
                                                        "certificate (with --tls-cert and --tls-key; docs/sweeps.md)")
    p.add_argument("--tls-cert", metavar="PEM", help="with --executor dask: this side's TLS certificate")
    p.add_argument("--tls-key", metavar="PEM", help="with --executor dask: the private key of --tls-cert")
    p.add_argument("--all-cases", action="store_true",
                   help="sweep file: run every case, not stopping when its [stop] rule is answered")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.add_argument("--out", help="output directory (default: runs/sweep_<scenario name>/)")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("compare", help="a report (report.md with PNG plots) of one or more sweep directories")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep output directories (with results.sqlite)")
    p.add_argument("--out", help="where report.md and its plots go (default: the first DIR)")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("plot", help="PNG figures of a run in the style of the paper (needs matplotlib)")
    p.add_argument("run_dir", help="a run directory (with timeseries.parquet and scenario.json)")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("model", help="the compiled model of a layout or scenario: a summary (bodies, each motor's "
                                     "nominal moved mass, a scenario's gains per axis), or a standalone MJCF file")
    p.add_argument("target", help="a layout (shipped name or file) or a scenario (shipped name or file)")
    p.add_argument("--xml", metavar="FILE", help="write the model as a standalone MJCF file that plain MuJoCo loads")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (repeatable)")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on a layout or scenario (needs a display)")
    p.add_argument("target", help="a layout (shipped name or file) or a scenario (shipped name or file)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a value (repeatable)")
    p.set_defaults(func=_cmd_view)

    p = sub.add_parser("identify", help="fit an axis's LuGre friction and ripple to identification data (JSON)")
    p.add_argument("data", nargs="+", metavar="DATA", help="run directories of the identify_* scenarios, or Parquet/"
                                                          "CSV files with t, A.pos and A.current (or A.f_motor)")
    p.add_argument("--axis", required=True, help="the stage the data are of (the A in the column names)")
    p.add_argument("--layout", help="layout (shipped name or file) for K_f, the moving mass and the values not "
                                    "identified (default: the run directory's, else single_stage)")
    p.add_argument("--out", metavar="FILE.toml", help="write the [axes.A.friction] and [axes.A.ripple] sections")
    p.add_argument("--figure", metavar="FILE.png", help="data against the model (default: FILE of --out with .png, "
                                                        "else identify_A.png; needs matplotlib)")
    p.add_argument("--columns", action="append", metavar="ROLE=NAME,...",
                   help="a logger's column names for the roles t, pos, current, f_motor (e.g. t=time,pos=enc_x)")
    p.add_argument("--mass", type=float, help="moving mass [kg] (default: the layout's compiled model)")
    p.set_defaults(func=_cmd_identify)

    p = sub.add_parser("keys", help="print the scenario key reference (Markdown)")
    p.set_defaults(func=_cmd_keys)

    p = sub.add_parser("columns", help="print the time-series column reference (Markdown)")
    p.set_defaults(func=_cmd_columns)

    # The description lists every command there is (a command added above is listed without editing it).
    parser.description = f"{__doc__.splitlines()[0].split(':')[0]}: microrobot {' | '.join(sub.choices)}."
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # here, not at exit, where a closed pipe could not be caught
        return code
    except BrokenPipeError:  # `microrobot list | head`: the reader left; no traceback for that
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's own flush at exit would fail again
        return 141  # 128 + SIGPIPE, as a shell tool killed by it


if __name__ == "__main__":
    sys.exit(main())
