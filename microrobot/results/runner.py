"""Run one scenario end to end: the task drives the kernel, rows go to files, metrics and the recorder.

Outputs in the run directory (see README): timeseries.parquet (timeseries.csv
with `record.csv`), metrics.json, scenario.json (the validated scenario, --set
applied) and recording.rrd. Rows are written after every kernel call, so a
run that stops on an error keeps everything up to the failure.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from microrobot.results import output
from microrobot.results.rundir import RunDir, RunDirError
from microrobot.schema.params import ScenarioError
from microrobot.schema.scenario import Scenario
from microrobot.kernel.sim import MUJOCO_WARNINGS, Simulation, SimulationError
from microrobot.tasks.drive import RunInterrupted, drive, signals_deferred
from microrobot.tasks.registry import make_task

CHUNK_ROWS = 5000  # rows per kernel call at most: the batch size for files, metrics and Rerun
CHUNK_STEPS = 50_000  # physics steps per kernel call at most (~1 s), so that progress and signals are seen


@dataclasses.dataclass
class RunResult:
    out_dir: Path
    status: str  # "ok", "failed" or "interrupted"
    message: str
    metrics: dict
    wall_time_s: float
    events: list = dataclasses.field(default_factory=list)
    parts: list = dataclasses.field(default_factory=list)  # a task with parts: one dict per part
    summary: dict = dataclasses.field(default_factory=dict)
    ending: str = "done"  # done, simulation, output, internal, SIGINT, SIGTERM: what ended it (the CLI's exit code)
    replaced: str = ""  # the directory held a crashed run (killed outright), which this one replaced: how it ended
    table: str | None = None  # the task's printed table of its results (Task.table), or None


class _Progress:
    """A progress bar with an ETA on stderr (tqdm), shown once a run has taken two seconds and only on
    a terminal. Over the parts for a pick-and-place run (its duration_s is only an upper bound), over
    simulated time otherwise."""

    def __init__(self, name: str, total_s: float, enabled: bool, parts: int = 0):
        self.parts = parts
        self.bar = None
        if enabled:
            from tqdm import tqdm

            total, unit = (parts, "part") if parts else (total_s, "s")
            fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} " + unit + \
                  " simulated [{elapsed}<{remaining}]{postfix}" if not parts else None
            self.bar = tqdm(total=total, desc=name, unit=unit, delay=2.0, disable=None, leave=False,
                            bar_format=fmt, dynamic_ncols=True)

    def update(self, t_s: float, parts_done: int = 0) -> None:
        if self.bar is None:
            return
        if self.parts:
            self.bar.set_postfix_str(f"t = {t_s:.3f} s", refresh=False)
        self.bar.update((parts_done if self.parts else t_s) - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class SetupError(Exception):
    """The run cannot start (the model does not build, the run directory cannot be used): one line, exit 2,
    nothing written."""


def run(scenario: Scenario, out_dir: Path, *, record: bool = True, spawn: bool = False,
        connect_url: str | None = None, progress: bool = True, viewer: str | None = None,
        built=None) -> RunResult:
    """Simulate `scenario`, writing outputs to out_dir.

    Raises SetupError before anything is written if the model does not build or out_dir cannot be
    used. Otherwise never raises for a failed run: whatever ends it (done, a simulation failure, an
    output error such as a full disk, SIGINT or SIGTERM) it returns, and metrics.json says, the
    status ("ok", "failed", "interrupted"), the message and the time reached; the outputs hold whole
    rows up to then and the recording is finalized."""
    s = scenario
    setup_start = time.perf_counter()
    try:
        sim = Simulation(s, built)  # built: a model compiled before for this layout and dt (a sweep's reuse)
    except ScenarioError as exc:  # no gains meet control.tuning = "auto"'s targets
        raise SetupError(str(exc)) from None
    except ValueError as exc:  # MuJoCo's compiler rejected the model
        raise SetupError(f"{s.name}: the model does not build: {exc}") from None
    s = sim.scenario  # with the gains control.tuning = "auto" chose
    sim.load_kernel()
    try:
        task = make_task(s, sim)
    except ScenarioError as exc:  # e.g. a camera where no OpenGL platform exists (robot/camera.py)
        raise SetupError(str(exc)) from None
    names, units = sim.columns, sim.units
    try:
        rundir = RunDir(out_dir)
    except RunDirError as exc:
        raise SetupError(str(exc)) from None
    with rundir:
        result = _run_in(rundir, s, sim, task, names, units, setup_start, record, spawn, connect_url, progress,
                         viewer)
    result.replaced = rundir.replaced["message"] if rundir.replaced else ""
    return result


def _run_in(rundir, s, sim, task, names, units, setup_start, record, spawn, connect_url, progress,
            viewer) -> RunResult:
    out_dir = rundir.path
    status, message, ending = "ok", "", "done"
    warnings_from = len(MUJOCO_WARNINGS)
    internal = None
    writer = recorder = metrics = bar = None
    start = time.perf_counter()
    try:
        output.write_json(out_dir / "scenario.json", dataclasses.asdict(s))
        writer = output.TimeseriesWriter(out_dir, names, units, parquet=s.record.timeseries, csv=s.record.csv)
        if record or spawn or connect_url:
            from microrobot.recording.recorder import Recorder  # the only place rerun is imported

            recorder = Recorder(sim.column_registry, path=(out_dir / "recording.rrd") if record else None,
                                spawn=spawn, connect_url=connect_url, recording_name=s.name, built=sim.built,
                                free_qpos_adr=sim.free_qpos_adr, viewer=viewer,
                                focus_axis=sim.axis_names[sim.force_axis] if sim.force_axis is not None else None)
        metrics = sim.metrics  # fed by the simulation at the physics rate (kernel/metrics.py), not from the rows
        rows = np.empty((CHUNK_ROWS, len(names)))
        # The micro-parts' poses with each row, for the recording only (not in the time series).
        free_rows = np.empty((CHUNK_ROWS, len(sim.free_qpos_adr))) if recorder is not None else None
        logged, parts_logged, images_logged = 0, 0, 0
        part_half = s.layout.parts.size_m / 2
        if recorder is not None:  # the tray's parts, drawn riding the chuck
            for name, pose in task.initial_parts():
                recorder.log_part(0.0, name, pose, part_half)

        t_column = names.index("t")

        def flush(done: np.ndarray) -> None:
            nonlocal logged, parts_logged, images_logged
            # Signals wait until the block is done: a write is never cut between rows.
            with signals_deferred():
                writer.append(done)
                if len(done):  # what a crashed run's directory reports as its last row (rundir.read_status)
                    rundir.note_progress(float(done[-1, t_column]))
                if recorder is not None:
                    recorder.log_rows(done, free_rows[: len(done)])
                    for event in task.events[logged:]:
                        recorder.log_event(event.time_s, event.phase + (f" ({event.reason})" if event.reason else ""))
                    for t, name, pose in task.part_updates[parts_logged:]:
                        recorder.log_part(t, name, pose, part_half)
                    for t, name, image, marks in task.images[images_logged:]:
                        recorder.log_image(t, name, image, marks)
            logged = len(task.events)
            parts_logged = len(task.part_updates)
            images_logged = len(task.images)
            bar.update(sim.time_s, task.parts_done)

        bar = _Progress(s.name, s.duration_s, progress, task.parts_total)
        start = time.perf_counter()
        drive(sim, task, rows, free_rows, on_rows=flush, max_steps_per_call=CHUNK_STEPS)
    except SimulationError as exc:
        status, message, ending = "failed", str(exc), "simulation"
    except KeyboardInterrupt:
        status, message, ending = "interrupted", f"interrupted by SIGINT at t = {sim.time_s:.6g} s", "SIGINT"
    except RunInterrupted as exc:
        status, message, ending = "interrupted", f"interrupted by {exc.signal_name} at t = {sim.time_s:.6g} s", \
            exc.signal_name
    except OSError as exc:  # a full disk, a directory made read-only under us
        status, message, ending = "failed", f"could not write the outputs at t = {sim.time_s:.6g} s: {exc}", "output"
    except Exception as exc:  # a bug: still say in metrics.json how the run ended, then let it surface
        status, message, ending = "failed", f"internal error at t = {sim.time_s:.6g} s: {exc!r}", "internal"
        internal = exc
    wall = time.perf_counter() - start
    with signals_deferred():  # a second Ctrl-C must not cut the record of the first short
        if bar is not None:
            bar.close()
        closing = []
        if recorder is not None:
            if status != "ok":
                recorder.log_event(sim.time_s, message, level="ERROR" if status == "failed" else "WARN")
            try:
                recorder.close()
            except OSError as exc:
                closing.append(f"the recording could not be finalized ({exc})")
        if writer is not None:
            closing += writer.close()
        if closing:
            if status == "ok":
                status, ending = "failed", "output"
            message = "; ".join(([message] if message else []) + closing)
        summary = metrics.result(sim.contact_stats()) if metrics is not None else {}
        events = [e.as_dict() for e in task.events]
        extra = task.results(sim.time_s) or {}  # a task with parts: part by part ("parts", "summary")
        record = {
            "scenario": s.name,
            "status": status,
            "message": message,
            "ending": ending,
            "t_end_s": sim.time_s,
            "steps": sim.step_index,
            "large_steps": sim.large_steps,  # adaptive stepping: how many of the steps were large (kernel/loop.py)
            "stepping": sim.stepping_note,  # adaptive (its large step) or fixed, and why
            "setup_s": start - setup_start,
            "wall_time_s": wall,
            "metrics": summary,
            **extra,
            "contacts": sim.monitor_stats(),
            "contacts_over_run": sim.monitor_stats_over_run(),
            **({"thermal": sim.thermal_stats()} if sim.thermal_stats() is not None else {}),
            "events": events,
            "mujoco_warnings": MUJOCO_WARNINGS[warnings_from:],
            "solver": sim.solver_stats(),
        }
        if record["solver"]["warning"]:
            print(f"warning: {record['solver']['warning']}", file=sys.stderr)
        for w in MUJOCO_WARNINGS[warnings_from:]:
            print(f"warning: MuJoCo: {w}", file=sys.stderr)
        try:
            rundir.write_metrics(output.json_text(record))
        except OSError as exc:
            print(f"error: {out_dir / 'metrics.json'}: could not be written ({exc})", file=sys.stderr)
    if internal is not None:
        raise internal
    return RunResult(out_dir=out_dir, status=status, message=message, metrics=summary, wall_time_s=wall,
                     events=events, parts=extra.get("parts", []), summary=extra.get("summary", {}), ending=ending,
                     table=task.table(extra) if extra else None)
