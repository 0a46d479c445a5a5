"""Peg-in-hole insertion (task.kind = "insertion"): pins from the tray into the holes of a plate on the
process wafer (params.py: keys and the geometry; plant/model.py: the plate and the pin-hole monitor).

Each pin's cycle, every step ending on a condition the kernel detects at the exact step:

  pick      over its tray slot, guarded descent onto its top (the backstop), grasp, lift (the skills
            pick-and-place uses); the pin rests off its slot's centre by a seeded offset within
            layout.parts.pocket_tolerance_m: the closing fingers centre it across their faces, not along
            them, so it hangs off the tool's axis by the rest and arrives off the hole by it
  move      over the hole (plus the job's deliberate offset), turned to the hole's orientation
  approach  guarded descent of the pin's end onto the plate: contact (tool force sensor), or the pin's
            end passing the plate's top untouched (it is over the hole)
  search    landed on the plate's top (its end not below it): an Archimedean spiral around the
            landing point, pitch task.search.pitch_m, under force control of Z at task.search.force_n,
            until Z advances task.search.drop_m (the pin dropped into the chamfer) or the spiral
            reaches task.search.radius_m (fails: "search: ...")
  insert    Z under force control at task.insert.force_n, the lateral axes in admittance (or held in
            position: task.insert.lateral = "motion"), until the pin's end is task.insert.depth_m below
            the plate's top; the pin-hole monitor counts |lateral| / |axial| of the true contact force
            while the end is within the chamfer's depth (chamfer_force_ratio); no advance for
            task.insert.stall_s raises the force command by half up to task.insert.max_force_n, and no
            advance there is blocked (jammed)
  release   Z holds its position, the grip relaxes, the fingers open
  retract   Z up to the travel height (checked: the pin stayed in the hole)
"""
from __future__ import annotations

import math

import numpy as np

from microrobot.control.registry import MOTION
from microrobot.control.trajectory import set_hold, set_ramp
from microrobot.kernel.loop import STOP_AXIS_NEAR, STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_SENSOR_ABOVE, STOP_TIME
from microrobot.plant.model import CHUCK_TOP_Z, finger_reach, part_slot, tip_reach, tray_parts
from microrobot.physics.monitors import ratio_median, reset_vector
from microrobot.schema.params import ScenarioError
from microrobot.tasks import skills
from microrobot.tasks.base import PhaseFailed, Stop, Task
from microrobot.tasks.insertion.model import MONITOR, plate_top
from microrobot.tasks.insertion.params import chamfer_depth, hole_width
from microrobot.tasks.insertion.results import PinResult, pins_table, summary
from microrobot.tasks.kinematics import ChuckKinematics
from microrobot.tasks.part import HandledPart

TOOL, GRIP = "tool", "grip"
TRAVEL_GUARDS = ("tip_wafer", "finger_left", "finger_right")
SEARCH_CHORD_RAD = math.pi / 8  # the spiral as straight chords of this angle (16 per turn)
INSERTED_TOLERANCE_M = 5e-6  # inserted: the pin's end within this of task.insert.depth_m after the retract


class InsertionTask(Task):
    """Runs every pin's cycle (module doc)."""

    def __init__(self, scenario, sim):
        super().__init__(scenario, sim)
        p, lay = scenario.task, scenario.layout
        self.p, self.lay = p, lay
        self.z_axis = lay.force_axis()
        if self.z_axis is None:
            raise ScenarioError("<task>", "force.axis", "one linear stage along the tool's approach")
        self.grip = lay.gripper_axis
        self.lateral = [n for n in sim.axis_names if n not in (self.grip, self.z_axis)]
        self.direction = lay.pressing_direction(self.z_axis)
        self.kin = ChuckKinematics(sim)
        self.part = HandledPart(sim, self.kin)
        self.ctx = skills.Context(sim=sim, layout=lay, kin=self.kin, move_tolerance_m=p.move_tolerance_m,
                                  move_tolerance_rad=p.move_tolerance_rad, move_timeout_s=p.move_timeout_s)
        self.z_wafer = CHUCK_TOP_Z + lay.wafer.thickness_m
        self.width = lay.parts.size_m
        self.height = lay.parts.height_m or lay.parts.size_m
        self.plate_top = plate_top(scenario)
        self.chamfer_depth = chamfer_depth(p.hole)
        self.finger_depth = max(0.0, finger_reach(lay) - tip_reach(lay) - lay.tool.tip_radius_m)
        self.monitor = sim.monitor_names.index(MONITOR)
        self.sites = {site.name: site for site in p.sites}
        self.pins = [PinResult(slot=j.slot, site=j.site) for j in p.parts]
        rng = np.random.default_rng([int(scenario.sensors.seed), 16])
        tol = lay.parts.pocket_tolerance_m
        self.pocket = [tuple(rng.uniform(-tol, tol, 2)) if tol > 0 else (0.0, 0.0) for _ in p.parts]
        self.holding = False
        self._job = -1
        self._gen = None
        self._recovering = False
        self._cycle_start = 0.0
        self.done = False

    # --- the runner's interface ------------------------------------------------------------

    @property
    def parts_total(self) -> int:
        return len(self.pins)

    @property
    def parts_done(self) -> int:
        return min(self._job, len(self.pins))

    def start(self, sim) -> None:
        for name in sim.axis_names:
            set_hold(sim.axis(name)["control"]["reference"], sim.position(name))
        self._next_job(sim, "start")

    def on_event(self, sim) -> None:
        stop = sim.fired_stop
        if stop.guard:
            self._fail(sim, stop.reason.format(t=sim.time_s, pos=self.part.world_text(sim.data)))
            return
        self._resume(sim, stop)

    def initial_parts(self) -> list:
        out = []
        for name, (x, y, z, yaw) in tray_parts(self.lay):
            k = next((i for i, j in enumerate(self.p.parts) if j.slot == name), None)
            dx, dy = self.pocket[k] if k is not None else (0.0, 0.0)
            out.append((name, (x + dx, y + dy, self.z_wafer + self.height / 2, yaw)))
        return out

    def results(self, t_end_s: float) -> dict:
        for k, r in enumerate(self.pins):
            if k >= max(self._job, 0) and not r.success and not r.failure_reason:
                r.failure_reason = (f"not finished: the run ended at t = {t_end_s:.4g} s (duration_s)"
                                    + (f" in the {self.ctx.phase} phase" if k == self._job else ""))
        return {"parts": [r.as_dict() for r in self.pins], "summary": summary(self.pins, t_end_s)}

    def table(self, results: dict) -> str:
        return pins_table(results["parts"], results["summary"])

    # --- driving the cycle ------------------------------------------------------------------

    def _next_job(self, sim, reason: str) -> None:
        self._job += 1
        if self._job >= len(self.pins):
            self.log(sim.time_s, "task done", reason)
            self.done = True
            sim.run[0]["end_step"] = sim.step_index
            sim.set_stops([])
            return
        self._cycle_start = sim.time_s
        self._recovering = False
        self._gen = self._cycle(sim, self._job)
        self._resume(sim, None)

    def _resume(self, sim, stop) -> None:
        try:
            stops = self._gen.send(stop) if stop is not None else next(self._gen)
        except StopIteration:
            if self._recovering:
                self._next_job(sim, "gripper cleared")
            else:
                self._finish(sim)
            return
        except PhaseFailed as exc:
            if self._recovering:
                self._next_job(sim, f"gripper not cleared: {exc}")
            else:
                self._fail(sim, str(exc))
            return
        sim.set_stops(list(stops) + self._guards(sim))

    def _guards(self, sim) -> list:
        out = []
        if self.part.active:
            out.append(Stop(STOP_BODY_OUTSIDE, index=self.part.qpos_adr, guard=True,
                            reason="the pin left the workspace at t = {t:.4g} s, at {pos}"))
        if self.ctx.phase in ("move", "lift", "retract"):
            limit = self.p.collision_limit_n
            for name in TRAVEL_GUARDS:
                out.append(Stop(STOP_CONTACT_ABOVE, index=sim.monitor_names.index(name), value=limit, guard=True,
                                reason=f"collision: {name} contact above {limit:g} N in the {self.ctx.phase} phase "
                                       "at t = {t:.4g} s"))
        return out

    def _finish(self, sim) -> None:
        r = self.pins[self._job]
        r.cycle_time_s = sim.time_s - self._cycle_start
        r.success = bool(r.inserted)
        self.log(sim.time_s, f"pin {self._job + 1} ({r.slot} -> {r.site}): " + ("inserted" if r.success else "failed"),
                 "retract done" if r.success else r.failure_reason)
        self._next_job(sim, "pin done")

    def _fail(self, sim, reason: str) -> None:
        r = self.pins[self._job]
        r.success, r.inserted, r.failure_reason = False, False, reason
        r.cycle_time_s = sim.time_s - self._cycle_start
        self._forces(sim, r)
        self.log(sim.time_s, f"pin {self._job + 1} ({r.slot} -> {r.site}): failed", reason)
        self._recovering = True
        self._gen = self._recover(sim)
        self._resume(sim, None)

    def _recover(self, sim):
        ctx = self.ctx
        ctx.phase = "recover"
        c = sim.contacts[self.monitor]
        c["ratio_on"] = 0
        if self.part.active:
            self.part.park(sim)
        self.holding = False
        for n in [self.z_axis, self.grip] + self.lateral:
            sim.set_mode(n, "motion")
            set_hold(sim.axis(n)["control"]["reference"], sim.position(n))
        yield from skills.move_axes(ctx, {self.grip: self.lay.axes[self.grip].home,
                                          self.z_axis: self.z_for_height(sim, self.p.travel_height_m)}, check=False)

    # --- geometry --------------------------------------------------------------------------

    def z_for_height(self, sim, height: float, below_tip: bool = True) -> float:
        """The Z axis position putting the tool's lowest point (with below_tip: the finger ends, or the
        held pin's end) `height` above the wafer's top."""
        depth = (max(self.finger_depth, self.height) if self.holding else self.finger_depth) if below_tip else 0.0
        lowest_now = self.kin.tip_height(sim.data) - depth
        return sim.position(self.z_axis) - self.direction * ((self.z_wafer + height) - lowest_now)

    def pin_depth(self, sim) -> float:
        """How far the pin's end is below the plate's top [m] (negative: above it)."""
        return float(self.plate_top - (self.part.pose(sim.data)[2] - self.height / 2))

    def _forces(self, sim, r) -> None:
        c = sim.contacts[self.monitor]
        r.peak_axial_force_n, r.peak_lateral_force_n = float(c["max_axial_n"]), float(c["max_lateral_n"])

    # --- one pin's cycle --------------------------------------------------------------------

    def _cycle(self, sim, k: int):
        ctx, p, job, r = self.ctx, self.p, self.p.parts[k], self.pins[k]
        site = self.sites[job.site]
        i, j = (int(v) for v in job.slot.split("_"))
        slot_xy = part_slot(self.lay, i, j)
        reset_vector(sim.contacts[self.monitor])

        def phase(name):
            ctx.phase = name
            self.log(sim.time_s, f"pin {k + 1} ({job.slot} -> {job.site}): {name}", "")

        phase("move")
        yield from skills.move_over(ctx, self.z_axis, self.z_for_height(sim, p.travel_height_m), self.lateral,
                                    slot_xy, 0.0)
        phase("approach")
        dx, dy = self.pocket[k]
        self.part.activate(sim, (slot_xy[0] + dx, slot_xy[1] + dy, self.z_wafer + self.height / 2))
        self.part_updates.append((sim.time_s, job.slot, None))
        self.part.reset_monitors(sim)
        ap = p.approach
        standoff = self.z_for_height(sim, self.height + ap.standoff_m, below_tip=False)
        yield from skills.descend_to_contact(ctx, self.z_axis, standoff, self.direction, TOOL,
                                             ap.descent_speed_m_per_s, ap.contact_threshold_n, ap.timeout_s)
        yield from skills.force_hold(ctx, self.z_axis, TOOL, ap.seat_force_n, self.direction, ap.seat_s)
        phase("grasp")
        g = p.grasp
        force = job.grip_force_n or g.grip_force_n
        yield from skills.grasp(ctx, self.grip, GRIP, self.width / 2 + g.gap_m, g.close_speed_m_per_s, force,
                                min(0.5 * force, ap.contact_threshold_n), g.settle_s, g.timeout_s)
        self.holding = True
        phase("lift")
        sim.set_mode(self.z_axis, "motion")
        yield from skills.move_axes(ctx, {self.z_axis: self.z_for_height(sim, p.travel_height_m)})
        carried = self.kin.tip_height(sim.data) - self.height
        bottom = self.part.pose(sim.data)[2] - self.height / 2
        if abs(bottom - carried) > 20e-6:
            raise PhaseFailed(f"lift: the pin was not carried (its end {bottom * 1e3:.4g} mm, expected "
                              f"{carried * 1e3:.4g} mm above the chuck)")
        phase("move")
        target = (site.x_m + job.offset_x_m, site.y_m + job.offset_y_m)
        yield from skills.move_over(ctx, self.z_axis, self.z_for_height(sim, p.travel_height_m), self.lateral,
                                    target, site.theta_rad)
        phase("approach")
        landed = yield from self._approach_plate(sim)
        t_search = sim.time_s
        if landed == "top":
            phase("search")
            yield from self._search(sim, target)
        r.search_time_s = sim.time_s - t_search
        phase("insert")
        yield from self._insert(sim, r)
        phase("release")
        for n in [self.z_axis] + self.lateral:  # hold where the insertion left them
            set_hold(sim.axis(n)["control"]["reference"], sim.position(n))
            sim.set_mode(n, "motion")
        yield from skills.relax_grip(ctx, self.grip, GRIP, p.release.relax_force_n, p.release.timeout_s)
        self.holding = False
        yield from skills.release(ctx, self.grip, self.lay.axes[self.grip].home)
        phase("retract")
        sim.set_mode(self.z_axis, "motion")
        yield from skills.move_axes(ctx, {self.z_axis: self.z_for_height(sim, p.travel_height_m)})
        r.final_depth_m = self.pin_depth(sim)  # released in a through-hole, the pin may drop to the wafer
        self._forces(sim, r)
        if r.final_depth_m < p.insert.depth_m - INSERTED_TOLERANCE_M:
            r.inserted = False
            r.failure_reason = (f"retract: the pin came out with the gripper (its end {r.final_depth_m * 1e6:.3g} "
                                f"um into the hole, wanted {p.insert.depth_m * 1e6:.3g} um)")
        else:
            r.inserted = True
        x, y, z, yaw = self.part.pose(sim.data)
        self.part_updates.append((sim.time_s, job.slot, (float(x), float(y), float(z), float(yaw))))
        self.part.park(sim)

    def _approach_plate(self, sim):
        """Guarded descent of the pin's end onto the plate: "top" (it touched outside the mouth), "mouth"
        (it touched the chamfer, or passed the plate's top untouched)."""
        ctx, ap, srch = self.ctx, self.p.approach, self.p.search
        plate = self.plate_top - self.z_wafer
        standoff = self.z_for_height(sim, plate + ap.standoff_m)
        sim.set_mode(self.z_axis, "motion")
        yield from skills.move_axes(ctx, {self.z_axis: standoff})
        yield from skills.tare(ctx, TOOL)
        z_mouth = self.z_for_height(sim, plate - srch.drop_m)  # the end past the plate's top
        set_ramp(sim.axis(self.z_axis)["control"]["reference"], sim.time_s, sim.position(self.z_axis),
                 self.direction * self.p.insert.approach_speed_m_per_s)
        fired = yield [Stop(STOP_SENSOR_ABOVE, index=ctx.sensor(TOOL), value=ap.contact_threshold_n, reason="contact"),
                       Stop(STOP_AXIS_NEAR, index=self._axis_index(sim, self.z_axis), value=z_mouth, tol=0.2e-6,
                            reason="over the hole"),
                       skills.deadline(sim.time_s + ap.timeout_s)]
        if fired.timeout:
            raise PhaseFailed(f"approach: no contact with the plate within {ap.timeout_s:g} s")
        # Hold the force the contact was found with while deciding (the chamfer or the top).
        skills.set_force(ctx, self.z_axis, TOOL, srch.force_n, self.direction)
        yield from skills.wait(ctx, skills.SETTLE_S, "landed")
        return "mouth" if fired.reason == "over the hole" or self.pin_depth(sim) > 0.5e-6 else "top"

    def _axis_index(self, sim, name: str) -> int:
        return list(sim.axis_names).index(name)

    def _search(self, sim, centre):
        """The spiral around `centre` (chuck frame) under force control of Z (module doc)."""
        ctx, s = self.ctx, self.p.search
        if s.strategy == "none":
            raise PhaseFailed("search: the pin landed on the plate's top outside the chamfer (task.search.strategy "
                              "= none)")
        skills.set_force(ctx, self.z_axis, TOOL, s.force_n, self.direction)
        t0 = sim.time_s
        z0 = sim.position(self.z_axis)
        z_drop = z0 + self.direction * s.drop_m
        phi = math.pi / 2  # r = pitch / 4: the first chord starts near the landing point
        while True:
            r = s.pitch_m * phi / (2 * math.pi)
            if r > s.radius_m:
                raise PhaseFailed(f"search: the hole not found within the search area (radius {s.radius_m * 1e6:g} "
                                  f"um, pitch {s.pitch_m * 1e6:g} um) after {sim.time_s - t0:.3g} s")
            if sim.time_s - t0 > s.timeout_s:
                raise PhaseFailed(f"search: the hole not found within {s.timeout_s:g} s (spiral radius "
                                  f"{r * 1e6:.3g} um)")
            dphi = min(SEARCH_CHORD_RAD, 0.5 * s.pitch_m / max(r, 1e-9))
            phi2 = phi + dphi
            r2 = s.pitch_m * phi2 / (2 * math.pi)
            xy = (centre[0] + r2 * math.cos(phi2), centre[1] + r2 * math.sin(phi2))
            targets = self.kin.solve(sim, self.lateral, xy, None, {self.z_axis: sim.position(self.z_axis)})
            here_xy = np.array(self.kin.to_chuck(sim.data, sim.data.site_xpos[self.kin.tip_site])[:2])
            length = float(np.hypot(xy[0] - here_xy[0], xy[1] - here_xy[1]))
            T = max(length / s.speed_m_per_s, 1e-3)
            for n, v in targets.items():
                if int(sim.axis(n)["control"]["mode"]) != MOTION:
                    sim.set_mode(n, "motion")
                set_ramp(sim.axis(n)["control"]["reference"], sim.time_s, sim.position(n), (v - sim.position(n)) / T)
            fired = yield [Stop(STOP_AXIS_NEAR, index=self._axis_index(sim, self.z_axis), value=z_drop,
                                tol=0.2e-6, reason="dropped"),
                           Stop(STOP_TIME, value=sim.time_s + T, reason="chord")]
            if fired.reason == "dropped":
                for n in self.lateral:
                    set_hold(sim.axis(n)["control"]["reference"], sim.position(n))
                return
            phi = phi2

    def _insert(self, sim, r):
        """Chamfer crossing and insertion to task.insert.depth_m (module doc)."""
        ctx, ins = self.ctx, self.p.insert
        c = sim.contacts[self.monitor]
        plate = self.plate_top - self.z_wafer
        for n in self.lateral:
            set_hold(sim.axis(n)["control"]["reference"], sim.position(n))
            sim.set_mode(n, "admittance" if ins.lateral == "admittance" else "motion")
        force = ins.force_n
        skills.set_force(ctx, self.z_axis, TOOL, force, self.direction)
        z_index = self._axis_index(sim, self.z_axis)
        z_depth = self.z_for_height(sim, plate - ins.depth_m)
        depth0 = self.pin_depth(sim)
        crossing = depth0 < self.chamfer_depth
        c["ratio_on"] = 1 if crossing else 0
        z_chamfer = self.z_for_height(sim, plate - self.chamfer_depth) if crossing else None
        t0 = last_t = sim.time_s
        last_depth = depth0
        while True:
            stops = [Stop(STOP_AXIS_NEAR, index=z_index, value=z_depth, tol=0.2e-6, reason="depth"),
                     Stop(STOP_TIME, value=sim.time_s + ins.stall_s, reason="check"),
                     skills.deadline(t0 + ins.timeout_s)]
            if c["ratio_on"]:
                stops.append(Stop(STOP_AXIS_NEAR, index=z_index, value=z_chamfer, tol=0.2e-6, reason="chamfer crossed"))
            fired = yield stops
            depth = self.pin_depth(sim)
            if fired.reason == "chamfer crossed" or (c["ratio_on"] and depth >= self.chamfer_depth):
                c["ratio_on"] = 0
            if fired.reason == "depth" or depth >= ins.depth_m:
                break
            if fired.timeout:
                self._end_insert(sim, r)
                r.jammed = False
                raise PhaseFailed(f"insert: not at depth {ins.depth_m * 1e6:g} um within {ins.timeout_s:g} s (at "
                                  f"{depth * 1e6:.3g} um)")
            if fired.reason == "check":
                advance = depth - last_depth
                if advance < ins.stall_speed_m_per_s * (sim.time_s - last_t):
                    if force >= ins.max_force_n:
                        self._end_insert(sim, r)
                        r.jammed = True
                        raise PhaseFailed(f"insert: blocked at {depth * 1e6:.3g} um into the hole: the axial force "
                                          f"reached {ins.max_force_n * 1e6:.3g} uN and the pin does not advance")
                    force = min(ins.max_force_n, 1.5 * force)
                    skills.set_force(ctx, self.z_axis, TOOL, force, self.direction)
                last_t, last_depth = sim.time_s, depth
        self._end_insert(sim, r)
        r.jammed = False

    def _end_insert(self, sim, r) -> None:
        c = sim.contacts[self.monitor]
        c["ratio_on"] = 0
        r.chamfer_force_ratio = ratio_median(c["ratio_hist"])
        r.insertion_depth_m = self.pin_depth(sim)
        self._forces(sim, r)
        for n in [self.z_axis] + self.lateral:
            set_hold(sim.axis(n)["control"]["reference"], sim.position(n))
            sim.set_mode(n, "motion")
