"""The world of a part-handling task: what manages the simulated cell between kernel calls.

The robot's program (tasks/: phases and skills) knows only its sensors (robot/interface.py). Everything
else a part-handling task needs happens in the world, which reads and writes MuJoCo's state:

  - the part in play (world/part.py): put where it truly rests (its pocket's drawn offset, where the
    camera's image saw it, or where something pushed it), parked when its cycle ends;
  - the resting parts as obstacles near the tool (world/obstacles.py);
  - the guards watched in every phase: the part leaving the workspace, a collision above the task's
    limit on the contact monitors a phase names, a touch on a resting part (true contact forces: the
    simulator's judgement of the run, not something the robot senses);
  - arming the kernel with the robot's stops and the guards together;
  - MuJoCo's noslip solver while the part is carried (layout.parts.hold_noslip_iterations): its friction
    is regularized, so a part in the fingers creeps down them (~0.26 um/s at the demo's 200 uN per
    finger); noslip removes the creep but costs every contact of the model its sweeps, so it runs only
    while the part is in the air: from an arming (a phase's start, the tool having moved) that finds
    both fingers and nothing else on it (tray, wafer, the task's supports such as the hole plate) to
    the next that does not.

Nothing here decides what the robot does; the scorers (each task's results.py) read the truth the
world holds to judge the result.
"""
from __future__ import annotations

from microrobot.kernel.loop import STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_CONTACT_BELOW
from microrobot.kernel.stop import Stop
from microrobot.world.frame import ChuckFrame
from microrobot.world.part import HandledPart


LIFT_OFF = "the held part lifted off its support"  # the world's own stop (PartWorld.arm): the task arms again


class World:
    """The simulated world around Simulation `sim`: the kernel's stops, the guards (module doc)."""

    def __init__(self, sim):
        self.sim = sim

    @property
    def time_s(self) -> float:
        return self.sim.time_s

    def arm(self, stops: list) -> None:
        """The robot's stops and the world's guards, to the kernel together."""
        self.sim.set_stops(stops)

    @property
    def fired(self):
        return self.sim.fired_stop

    def free_bodies(self) -> list[tuple[int, str]]:
        """(qpos address, body name) of every free body not compensated for gravity (the ones that can fall)."""
        import mujoco

        m = self.sim.model
        return [(int(m.jnt_qposadr[j]), mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.jnt_bodyid[j])))
                for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
                and m.body_gravcomp[m.jnt_bodyid[j]] == 0.0]

    @property
    def monitor_names(self) -> list[str]:
        return self.sim.monitor_names

    def stop_run(self, stop) -> None:
        """A guard of a run without parts fired: the run fails (SimulationError) with its message, filled in
        with the time, the contact's true force ({f}) or the body's true position ({pos})."""
        from microrobot.kernel.sim import SimulationError

        f, pos, t = 0.0, "", self.sim.time_s
        if stop.kind == STOP_CONTACT_ABOVE:
            f = float(self.sim.contacts[stop.index]["force_n"])
        else:
            p = self.sim.data.qpos[stop.index:stop.index + 3]
            pos = f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"
        raise SimulationError(stop.reason.format(t=t, f=f, pos=pos), t)


class PartWorld(World):
    """The cell of a part-handling task around Simulation `sim` (module doc). updates: the task's
    part_updates list (the recorder's)."""

    def __init__(self, sim, updates: list, supports: tuple[str, ...] = ()):
        super().__init__(sim)
        self.frame = ChuckFrame(sim.model)
        self.part = HandledPart(sim, self.frame)
        self.obstacles = None  # world/obstacles.py Obstacles, where the task's model has obstacle bodies
        self.updates = updates
        parts = sim.scenario.layout.parts
        self._noslip = (parts.noslip_iterations, max(parts.noslip_iterations, parts.hold_noslip_iterations))
        self._supports = supports  # the task's monitors that carry the part where it is worked (cycle.py)

    def arm(self, stops: list) -> None:
        """As World.arm, with MuJoCo's noslip solver on while the part is carried (module doc); a part in both
        fingers still on a support gets a stop at its lift-off (STOP_CONTACT_BELOW, LIFT_OFF), where the
        task arms again."""
        if self._noslip[1] != self._noslip[0]:  # nothing to switch (the shipped scenarios): nothing read
            carried = self.part.carried(self.sim, self._supports)
            self.sim.set_noslip_iterations(self._noslip[1] if carried else self._noslip[0])
            if not carried and self.part.in_fingers(self.sim):
                names = self.sim.monitor_names
                stops = stops + [Stop(STOP_CONTACT_BELOW, index=names.index(n), value=0.0, reason=LIFT_OFF)
                                 for n in (*self.part.SUPPORTS, *self._supports) if self.part.touching(self.sim, n)]
        super().arm(stops)

    def guards(self, monitors, limit_n: float, phase: str, left: str, recovering: bool) -> list:
        """The part in play leaving the workspace (`left`: its message template, {t} and {pos}), a contact
        above limit_n on each of `monitors` (names), and the obstacles' stops."""
        out = []
        if self.part.active:
            out.append(Stop(STOP_BODY_OUTSIDE, index=self.part.qpos_adr, guard=True, reason=left))
        for name in monitors:
            out.append(Stop(STOP_CONTACT_ABOVE, index=self.sim.monitor_names.index(name), value=limit_n, guard=True,
                            reason=f"collision: {name} contact above {limit_n:g} N in the {phase} phase at "
                                   f"t = {{t:.4g}} s"))
        if self.obstacles is not None:
            out += self.obstacles.update(self.sim, recovering)
        return out

    def guard_text(self, stop) -> str:
        """A guard's message, filled in with the time, the part's position and what touched what."""
        touch = self.obstacles.describe(self.sim, stop) if "{touch}" in stop.reason else ""
        return stop.reason.format(t=self.sim.time_s, pos=self.part.world_text(self.sim.data), touch=touch)

    def add_obstacles(self, on_moved) -> bool:
        """The resting parts as obstacles (world/obstacles.py), where the model has obstacle bodies; whether
        it has. on_moved(entry): a resting part was touched or pushed (the task's bookkeeping)."""
        import mujoco

        from microrobot.plant.model import obstacle_name
        from microrobot.world.obstacles import Obstacles

        if mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_BODY, obstacle_name(0)) < 0:
            return False
        self.obstacles = Obstacles(self.sim, self.frame, self.part, self.updates, on_moved)
        return True

    # --- the part in play --------------------------------------------------------------------

    def put_in_play(self, name: str, centre, yaw: float = 0.0) -> None:
        """Part `name` becomes physical with its centre at `centre` (chuck frame, where it truly rests),
        turned by yaw; its monitors restart."""
        self.part.activate(self.sim, centre, yaw)
        self.updates.append((self.sim.time_s, name, None))
        self.part.reset_monitors(self.sim)

    def park(self) -> None:
        """The part in play taken out of the simulation."""
        self.part.park(self.sim)

    def set_pair_enabled(self, name: str, enabled: bool) -> None:
        self.sim.set_pair_enabled(name, enabled)

    def reset_monitor(self, name: str) -> None:
        self.sim.reset_monitor(name)
