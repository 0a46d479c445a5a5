"""Pick-and-place's parameters ([task] with kind = "pick_and_place") and their cross-checks against
the layout: dataclasses only (microrobot.schema.params and tasks/params.py; nothing of the kernel)."""
from __future__ import annotations

import dataclasses
import math

from microrobot.schema.params import ScenarioError, param, section
from microrobot.tasks.params import MoveParams, PartParams, SiteParams, TaskParams, check_part_task, check_sites_and_parts, \
    check_tray_clearance

PHASES = ("move", "approach", "grasp", "lift", "rotate", "place", "release", "retract")
# The move to the site turns the part as it goes (a cycle with "rotate" after it turns it there instead).
DEFAULT_CYCLE = ["move", "approach", "grasp", "lift", "move", "place", "release", "retract"]


@dataclasses.dataclass(frozen=True)
class ApproachParams:
    """Coming down onto a surface: fast to a stand-off, then a guarded descent."""

    standoff_m: float = param(10e-6, "m", "gap left by the fast motion before the guarded descent", "positive")
    descent_speed_m_per_s: float = param(100e-6, "m/s", "speed of the guarded descent", "positive")
    contact_threshold_n: float = param(5e-6, "N", "force-sensor reading (tared) that means contact", "positive")
    seat_force_n: float = param(10e-6, "N", "pick: force the backstop rests on the part's top with", "positive")
    seat_s: float = param(0.03, "s", "pick: how long it rests there before gripping", "nonnegative")
    timeout_s: float = param(1.0, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class GraspParams:
    grip_force_n: float = param(200e-6, "N", "grip force each finger presses the part with", "positive")
    gap_m: float = param(5e-6, "m", "the fingers close fast to this gap to the part", "positive")
    close_speed_m_per_s: float = param(50e-6, "m/s", "then at this speed until they touch it, then under force "
                                       "control", "positive")
    settle_s: float = param(0.03, "s", "hold once the grip force is reached", "nonnegative")
    timeout_s: float = param(0.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class PlaceParams:
    force_n: float = param(50e-6, "N", "placement force (force control)", "positive")
    dwell_s: float = param(0.2, "s", "how long the placement force is held", "nonnegative")
    max_force_n: float = param(100e-6, "N", "peak part-wafer force above which the placement fails", "positive")
    timeout_s: float = param(1.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class ReleaseParams:
    strategy: str = param("press", "-", "plain: open the fingers holding the placement force; press: press "
                          "harder while they open, so the wafer's friction holds the part against finger "
                          "adhesion", choices=("plain", "press"))
    press_force_n: float = param(80e-6, "N", "press: the force reached before, and held while, the fingers open",
                                 "positive")
    relax_force_n: float = param(1e-6, "N", "the grip force is lowered to this before the fingers open",
                                 "positive")
    timeout_s: float = param(0.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class PickAndPlaceParams(MoveParams, TaskParams):
    """task.kind = "pick_and_place": the sites, the parts and the cycle of phases each part goes through."""

    kind: str = param("pick_and_place", "-", "what the robot does (registry.TASK_KINDS)")
    phases: list[str] = param(list(DEFAULT_CYCLE), "-", "the phases every part goes through, in "
                              f"order (from {', '.join(PHASES)})")
    sites: list[SiteParams] = param([], "-", "the sites on the process wafer ([[task.sites]])")
    parts: list[PartParams] = param([], "-", "the parts, in order ([[task.parts]])")
    travel_height_m: float = param(1e-3, "m", "lateral moves: the tool's (or held part's) lowest point this far "
                                   "above the wafer", "positive")
    tolerance_m: float = param(1e-6, "m", "a placed part succeeds within this of its site in x and y",
                               "positive")
    tolerance_rad: float = param(1e-3, "rad", "and within this of its orientation", "positive")
    backstop: str = param("always", "-", "always: the backstop touches the part throughout; pick: only until it "
                          "is gripped (afterwards the fingers' friction alone carries it)", choices=("always", "pick"))
    collision_limit_n: float = param(1e-3, "N", "a contact force above this where force control is off is a "
                                     "crash: the part in play fails (outside approach, grasp, place, release)", "positive")
    approach: ApproachParams = section(ApproachParams, "approach and place: coming down")
    grasp: GraspParams = section(GraspParams, "grasp")
    place: PlaceParams = section(PlaceParams, "place")
    release: ReleaseParams = section(ReleaseParams, "release")


def check(s, origin) -> None:
    """Cross-checks of a pick-and-place task against its layout (one-line errors)."""
    check_part_task(s, origin)
    t, lay = s.task, s.layout
    if lay.gripper_axis is None or lay.parts.rows * lay.parts.cols == 0:
        raise ScenarioError(origin("task.kind"), "task.kind", "a layout with a gripper and parts "
                            "(layout.parts.rows, cols) for pick_and_place", t.kind)
    for i, ph in enumerate(t.phases):
        if ph not in PHASES:
            key = f"task.phases[{i}]"
            raise ScenarioError(origin(key), key, f"one of {', '.join(PHASES)}", ph)
    order = [p for p in t.phases if p in ("approach", "grasp", "place", "release")]
    if order[:1] != ["approach"] or order.count("grasp") != 1 or order.count("place") != 1 or \
            order.count("release") != 1 or order.index("grasp") > order.index("place") or \
            order.index("place") > order.index("release"):
        raise ScenarioError(origin("task.phases"), "task.phases", "approach, grasp, place and release once each, "
                            "in that order", t.phases)
    r_ok = lay.wafer.diameter_m / 2 - 1e-3
    check_sites_and_parts(t, lay, origin, off_wafer=lambda site: f"a site on the wafer (within {r_ok:g} m of its "
                          "centre)" if math.hypot(site.x_m, site.y_m) > r_ok else None)
    grip = lay.axes[lay.gripper_axis]
    available = grip.motor.K_f * grip.motor.current_limit_a - grip.friction.F_s
    if lay.tool.finger_stiffness_n_per_m > 0:
        available = min(available, lay.tool.finger_stiffness_n_per_m * 2e-4)  # the fingertip's stroke
    forces = [("task.grasp.grip_force_n", t.grasp.grip_force_n)] + \
        [(f"task.parts[{i}].grip_force_n", j.grip_force_n) for i, j in enumerate(t.parts)]
    for key, force in forces:
        if force >= available:
            raise ScenarioError(origin(key), key, f"less than the gripper can give ({available:.3g} N)", force)
    check_tray_clearance(lay, origin)
    mu_g = lay.parts.friction * 9.81
    for name in lay.stack.work:
        st = lay.axes[name]
        if lay.kind(name).linear and st.max_acc >= mu_g:
            key = f"layout.axes.{name}.max_acc"
            raise ScenarioError(origin(key), key, f"< parts.friction * g = {mu_g:.3g} m/s^2, so that parts resting "
                                "on the moving chuck do not slide", st.max_acc)
