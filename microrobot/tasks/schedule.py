"""task.kind = "schedule": the task of the bench and robot scenarios.

ScheduledTask runs the `[[moves]]` and the switch to force control at `force.start_s` on one
timeline planned up front (each move starts where and when the one before it ends, dwell included),
so that a move's reference is exactly the one a precomputed schedule gives; an identification
experiment (identify.experiment) plans its axis's references instead.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from microrobot.control.trajectory import SINE, plan_move
from microrobot.identification.experiment import plan as plan_experiment
from microrobot.kernel.loop import MAX_STOPS, STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_TIME
from microrobot.plant.model import tray_parts
from microrobot.physics.sensors import SITE
from microrobot.robot.interface import Robot
from microrobot.schema.scenario import Scenario
from microrobot.tasks.base import Stop, Task
from microrobot.world.cell import World


@dataclasses.dataclass(frozen=True)
class _Action:
    time_s: float  # planned start [s]
    name: str
    apply: object  # (robot) -> None
    forcing: bool = False  # from here on the force axis is under force control


class ScheduledTask(Task):
    """[[moves]] and force.start_s as timed phases (see module doc)."""

    def __init__(self, scenario: Scenario, sim):
        super().__init__(scenario, sim)
        self.robot = Robot(sim, scenario.layout)
        self.world = World(sim)
        self._actions = self._plan(scenario)
        self._next = 0
        self._phase = "start"
        self._forcing = False  # the force axis is under force control (contact is then the point)
        self._limit_n = scenario.task.collision_limit_n
        self._free = self.world.free_bodies()

    def _plan(self, s: Scenario) -> list[_Action]:
        names = self.robot.axis_names
        if s.identify.experiment:  # an identification experiment plans its axis's references
            phases, _ = plan_experiment(s.identify, s.layout)
            return [_Action(ph.time_s, ph.label, _phase(s.identify.axis, ph)) for ph in phases]
        limits = np.array([[s.layout.axes[n].max_vel, s.layout.axes[n].max_acc, s.layout.axes[n].max_jerk]
                           for n in names])
        here = np.array([s.layout.axes[n].home for n in names])
        actions, t = [], 0.0
        for k, move in enumerate(s.moves):
            label = f"move {k + 1}/{len(s.moves)}"
            if move.kind == "sine":
                j = names.index(move.axis)
                actions.append(_Action(t, f"{label}: sine on {move.axis}, {move.amplitude:g} at "
                                          f"{move.frequency_hz:g} Hz",
                                       _sine(move.axis, here[j], move.amplitude, move.frequency_hz, t)))
                t += move.dwell_s if move.dwell_s > 0 else np.inf
                continue
            target = np.array([move.to.get(n, np.nan) for n in names])
            segments = plan_move(t, here, target, limits)
            text = ", ".join(f"{a} -> {v:g}" for a, v in move.to.items())
            actions.append(_Action(t, f"{label}: {text}", _segments(names, segments)))
            here = np.array([seg.x1 for seg in segments])
            t += segments[0].T + move.dwell_s
        if s.control.mode == "force":
            axis = s.force_axis
            actions.append(_Action(s.force.start_s, f"force control on {axis}: {s.force.desired_n:g} N desired",
                                   _force_on(axis, s.force.desired_n), forcing=True))
        # Stable by time: at equal times moves come before the switch to force control.
        return sorted(actions, key=lambda a: a.time_s)

    def initial_parts(self) -> list:
        """The tray's parts (a layout with parts), drawn riding the chuck."""
        return tray_parts(self.scenario.layout)

    def start(self, sim) -> None:
        """Begin: apply what starts at t = 0 and arm the stop for the next phase."""
        self._advance("start")

    def on_event(self, sim) -> None:
        """The kernel stopped on this task's condition: start the phases that are due (or fail the
        run on a guard: a collision outside force control, a body leaving the workspace)."""
        stop = self.world.fired
        if stop.guard:
            self.world.stop_run(stop)
        self._advance(stop.reason)

    def _guards(self) -> list[Stop]:
        out = [Stop(kind=STOP_BODY_OUTSIDE, index=adr, reason=f"body {name} left the workspace at t = {{t:.6g}} "
                    f"s, at {{pos}}", guard=True) for adr, name in self._free]
        if not self._forcing:
            where = "in open loop" if self.scenario.control.mode == "open_loop" else "under motion control"
            out += [Stop(kind=STOP_CONTACT_ABOVE, index=i, value=self._limit_n,
                         reason=f"collision: {name} contact force {{f:.4g}} N above task.collision_limit_n = "
                                f"{self._limit_n:g} N {where} at t = {{t:.6g}} s (phase: {self._phase})", guard=True)
                    for i, name in enumerate(self.world.monitor_names) if not name.startswith("part_")]
        return out[: MAX_STOPS - 1]

    def _advance(self, reason: str) -> None:
        t = self.robot.time_s
        while self._next < len(self._actions) and t >= self._actions[self._next].time_s:
            action = self._actions[self._next]
            action.apply(self.robot)
            self._forcing = self._forcing or action.forcing
            self.log(t, action.name, reason)
            self._phase = action.name
            self._next += 1
        if self._next < len(self._actions):
            due = self._actions[self._next].time_s
            self.world.arm([Stop(kind=STOP_TIME, value=due, reason=f"time {due:g} s")] + self._guards())
        else:
            self.world.arm(self._guards())


def _segments(names, segments):
    def apply(robot: Robot) -> None:
        for name, seg in zip(names, segments):
            robot.follow(name, seg)
    return apply


def _phase(axis: str, phase):
    def apply(robot: Robot) -> None:
        robot.follow(axis, phase)
    return apply


@dataclasses.dataclass(frozen=True)
class _Sine:
    """A sine reference about `centre` (Robot.follow applies it to the axis's reference record)."""

    centre: float
    amplitude: float
    frequency_hz: float
    t0: float

    def apply(self, r) -> None:
        r["kind"], r["start"], r["amplitude"], r["frequency_hz"], r["t_start"] = \
            SINE, self.centre, self.amplitude, self.frequency_hz, self.t0


def _sine(axis: str, centre: float, amplitude: float, frequency_hz: float, t0: float):
    sine = _Sine(centre, amplitude, frequency_hz, t0)

    def apply(robot: Robot) -> None:
        robot.follow(axis, sine)
    return apply


def _force_on(axis: str, desired_n: float):
    def apply(robot: Robot) -> None:
        robot.set_desired_force(axis, desired_n)
        robot.set_mode(axis, "force")
        if robot.sensor_source("tool") == SITE:
            robot.tare("tool")  # zero the weight below the sensor before touch-down
    return apply
