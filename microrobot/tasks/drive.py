"""Driving a run: the kernel between events, the task at them; stopping on SIGINT / SIGTERM between
kernel calls (RunInterrupted, request_stop, signals_deferred: the CLI's handlers and the sweeps use them)."""
from __future__ import annotations

import contextlib
import signal
import threading

import numpy as np

from microrobot.kernel.loop import END, EVENT


def drive(sim, task, rows: np.ndarray, free_rows: np.ndarray | None = None, on_rows=None,
          max_steps_per_call: int = 200_000) -> None:
    """Run `sim` to the end of its run under `task`: the kernel between events, the task at them.

    After every kernel call, on_rows(rows written) if given (the rows buffer is then reused).
    Raises SimulationError as Simulation.run_until does, after on_rows has seen the rows before it.
    """
    _stop_request[0] = None
    task.start(sim)
    while True:
        with signals_deferred():  # SIGINT / SIGTERM land between kernel calls, never inside one's bookkeeping
            try:
                status = sim.run_until(rows, free_rows, max_steps_per_call)
            finally:
                if on_rows is not None:
                    on_rows(rows[: sim.rows_written])
        _check_stop()  # a stop asked for by the CLI's signal handlers (request_stop)
        if status == EVENT:
            task.on_event(sim)
        elif status == END:
            return


class RunInterrupted(BaseException):
    """The run was asked to stop (SIGINT, SIGTERM). A BaseException, as KeyboardInterrupt is: libraries
    that catch Exception (Rerun logs and swallows those) let it by."""

    def __init__(self, signal_name: str):
        super().__init__(signal_name)
        self.signal_name = signal_name


_stop_request: list[str | None] = [None]  # set by a signal handler, acted on by drive() between kernel calls


def request_stop(signal_name: str) -> None:
    """Ask the running drive() to stop at its next kernel-call boundary (safe in a signal handler: it
    only sets a flag, so the stop is raised in one known place, never inside a library's call)."""
    _stop_request[0] = signal_name


def _check_stop() -> None:
    name, _stop_request[0] = _stop_request[0], None
    if name is not None:
        raise RunInterrupted(name)


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM back while the block runs (main thread only); they are delivered, and
    their Python handlers raise, as it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
