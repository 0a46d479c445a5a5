"""Skills: the building blocks of phases, as generators over a Context.

A skill commands the robot (robot/interface.py: modes, references, force laws, tares) and yields the
lists of stops that end its steps, stated in what the robot observes (its clock, its encoders, its
force sensors); the task's driver sends back the one that fired (kernel/stop.py Stop). Which axis,
which sensor (by name), which targets are arguments: nothing here knows what the task handles. A
skill that cannot finish raises PhaseFailed naming ctx.phase.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from microrobot.kernel.loop import STOP_SENSOR_ABOVE, STOP_SENSOR_BELOW, STOP_TIME
from microrobot.tasks.base import PhaseFailed, Stop

SETTLE_S = 0.01  # wait after a move before checking it, or before taring a sensor


@dataclasses.dataclass
class Context:
    """What skills work with: the robot, the layout, the move tolerances and the phase's name (for
    messages). A task's phases get a subclass with the task's own state (its blackboard)."""

    robot: object  # robot/interface.py Robot
    layout: object
    move_tolerance_m: float = 1e-6
    move_tolerance_rad: float = 5e-6
    move_timeout_s: float = 2.0
    phase: str = "start"

    def sensor(self, name: str) -> int:
        return self.robot.sensor(name)


def wait(ctx: Context, duration_s: float, reason: str):
    """Let the kernel run duration_s."""
    yield [Stop(STOP_TIME, value=ctx.robot.time_s + duration_s, reason=reason)]


def deadline(time_s: float) -> Stop:
    """The stop that fails a step at time_s."""
    return Stop(STOP_TIME, value=time_s, reason="timeout", timeout=True)


def move_axes(ctx: Context, targets: dict, check: bool = True):
    """Synchronized jerk-limited move of the named axes (motion control) to their targets; with check,
    wait until every axis's encoder reads within the move tolerance (PhaseFailed after move_timeout_s)."""
    robot, lay = ctx.robot, ctx.layout
    names = list(targets)
    t0 = robot.time_s
    t_end = robot.move(targets)
    limit = t0 + max(ctx.move_timeout_s, t_end - t0 + SETTLE_S)
    yield [Stop(STOP_TIME, value=t_end + SETTLE_S, reason="move done")]
    tol = {n: ctx.move_tolerance_rad if lay.kind(n).rotary else ctx.move_tolerance_m for n in names}
    while check:
        off = {n: abs(robot.encoder(n) - targets[n]) for n in names}
        if all(off[n] <= tol[n] for n in names):
            return
        if robot.time_s >= limit:
            worst = max(names, key=lambda n: off[n] / tol[n])
            raise PhaseFailed(f"{ctx.phase}: the move did not arrive within {ctx.move_timeout_s:g} s "
                              f"({worst} still {off[worst]:.3g} {lay.kind(worst).unit} off)")
        yield [Stop(STOP_TIME, value=robot.time_s + SETTLE_S, reason="settling")]


def move_over(ctx: Context, z_axis: str, z_travel: float, lateral: list[str], xy, yaw: float | None):
    """Up to z_travel on z_axis first (if below it), then the lateral axes together to put the tip above
    chuck point xy with tool yaw `yaw` (None: keep it), by the robot's nominal IK at z_travel."""
    robot = ctx.robot
    if robot.encoder(z_axis) < z_travel - ctx.move_tolerance_m:
        yield from move_axes(ctx, {z_axis: z_travel})
    targets = robot.solve(lateral, xy, yaw, {z_axis: z_travel})
    for n, v in targets.items():
        st = ctx.layout.axes[n]
        if not st.min_pos < v < st.max_pos:
            raise PhaseFailed(f"{ctx.phase}: {n} would have to go to {v:.6g}, beyond its end stops")
    yield from move_axes(ctx, targets)


def tare(ctx: Context, sensor: str):
    """Zero force sensor `sensor` at the next control sample, and let it settle."""
    ctx.robot.tare(sensor)
    yield from wait(ctx, SETTLE_S, "settled")


def descend_to_contact(ctx: Context, axis: str, standoff: float, direction: float, sensor: str,
                       speed_m_per_s: float, threshold_n: float, timeout_s: float, on_descent=None):
    """Guarded descent: `axis` fast to `standoff` (motion control), tare `sensor`, then at constant speed
    towards `direction` until the sensor reads threshold_n (PhaseFailed after timeout_s).
    on_descent(): called as the constant-speed descent begins (a scorer's window opens there)."""
    robot = ctx.robot
    robot.set_mode(axis, "motion")
    yield from move_axes(ctx, {axis: standoff})
    yield from tare(ctx, sensor)
    if on_descent is not None:
        on_descent()
    robot.ramp(axis, direction * speed_m_per_s)
    fired = yield [Stop(STOP_SENSOR_ABOVE, index=ctx.sensor(sensor), value=threshold_n, reason="contact"),
                   deadline(robot.time_s + timeout_s)]
    if fired.timeout:
        raise PhaseFailed(f"{ctx.phase}: no contact within {timeout_s:g} s of guarded descent")


def set_force(ctx: Context, axis: str, sensor: str, force_n: float, direction: float) -> None:
    """Force control of `axis` on `sensor` at force_n, pressing towards `direction` (from now)."""
    ctx.robot.set_force(axis, sensor, force_n, direction)


def force_hold(ctx: Context, axis: str, sensor: str, force_n: float, direction: float, duration_s: float,
               reason: str = "seated"):
    """Force control at force_n for duration_s."""
    set_force(ctx, axis, sensor, force_n, direction)
    yield from wait(ctx, duration_s, reason)


def press(ctx: Context, axis: str, sensor: str, force_n: float, direction: float, timeout_s: float):
    """Force control at force_n until the sensor reads 95 % of it (PhaseFailed after timeout_s)."""
    set_force(ctx, axis, sensor, force_n, direction)
    fired = yield [Stop(STOP_SENSOR_ABOVE, index=ctx.sensor(sensor), value=0.95 * force_n, reason="pressed"),
                   deadline(ctx.robot.time_s + timeout_s)]
    if fired.timeout:
        raise PhaseFailed(f"{ctx.phase}: the press force {force_n:g} N not reached within {timeout_s:g} s")


def grasp(ctx: Context, axis: str, sensor: str, gap_position: float, close_speed_m_per_s: float,
          force_n: float, touch_n: float, settle_s: float, timeout_s: float):
    """Close the gripper `axis`: fast to gap_position, tare `sensor`, close at constant speed until it
    reads touch_n, then force control (closing presses) to force_n, and hold settle_s. PhaseFailed if
    the fingers do not touch, or the force is not reached, within timeout_s of the start."""
    robot = ctx.robot
    t0 = robot.time_s
    yield from move_axes(ctx, {axis: gap_position})
    yield from tare(ctx, sensor)
    robot.ramp(axis, -close_speed_m_per_s)
    index = ctx.sensor(sensor)
    fired = yield [Stop(STOP_SENSOR_ABOVE, index=index, value=touch_n, reason="touch"), deadline(t0 + timeout_s)]
    if fired.timeout:
        raise PhaseFailed(f"{ctx.phase}: the fingers did not touch the part within {timeout_s:g} s")
    robot.grip(force_n, sensor)
    fired = yield [Stop(STOP_SENSOR_ABOVE, index=index, value=0.95 * force_n, reason="grip force"),
                   deadline(t0 + timeout_s)]
    if fired.timeout:
        raise PhaseFailed(f"{ctx.phase}: grip force {robot.force(sensor):.3g} N not reached "
                          f"{force_n:g} N within {timeout_s:g} s")
    yield from wait(ctx, settle_s, "settled")


def relax_grip(ctx: Context, axis: str, sensor: str, relax_force_n: float, timeout_s: float):
    """Lower the grip force of `axis` to relax_force_n (until the sensor reads 1.5 times it, or timeout_s:
    the opening goes on either way)."""
    robot = ctx.robot
    robot.set_force_law(axis, sensor, relax_force_n, -1.0)
    yield [Stop(STOP_SENSOR_BELOW, index=ctx.sensor(sensor), value=1.5 * relax_force_n, reason="relaxed"),
           deadline(robot.time_s + timeout_s)]


def release(ctx: Context, axis: str, open_position: float):
    """Open the gripper `axis` to open_position under motion control."""
    ctx.robot.set_mode(axis, "motion")
    yield from move_axes(ctx, {axis: open_position})
