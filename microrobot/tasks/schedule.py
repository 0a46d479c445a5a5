"""task.kind = "schedule": the task of the bench and robot scenarios.

ScheduledTask runs the `[[moves]]` and the switch to force control at `force.start_s` on one
timeline planned up front (each move starts where and when the one before it ends, dwell included),
so that a move's reference is exactly the one a precomputed schedule gives; an identification
experiment (identify.experiment) plans its axis's references instead.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from microrobot.control.trajectory import SINE, plan_move, set_segment
from microrobot.identification.experiment import plan as plan_experiment
from microrobot.kernel.loop import MAX_STOPS, STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_TIME
from microrobot.plant.model import tray_parts
from microrobot.physics.sensors import SITE
from microrobot.schema.scenario import Scenario
from microrobot.kernel.sim import Simulation, SimulationError
from microrobot.tasks.base import Stop, Task


@dataclasses.dataclass(frozen=True)
class _Action:
    time_s: float  # planned start [s]
    name: str
    apply: object  # (sim) -> None
    forcing: bool = False  # from here on the force axis is under force control


class ScheduledTask(Task):
    """[[moves]] and force.start_s as timed phases (see module doc)."""

    def __init__(self, scenario: Scenario, sim: Simulation):
        super().__init__(scenario, sim)
        self._actions = self._plan(scenario, sim)
        self._next = 0
        self._phase = "start"
        self._forcing = False  # the force axis is under force control (contact is then the point)
        self._limit_n = scenario.task.collision_limit_n
        m = sim.model
        self._free = [(int(m.jnt_qposadr[j]), mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.jnt_bodyid[j])))
                      for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
                      and m.body_gravcomp[m.jnt_bodyid[j]] == 0.0]

    def _plan(self, s: Scenario, sim: Simulation) -> list[_Action]:
        names = sim.axis_names
        if s.identify.experiment:  # an identification experiment plans its axis's references
            phases, _ = plan_experiment(s.identify, s.layout)
            return [_Action(ph.time_s, ph.label, _phase(names.index(s.identify.axis), ph)) for ph in phases]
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
                                       _sine(j, here[j], move.amplitude, move.frequency_hz, t)))
                t += move.dwell_s if move.dwell_s > 0 else np.inf
                continue
            target = np.array([move.to.get(n, np.nan) for n in names])
            segments = plan_move(t, here, target, limits)
            text = ", ".join(f"{a} -> {v:g}" for a, v in move.to.items())
            actions.append(_Action(t, f"{label}: {text}", _segments(segments)))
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

    def start(self, sim: Simulation) -> None:
        """Begin: apply what starts at t = 0 and arm the stop for the next phase."""
        self._advance(sim, "start")

    def on_event(self, sim: Simulation) -> None:
        """The kernel stopped on this task's condition: start the phases that are due (or fail the
        run on a guard: a collision outside force control, a body leaving the workspace)."""
        stop = sim.fired_stop
        if stop.guard:
            f, pos = 0.0, ""
            if stop.kind == STOP_CONTACT_ABOVE:
                f = float(sim.contacts[stop.index]["force_n"])
            else:
                p = sim.data.qpos[stop.index:stop.index + 3]
                pos = f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"
            raise SimulationError(stop.reason.format(t=sim.time_s, f=f, pos=pos), sim.time_s)
        self._advance(sim, stop.reason)

    def _guards(self, sim: Simulation) -> list[Stop]:
        out = [Stop(kind=STOP_BODY_OUTSIDE, index=adr, reason=f"body {name} left the workspace at t = {{t:.6g}} "
                    f"s, at {{pos}}", guard=True) for adr, name in self._free]
        if not self._forcing:
            where = "in open loop" if self.scenario.control.mode == "open_loop" else "under motion control"
            out += [Stop(kind=STOP_CONTACT_ABOVE, index=i, value=self._limit_n,
                         reason=f"collision: {name} contact force {{f:.4g}} N above task.collision_limit_n = "
                                f"{self._limit_n:g} N {where} at t = {{t:.6g}} s (phase: {self._phase})", guard=True)
                    for i, name in enumerate(sim.monitor_names) if not name.startswith("part_")]
        return out[: MAX_STOPS - 1]

    def _advance(self, sim: Simulation, reason: str) -> None:
        t = sim.time_s
        while self._next < len(self._actions) and t >= self._actions[self._next].time_s:
            action = self._actions[self._next]
            action.apply(sim)
            self._forcing = self._forcing or action.forcing
            self.log(t, action.name, reason)
            self._phase = action.name
            self._next += 1
        if self._next < len(self._actions):
            due = self._actions[self._next].time_s
            sim.set_stops([Stop(kind=STOP_TIME, value=due, reason=f"time {due:g} s")] + self._guards(sim))
        else:
            sim.set_stops(self._guards(sim))


def _segments(segments):
    def apply(sim: Simulation) -> None:
        for j, seg in enumerate(segments):
            set_segment(sim.axes[j]["control"]["reference"], seg)
    return apply


def _phase(j: int, phase):
    def apply(sim: Simulation) -> None:
        phase.apply(sim.axes[j]["control"]["reference"])
    return apply


def _sine(j: int, centre: float, amplitude: float, frequency_hz: float, t0: float):
    def apply(sim: Simulation) -> None:
        r = sim.axes[j]["control"]["reference"]
        r["kind"], r["start"], r["amplitude"], r["frequency_hz"], r["t_start"] = \
            SINE, centre, amplitude, frequency_hz, t0
    return apply


def _force_on(axis: str, desired_n: float):
    def apply(sim: Simulation) -> None:
        sim.axis(axis)["control"]["force"]["desired_n"] = desired_n
        sim.set_mode(axis, "force")
        tool = sim.sensor_names.index("tool")
        if int(sim.sensors[tool]["source"]) == SITE:
            sim.request_tare(tool)  # zero the weight below the sensor before touch-down
    return apply
