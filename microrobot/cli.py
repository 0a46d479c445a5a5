"""Command line: microrobot run | list | bench | analyze | sweep | plot | keys.

Exit codes: 0 success, 1 the simulation failed (diverged / joint limit; outputs
kept), 2 bad input (nothing written).
"""
from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

from microrobot import scenario as scenario_mod
from microrobot.params import ScenarioError, iter_keys


def _load_scenario(args):
    """The scenario named on the command line with its --set values, or None after printing why not."""
    try:
        return scenario_mod.load(args.scenario, scenario_mod.parse_set(args.set or []))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def _cmd_run(args) -> int:
    scenario = _load_scenario(args)
    if scenario is None:
        return 2
    from microrobot.runner import run  # imports numba/mujoco: only once input is known good

    out_dir = Path(args.out) if args.out else Path("runs") / scenario.name
    result = run(scenario, out_dir, record=not args.no_record, spawn=args.spawn,
                 connect_url=args.connect)
    if result.status != "ok":
        print(f"error: {scenario.name}: {result.message}", file=sys.stderr)
        print(f"outputs so far kept in {out_dir}", file=sys.stderr)
        return 1
    print(f"{scenario.name}: {scenario.duration_s:g} s simulated in {result.wall_time_s:.2f} s -> {out_dir}")
    for key, value in result.metrics.items():
        print(f"  {key} = {value:.6g}" if isinstance(value, float) else f"  {key} = {value}")
    return 0


def _cmd_list(args) -> int:
    for name, path in scenario_mod.shipped_scenarios().items():
        try:
            description = tomllib.loads(path.read_text()).get("description", "")
        except tomllib.TOMLDecodeError:
            description = "(unreadable)"
        print(f"{name:28s} {description}")
    return 0


def _cmd_bench(args) -> int:
    from microrobot.bench import BENCH_SCENARIOS, bench_model

    names = [args.model] if args.model else list(BENCH_SCENARIOS)
    for name in names:
        if name not in BENCH_SCENARIOS:
            print(f"error: --model: expected one of {', '.join(BENCH_SCENARIOS)}, got {name!r}", file=sys.stderr)
            return 2
        print(json.dumps(bench_model(name, steps=args.steps)), flush=True)
    return 0


def _cmd_analyze(args) -> int:
    scenario = _load_scenario(args)
    if scenario is None:
        return 2
    if scenario.control.mode != "force":
        print(f"error: {scenario.name}: control.mode: expected \"force\" (analyze linearizes the in-contact "
              f"force loop), got {scenario.control.mode!r}", file=sys.stderr)
        return 2
    from microrobot.control.analysis import report

    print(report(scenario, max_period_s=args.max_period))
    return 0


def _cmd_sweep(args) -> int:
    from microrobot.sweep import parse_vary, sweep

    try:
        vary = parse_vary(args.vary)
        base = scenario_mod.parse_set(args.set or [])
        name = scenario_mod.load(args.scenario, base).name
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out_dir = Path(args.out) if args.out else Path("runs") / f"sweep_{name}"
    try:
        sweep(args.scenario, vary, base, out_dir)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"-> {out_dir / 'sweep.csv'}")
    return 0


def _cmd_plot(args) -> int:
    run_dir = Path(args.run_dir)
    for needed in ("timeseries.csv", "scenario.json"):
        if not (run_dir / needed).is_file():
            print(f"error: {run_dir}: expected a run directory with {needed}", file=sys.stderr)
            return 2
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("error: plot needs matplotlib: pip install -e '.[plot]'", file=sys.stderr)
        return 2
    from microrobot.plot import plot_run

    for path in plot_run(run_dir):
        print(path)
    return 0


def _toml_literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def _cmd_keys(args) -> int:
    """The scenario key reference as a Markdown table (pasted into README)."""
    print("| key | type | unit | default | meaning |")
    print("|---|---|---|---|---|")
    for key, tp, unit, default, doc in iter_keys(scenario_mod.Scenario):
        print(f"| `{key}` | {tp} | {unit} | `{_toml_literal(default)}` | {doc} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="microrobot", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scenario (default: %s)" % scenario_mod.DEFAULT_SCENARIO)
    p.add_argument("scenario", nargs="?", help="scenario file path or shipped scenario name")
    p.add_argument("--out", help="output directory (default: runs/<scenario name>/)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value by dotted key, e.g. axes.x.friction.F_s=1.5 (repeatable)")
    p.add_argument("--no-record", action="store_true", help="write no Rerun recording")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer (gRPC URL)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("list", help="list the shipped scenarios")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("bench", help="per-step cost of the full loop against bare mj_step (JSON lines)")
    p.add_argument("--model", help="benchmark one model only")
    p.add_argument("--steps", type=int, default=200_000, help="physics steps per timing (default 200000)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("analyze", help="linearized in-contact closed-loop poles and stability of a force scenario")
    p.add_argument("scenario", nargs="?", help="scenario file path or shipped scenario name")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.add_argument("--max-period", type=float, default=2e-3,
                   help="largest sample period [s] searched for the stability limit (default 2e-3)")
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("sweep", help="run a scenario over a grid of values; writes sweep.csv")
    p.add_argument("scenario", help="scenario file path or shipped scenario name")
    p.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="a grid axis: dotted key and comma-separated values (repeatable)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.add_argument("--out", help="output directory (default: runs/sweep_<scenario name>/)")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("plot", help="PNG figures of a run in the style of the paper (needs matplotlib)")
    p.add_argument("run_dir", help="a run directory (with timeseries.csv and scenario.json)")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("keys", help="print the scenario key reference (Markdown)")
    p.set_defaults(func=_cmd_keys)

    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
