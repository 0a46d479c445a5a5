"""The handled micro-part: the one free body that takes a resting part's place when it is picked.

Parts not in play (in the tray, or placed and released) are not simulated: the task keeps their
poses in the chuck frame and they ride the chuck. The physical part is activated at a slot (put
where the resting part is, its weight on) and parked under the base again (its weight compensated)
when its cycle ends. Its contact monitors are model.PART_PAIRS.
"""
from __future__ import annotations

import mujoco
import numpy as np

from microrobot.plant.model import PARK_POS_M, PART_PAIRS


class HandledPart:
    """The physical part (see module doc); poses in the chuck frame through `kin` (world/frame.py ChuckFrame).
    Its true_* readings are ground truth: for the world, the scorers and the recorder."""

    monitors = tuple(name for name, *_ in PART_PAIRS)  # its contact monitors, by name

    def __init__(self, sim, kin):
        m = sim.model
        self.kin = kin
        self.body = sim.built.handled_part
        self.qpos_adr = sim.built.handled_part_qpos_adr
        self.dof_adr = int(m.jnt_dofadr[m.body_jntadr[self.body]])
        self.active = False
        self._fingers = None  # the finger bodies (in_fingers), found on first use

    def activate(self, sim, centre_chuck, yaw: float = 0.0) -> None:
        """The part becomes physical with its centre at centre_chuck (x, y, z in the chuck frame),
        turned by `yaw` about the chuck's vertical [rad] (0: aligned with the chuck), at rest."""
        m, d = sim.model, sim.data
        pos = self.kin.to_world(d, np.array(centre_chuck))
        quat = d.xquat[self.kin.chuck].copy()
        if yaw:
            turned = np.empty(4)
            mujoco.mju_mulQuat(turned, quat, np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))
            quat = turned
        a = self.qpos_adr
        d.qpos[a:a + 3], d.qpos[a + 3:a + 7] = pos, quat
        d.qvel[self.dof_adr:self.dof_adr + 6] = 0.0
        m.body_gravcomp[self.body] = 0.0
        self.active = True

    def park(self, sim) -> None:
        """Out of play: under the base, weight compensated; the backstop's contact with it back on."""
        m, d = sim.model, sim.data
        sim.set_pair_enabled("part_tip", True)
        a = self.qpos_adr
        d.qpos[a:a + 3], d.qpos[a + 3:a + 7] = PARK_POS_M, (1.0, 0.0, 0.0, 0.0)
        d.qvel[self.dof_adr:self.dof_adr + 6] = 0.0
        m.body_gravcomp[self.body] = 1.0
        self.active = False

    def true_pose(self, d) -> np.ndarray:
        """Its centre (x, y, z) and yaw in the chuck frame."""
        return self.kin.body_pose(d, self.body)

    def true_in_fingers(self, sim) -> np.ndarray:
        """Its centre relative to the fingers [m]: from the midpoint of the two finger bodies (the
        fingertips on a compliant gripper), in the left one's frame (which turns with the tool), so that
        the difference of two readings is the part's slip in the grip, whatever the stages did between."""
        m, d = sim.model, sim.data
        if self._fingers is None:
            names = {m.body(i).name: i for i in range(m.nbody)}
            self._fingers = tuple(names.get(f"fingertip_{s}", names[f"finger_{s}"]) for s in ("left", "right"))
        left, right = self._fingers
        mid = 0.5 * (d.xpos[left] + d.xpos[right])
        return d.xmat[left].reshape(3, 3).T @ (d.xpos[self.body] - mid)

    SUPPORTS = ("part_wafer", "part_tray")  # its monitors on what it rests on, besides a task's own

    def touching(self, sim, monitor: str) -> bool:
        """Whether its contact monitor `monitor` carries a true contact force now."""
        return float(sim.contacts[sim.monitor_names.index(monitor)]["force_n"]) > 0.0

    def in_fingers(self, sim) -> bool:
        """Whether it is in play and both fingers touch it now."""
        return self.active and self.touching(sim, "part_finger_left") and self.touching(sim, "part_finger_right")

    def carried(self, sim, supports: tuple[str, ...] = ()) -> bool:
        """Whether it is in both fingers and nothing else touches it but the tip (`supports`: a task's
        further monitors on it): held in the air."""
        return self.in_fingers(sim) and not any(self.touching(sim, n) for n in (*self.SUPPORTS, *supports))

    def world_text(self, d) -> str:
        p = d.xpos[self.body]
        return f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"

    def reset_monitors(self, sim) -> None:
        for name in self.monitors:
            sim.reset_monitor(name)

    def true_peak_force(self, sim, monitor: str) -> float:
        """The largest force contact monitor `monitor` saw since its reset [N]."""
        return float(sim.contacts[sim.monitor_names.index(monitor)]["max_force_n"])
