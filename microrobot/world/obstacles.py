"""Parts that are not in play as obstacles: each becomes a MuJoCo body while the tool is near it.

The tray's parts and the placed ones are poses the task keeps in the chuck frame (they ride the
chuck). A pool of obstacle bodies (plant/model.py add_obstacle_parts: free bodies with the handled
part's contacts, parked under the base) stands in for the ones the tool can reach:

  D        for a resting part, how close the tool is to touching it: the least, over the tool's
           colliding geoms (fingers, tip) and the part in play, of max(their footprints' separation
           seen from above, the geom's lowest point above the part's top) [m]. The separation is the
           separating-axis gap of the two bounding boxes: never more than the true distance.
  wake     a part with D < layout.parts.wake_distance_m (W, 100 um) takes an obstacle body at its pose
           (weight on, at rest)
  sleep    a body whose part has D > 2 W, at rest, is parked again: its pose goes back to the task
           only if something touched it (an untouched part's motion is its soft contact settling,
           nanometres: the stored pose stays exact) or it moved more than MOVED_M (pushed by another)

Between looks the kernel watches the tool (kernel STOP_TOOL_MOVED): the tip relative to the chuck
(horizontally and vertically), the gripper's opening and the rotary stage, each within a tolerance that
keeps every part still a pose farther than W / 2 from the tool (update): parts below the tool's height
are guarded by its vertical motion alone, so lateral moves at the travel height cost no look. That is
one comparison per step and a look (numpy over the resting parts) per few hundred micrometres of the
tool's travel near parts: a tray of 100 costs what a tray of 1 does (`microrobot bench --model
pick_and_place --parts N`). The kernel sees the tool one step late: under a micrometre at the demos'
speeds, far inside W / 2.

The pool holds as many bodies as one disc of the open tool's reach plus W can cover on a tray of this
pitch or among the sites (pool_size): a constant for a given tray pitch, not its size.

A touch is a guard: the obstacle's contact monitors (obstacle_K_tool: the fingers or the tip;
obstacle_K_part: the part in play) above 0 N fail the cycle with the geoms' names, the time and the
force, and the touched part moves as MuJoCo says: it may be pushed off its pocket or its site, which then
shows in its own result (the task's on_moved). Limits: obstacle bodies touch each other, but a pushed
part does not wake a resting one it slides into unless the tool is near that one too.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from microrobot.kernel.loop import STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_TOOL_MOVED
from microrobot.kernel.sim import SimulationError
from microrobot.plant.model import obstacle_name, obstacle_park_pos
from microrobot.kernel.stop import Stop

SLEEP_FACTOR = 2.0  # a body goes back to being a pose beyond this times the wake distance (and at rest)
MOVED_M = 1e-6  # an untouched body that moved more than this was pushed: its pose goes back
REST_SPEED_M_PER_S = 1e-6  # a body slower than this is at rest


@dataclasses.dataclass
class Resting:
    """A part not in play: where it rests (chuck frame) and what became of it while resting."""

    name: str  # the part's tray slot ROW_COL
    pose: np.ndarray  # x, y, z, yaw [m, rad], chuck frame
    where: str  # "on the tray" or "on site NAME"
    result: object = None  # a placed part's result (the task's on_moved updates it)
    body: int = -1  # the obstacle body it has while physical (-1: a pose)
    touched: str = ""  # who touched it first, when and how hard ("": nobody)
    moved: bool = False  # its pose is MuJoCo's, after a touch or a push


class Obstacles:
    """The resting parts and the obstacle bodies that stand in for the near ones (module doc).

    sim: the Simulation; kin: world/frame.py ChuckFrame; part: the HandledPart (while in play it
    can touch too); updates: the task's part_updates (the recorder's list); on_moved(entry): a resting
    part's pose changed, or it was lost (pose None)."""

    def __init__(self, sim, kin, part, updates, on_moved):
        m = sim.model
        self.sim, self.kin, self.part, self.updates, self.on_moved = sim, kin, part, updates, on_moved
        self.resting: dict[str, Resting] = {}
        self.bodies = []  # per obstacle body: (body id, geom id, qpos adr, dof adr, tool monitor, part monitor)
        k = 0
        while True:
            name = obstacle_name(k)
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) < 0:
                break
            b = m.body(name).id
            self.bodies.append((b, m.geom(name).id, int(m.jnt_qposadr[m.body_jntadr[b]]),
                                int(m.jnt_dofadr[m.body_jntadr[b]]), sim.monitor_names.index(f"{name}_tool"),
                                sim.monitor_names.index(f"{name}_part")))
            k += 1
        self.holder = [None] * len(self.bodies)  # the Resting each body stands in for
        tool_root = m.body("tool_mount").id
        in_pair = set(m.pair_geom1.tolist()) | set(m.pair_geom2.tolist())
        obstacle_geoms = {g for _, g, *_ in self.bodies}

        def in_tool(g):
            b = int(m.geom_bodyid[g])
            while b > 0 and b != tool_root:
                b = int(m.body_parentid[b])
            return b == tool_root

        self.tool_geoms = np.array([g for g in range(m.ngeom) if (g in in_pair or m.geom_contype[g] or
                                    m.geom_conaffinity[g]) and g not in obstacle_geoms and in_tool(g)], dtype=np.int64)
        self.part_geom = m.geom("part").id
        self.tip_geom = m.geom("tip").id
        self.ref_geom = m.geom("chuck").id  # fixed to the chuck, its frame the chuck's turned by nothing
        lay = sim.scenario.layout
        self.grip_adr = int(m.jnt_qposadr[m.joint(lay.gripper_axis).id])
        turns = [n for n in lay.axes if lay.kind(n).rotary]  # the rotary stage turns the tool against the chuck
        self.turn_adr = int(m.jnt_qposadr[m.joint(turns[0]).id]) if turns else -1
        self.half_diagonal = lay.parts.size_m / math.sqrt(2)
        self.height = lay.parts.height_m or lay.parts.size_m
        self.size = lay.parts.size_m
        self.wake = lay.parts.wake_distance_m
        self._signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        self._names = {g: m.geom(g).name for g in range(m.ngeom)}

    # --- the task's bookkeeping --------------------------------------------------------

    def add(self, name: str, pose, where: str, result=None) -> None:
        """A part comes to rest (the tray's at the start, a placed one after its retract)."""
        self.resting[name] = Resting(name, np.array(pose, dtype=float), where, result)

    def take(self, name: str):
        """The part `name` goes into play: it is no longer an obstacle. Returns its pose if it has moved
        since it came to rest (x, y, z, yaw, chuck frame), else None."""
        entry = self.resting.pop(name, None)
        if entry is None:
            return None
        if entry.body >= 0:
            self._sleep(entry.body)
        return tuple(float(v) for v in entry.pose) if entry.moved else None

    @property
    def physical(self) -> list[str]:
        """The resting parts that are obstacle bodies now."""
        return [e.name for e in self.holder if e is not None]

    # --- geometry ----------------------------------------------------------------------

    def distances(self, d):
        """D (module doc) of every resting part [m], their names, and lower bounds on its footprint gap and
        its height gap alone (update's tolerances). Two sources can touch: the tool (its colliding geoms)
        and the part in play. Each gives two lower bounds on the distance, both with the height gap (the
        geom's lowest point above the part's top): per geom, the separating-axis gap of the footprints (the
        bounding boxes seen from above, on their four edge directions); and the gap between the discs that
        hold them (the source's reach about the tip, or the part's half diagonal about its centre, and the
        resting part's half diagonal), which keeps the woken parts within what pool_size counted."""
        names = list(self.resting)
        if not names:
            return np.zeros(0), names, np.zeros(0), np.zeros(0)
        d_tool = self._source(d, self.tool_geoms, self.kin.to_chuck(d, d.geom_xpos[self.tip_geom]), names)
        if not self.part.active:
            return (*d_tool[:1], names, *d_tool[1:])
        d_part = self._source(d, np.array([self.part_geom]), self.kin.to_chuck(d, d.geom_xpos[self.part_geom]), names)
        return (np.minimum(d_tool[0], d_part[0]), names, np.minimum(d_tool[1], d_part[1]),
                np.minimum(d_tool[2], d_part[2]))

    def _source(self, d, geoms, axis, names):
        """(D, footprint gap, height gap) of the resting parts `names` from one source (distances)."""
        m = self.sim.model
        Rc = self.kin.rotation(d)
        aabb = m.geom_aabb[geoms]  # centre (3), half sizes (3), geom frame
        xmat = d.geom_xmat[geoms].reshape(-1, 3, 3)
        R = np.einsum("ji,gjk->gik", Rc, xmat)  # each geom's axes in the chuck frame
        centre = (d.geom_xpos[geoms] + np.einsum("gij,gj->gi", xmat, aabb[:, :3]) - d.xpos[self.kin.chuck]) @ Rc
        half = aabb[:, 3:]
        low = centre[:, 2] - np.einsum("gk,gk->g", np.abs(R[:, 2, :]), half)  # each geom's lowest point
        corners = centre[:, None, :] + np.einsum("gik,gsk->gsi", R, self._signs[None, :, :] * half[:, None, :])
        reach = float(np.max(np.hypot(corners[..., 0] - axis[0], corners[..., 1] - axis[1])))
        poses = np.array([self.resting[n].pose for n in names])
        yaw = poses[:, 3]
        part_axes = np.stack([np.stack([np.cos(yaw), np.sin(yaw)], 1), np.stack([-np.sin(yaw), np.cos(yaw)], 1)], 1)
        top = poses[:, 2] + self.height / 2
        h = self.size / 2
        disc = np.hypot(poses[:, 0] - axis[0], poses[:, 1] - axis[1]) - reach - self.half_diagonal
        D = np.full(len(names), np.inf)
        sat, vertical = D.copy(), D.copy()
        for g in range(len(geoms)):
            cols = R[g, :2, :].T  # the geom's three axes, seen from above (3, 2)
            edge = cols[:2] / np.maximum(np.linalg.norm(cols[:2], axis=1), 1e-300)[:, None]
            axes = np.concatenate([np.broadcast_to(edge, (len(names), 2, 2)), part_axes], 1)  # (N, 4, 2)
            offset = poses[:, :2] - centre[g, :2]
            gap = (np.abs(np.einsum("nac,nc->na", axes, offset))
                   - np.abs(np.einsum("nac,kc->nak", axes, cols)) @ half[g]
                   - h * np.abs(np.einsum("nac,npc->nap", axes, part_axes)).sum(2)).max(1)
            sat, vertical = np.minimum(sat, gap), np.minimum(vertical, low[g] - top)
            D = np.minimum(D, np.maximum(gap, low[g] - top))
        D = np.maximum(D, np.maximum(disc, vertical))
        return D, np.maximum(sat, disc), vertical

    def lever(self, d) -> float:
        """The farthest any tool geom's box corner lies from the tip's vertical [m]: a turn by dtheta moves
        no point of the tool by more than lever * dtheta relative to the tip."""
        m = self.sim.model
        g = self.tool_geoms
        aabb = m.geom_aabb[g]
        local = aabb[:, None, :3] + self._signs[None, :, :] * aabb[:, None, 3:]
        world = d.geom_xpos[g][:, None, :] + np.einsum("gij,gkj->gki", d.geom_xmat[g].reshape(-1, 3, 3), local)
        rel = (world.reshape(-1, 3) - d.geom_xpos[self.tip_geom]) @ self.kin.rotation(d)
        return float(np.max(np.hypot(rel[:, 0], rel[:, 1])))

    # --- waking and parking ------------------------------------------------------------

    def update(self, sim, recovering: bool = False) -> list[Stop]:
        """Wake the parts the tool has come near, park the far ones at rest, and return the stops that
        keep this true: STOP_TOOL_MOVED and, per obstacle body, its touch guards (not while the gripper is
        being cleared: the cycle has failed already) and its workspace guard."""
        d = sim.data
        for k, entry in enumerate(self.holder):  # a body that left the workspace is lost
            if entry is not None and not self._inside(sim, k):
                self._lose(k)
        D, names, horizontal, vertical = self.distances(d)
        by_name = dict(zip(names, D))
        for dist, name in zip(D, names):
            entry = self.resting[name]
            if entry.body < 0 and dist < self.wake:
                self._wake(entry, by_name)
            elif entry.body >= 0 and dist > SLEEP_FACTOR * self.wake and self._at_rest(entry.body):
                self._sleep(entry.body)
        # A part still a pose stays farther than self.wake / 2 from the tool while either its height gap or its
        # footprint gap does: a vertical tip move shrinks the first by at most tol_z; a horizontal one, the
        # fingers' opening and a turn each shrink the second by at most tol_xy. A part high enough below the
        # tool is guarded by tol_z alone (lateral moves at the travel height then cost no event).
        tol_xy, tol_z = 1.0, 1.0
        for k, name in enumerate(names):
            if self.resting[name].body >= 0:
                continue
            if vertical[k] >= self.wake:
                tol_z = min(tol_z, vertical[k] - self.wake / 2)
            elif horizontal[k] >= self.wake:
                tol_xy = min(tol_xy, (horizontal[k] - self.wake / 2) / 3)
            else:  # apart by different geoms' gaps: D itself, which neither move shrinks by more than its own
                tol_xy, tol_z = min(tol_xy, (D[k] - self.wake / 2) / 3), min(tol_z, D[k] - self.wake / 2)
        anchor_tip = self._tip_in_ref(d)
        turn = (self.turn_adr, tol_xy / max(self.lever(d), 1e-6)) if self.turn_adr >= 0 else (-1, 0.0)
        stops = [Stop(STOP_TOOL_MOVED, index=self.tip_geom, value=tol_xy, tol=tol_z, index2=self.ref_geom,
                      axis_adr=(self.grip_adr, turn[0]), axis_tol=(tol_xy, turn[1]),
                      anchor=(*anchor_tip, float(d.qpos[self.grip_adr]),
                              float(d.qpos[turn[0]]) if turn[0] >= 0 else 0.0), reason="the tool moved")]
        for k, entry in enumerate(self.holder):
            if entry is None:
                continue
            _, _, adr, _, tool_mon, part_mon = self.bodies[k]
            what = f"part {entry.name} ({entry.where}, not in play)"
            if not recovering:
                stops += [Stop(STOP_CONTACT_ABOVE, index=mon, value=0.0, guard=True,
                               reason=f"collision: {{touch}} touched {what} at t = {{t:.4g}} s")
                          for mon in (tool_mon, part_mon)]
            stops.append(Stop(STOP_BODY_OUTSIDE, index=adr, guard=True,
                              reason=f"{what} left the workspace at t = {{t:.4g}} s, at {{touch}}"))
        return stops

    def describe(self, sim, stop) -> str:
        """The {touch} of an obstacle guard that fired: what touched the part and how hard, or where it is."""
        k = next(i for i, (_, _, adr, _, t, p) in enumerate(self.bodies)
                 if stop.index in ((adr,) if stop.kind == STOP_BODY_OUTSIDE else (t, p)))
        body, geom, adr, *_ = self.bodies[k]
        if stop.kind == STOP_BODY_OUTSIDE:
            p = sim.data.xpos[body]
            return f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"
        d = sim.data
        tool = set(self.tool_geoms.tolist())
        who = sorted({"the part in play" if int(g) == self.part_geom else self._names[int(g)]
                      for c in range(d.ncon) for g in (d.contact.geom1[c], d.contact.geom2[c])
                      if geom in (d.contact.geom1[c], d.contact.geom2[c]) and int(g) != geom and
                      (int(g) in tool or int(g) == self.part_geom)})
        force = float(sim.contacts[stop.index]["force_n"])
        text = f"{' and '.join(who) or 'the tool'} ({force * 1e6:.4g} uN)"
        entry = self.holder[k]
        if not entry.touched:
            entry.touched = f"{text} at t = {sim.time_s:.4g} s"
        return text

    def _tip_in_ref(self, d) -> tuple[float, float, float]:
        R = d.geom_xmat[self.ref_geom].reshape(3, 3)
        p = R.T @ (d.geom_xpos[self.tip_geom] - d.geom_xpos[self.ref_geom])
        return float(p[0]), float(p[1]), float(p[2])

    def _wake(self, entry: Resting, D: dict) -> None:
        sim, m, d = self.sim, self.sim.model, self.sim.data
        free = [k for k, e in enumerate(self.holder) if e is None]
        if not free:  # a body kept between W and 2 W goes first (the pool covers what W can reach)
            far = [(D[e.name], k) for k, e in enumerate(self.holder) if D[e.name] >= self.wake]
            if far:
                self._sleep(max(far)[1])
                free = [k for k, e in enumerate(self.holder) if e is None]
        if not free:
            raise SimulationError(f"more resting parts within reach of the tool than obstacle bodies "
                                  f"({len(self.bodies)}) at t = {sim.time_s:.4g} s: part {entry.name} "
                                  f"({entry.where}); a part pushed out of its place can do this", sim.time_s)
        k = free[0]
        body, _, adr, dof, tool_mon, part_mon = self.bodies[k]
        x, y, z, yaw = entry.pose
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, d.xquat[self.kin.chuck], np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]))
        d.qpos[adr:adr + 3] = self.kin.to_world(d, np.array([x, y, z]))
        d.qpos[adr + 3:adr + 7] = quat
        d.qvel[dof:dof + 6] = 0.0
        m.body_gravcomp[body] = 0.0
        for mon in (tool_mon, part_mon):
            sim.reset_monitor(sim.monitor_names[mon])
        entry.body = k
        self.holder[k] = entry
        self.updates.append((sim.time_s, entry.name, None))

    def _at_rest(self, k: int) -> bool:
        dof = self.bodies[k][3]
        return float(np.max(np.abs(self.sim.data.qvel[dof:dof + 3]))) < REST_SPEED_M_PER_S

    def _inside(self, sim, k: int) -> bool:
        r = sim.run[0]
        p = sim.data.qpos[self.bodies[k][2]:self.bodies[k][2] + 3]
        return bool(np.all(p >= r["workspace_lo"]) and np.all(p <= r["workspace_hi"]) and np.all(np.isfinite(p)))

    def _sleep(self, k: int) -> None:
        """Body k parked; its part's pose back to the task if it was touched or pushed (module doc)."""
        sim, d = self.sim, self.sim.data
        entry = self.holder[k]
        body, _, adr, dof, tool_mon, part_mon = self.bodies[k]
        pose = self.kin.body_pose(d, body)
        pushed = math.hypot(pose[0] - entry.pose[0], pose[1] - entry.pose[1]) > MOVED_M
        hits = [(what, sim.contacts[mon]) for what, mon in (("the tool", tool_mon), ("the part in play", part_mon))
                if float(sim.contacts[mon]["max_force_n"]) > 0.0]
        touched = bool(hits)
        if (touched or pushed) and not entry.touched:
            entry.touched = (" and ".join(f"{what} (up to {float(c['max_force_n']) * 1e6:.4g} uN, first at t = "
                                          f"{float(c['first_contact_s']):.4g} s)" for what, c in hits)
                             if touched else "another part (pushed)")
        if touched or pushed:
            entry.moved = True
            entry.pose = pose
        self._park(k)
        self.updates.append((sim.time_s, entry.name, tuple(float(v) for v in entry.pose)))
        if touched or pushed:
            self.on_moved(entry)

    def _lose(self, k: int) -> None:
        """Body k left the workspace: its part is gone (the task hears of it as moved, pose None)."""
        entry = self.holder[k]
        self.resting.pop(entry.name, None)
        entry.moved, entry.pose = True, None
        self._park(k)
        self.on_moved(entry)

    def _park(self, k: int) -> None:
        m, d = self.sim.model, self.sim.data
        body, _, adr, dof, *_ = self.bodies[k]
        d.qpos[adr:adr + 3], d.qpos[adr + 3:adr + 7] = obstacle_park_pos(k), (1.0, 0.0, 0.0, 0.0)
        d.qvel[dof:dof + 6] = 0.0
        m.body_gravcomp[body] = 1.0
        self.holder[k].body = -1
        self.holder[k] = None

    def finish(self) -> None:
        """The run ends: every obstacle body's part back to the task (as in _sleep)."""
        for k, entry in enumerate(self.holder):
            if entry is not None:
                self._sleep(k)

