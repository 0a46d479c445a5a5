"""The insertion task's keys ([task] with kind = "insertion"): dataclasses only, nothing of the kernel.

A pin (layout.parts: size_m wide, height_m long; a square silicon pin 200 x 200 um, 600 um long)
is taken from its tray slot and inserted into a square hole of a plate lying on the process
wafer. One plate piece per hole: a through-hole of side size_m + 2 * clearance_m in a plate
whose thickness is the hole depth (the wafer surface is the hole's floor), with a chamfer
chamfer_width_m wide (measured horizontally) around its mouth, whose face's normal makes
chamfer_angle_rad with the insertion axis (pi/4: a 45-degree chamfer; its depth is
chamfer_width_m * tan(chamfer_angle_rad)).

The phases: pick (as pick-and-place), move over the hole, guarded approach onto the plate,
search (the pin landed on the plate's top outside the chamfer: a spiral under force control of
the insertion axis until the pin drops), chamfer crossing and insertion (force control along the
insertion axis, the lateral axes in admittance), release, retract.
"""
from __future__ import annotations

import dataclasses
import math

from microrobot.schema.params import ScenarioError, param, section
from microrobot.tasks.params import MoveParams, PartParams, SiteParams, TaskParams, check_part_task, check_sites_and_parts, \
    check_tray_clearance, min_site_spacing
from microrobot.tasks.pick_and_place.params import ApproachParams, GraspParams, ReleaseParams

SEARCH_STRATEGIES = ("spiral", "none")
LATERAL_MODES = ("admittance", "motion")


@dataclasses.dataclass(frozen=True)
class PinJobParams(PartParams):
    """One pin to insert ([[task.parts]]): where it is taken from and which hole (site) it goes into."""

    offset_x_m: float = param(0.0, "m", "a deliberate error of where the robot believes the hole is, x (tests "
                              "of the chamfer and the search: the pin arrives this far off the hole)")
    offset_y_m: float = param(0.0, "m", "the same, y")


@dataclasses.dataclass(frozen=True)
class HoleParams:
    """The holes and the plate they are cut in ([task.hole])."""

    clearance_m: float = param(5e-6, "m", "gap between the pin and the hole wall per side (hole side = pin width + "
                               "2 * clearance)", "positive")
    depth_m: float = param(300e-6, "m", "hole depth: the plate's thickness (a through-hole onto the wafer)",
                           "positive")
    chamfer_width_m: float = param(30e-6, "m", "chamfer around the hole's mouth, measured horizontally (0: none)",
                                   "nonnegative")
    chamfer_angle_rad: float = param(math.pi / 4, "rad", "angle between the chamfer face's normal and the insertion "
                                     "axis (the face's slope from horizontal), in (0, pi/2)", "positive")
    friction: float = param(0.3, "-", "pin-hole (and pin-plate) friction coefficient", "positive")
    solimp_dmin: float = param(0.99, "-", "MuJoCo impedance at zero penetration of the pin-plate contacts (solimp[0]; "
                               "the other micro-contacts: 0.9). MuJoCo's friction is regularised: below a creep speed "
                               "~ mu*N/m_pin * (1-d)/d / impratio * (time) the friction force falls short of mu*N; at d = "
                               "0.9 a 56 ug pin sliding a chamfer under 80 uN creeps below ~20 um/s, at 0.99 below "
                               "~3 um/s (tests/test_chamfer.py)", "fraction")
    plate_size_m: float = param(1.5e-3, "m", "outer side of the square plate piece around each hole", "positive")


@dataclasses.dataclass(frozen=True)
class InsertParams:
    """Chamfer crossing and insertion under hybrid control ([task.insert])."""

    depth_m: float = param(250e-6, "m", "how deep the pin's end goes below the plate's top surface", "positive")
    force_n: float = param(60e-6, "N", "axial force the insertion axis presses with (force control)", "positive")
    max_force_n: float = param(90e-6, "N", "an axial force at or above this while the pin does not advance is "
                               "blocked (jammed); below what tilts the pin in the fingers (a stalled pin's force is "
                               "raised by half per stall_s up to this)", "positive")
    lateral: str = param("admittance", "-", "admittance: the lateral axes' reference yields to the measured lateral "
                         "force (control.gains.admittance_*); motion: they hold their position (a rigid robot)",
                         choices=LATERAL_MODES)
    approach_speed_m_per_s: float = param(50e-6, "m/s", "guarded descent onto the plate", "positive")
    stall_speed_m_per_s: float = param(5e-6, "m/s", "the pin advances slower than this ...", "positive")
    stall_s: float = param(0.5, "s", "... for this long (longer than the admittance's 1/omega_n): it does not advance (blocked if the axial force is at "
                           "max_force_n, else stalled)", "positive")
    timeout_s: float = param(10.0, "s", "no insertion to depth_m within this: the pin fails", "positive")


@dataclasses.dataclass(frozen=True)
class SearchParams:
    """Finding the hole when the pin lands on the plate's top outside the chamfer ([task.search]).

    spiral: an Archimedean spiral r = pitch * phi / (2 pi) around the landing point at constant
    path speed, the insertion axis in force control at force_n (the pin slides on the top surface);
    the pin is over the hole (chamfer included) when the plate stops carrying it and it then drops:
    the tool sensor reads below force_n / 4, the lateral axes hold, the axis advances drop_m. A pitch
    below chamfer width + clearance cannot step over the hole's mouth (the widest window the pin's
    edge can fall into)."""

    strategy: str = param("spiral", "-", "spiral (see above) or none (a pin landing on the plate fails)",
                          choices=SEARCH_STRATEGIES)
    pitch_m: float = param(20e-6, "m", "distance between the spiral's turns (< chamfer_width_m + clearance_m)",
                           "positive")
    radius_m: float = param(100e-6, "m", "the search area: the spiral stops at this radius", "positive")
    speed_m_per_s: float = param(200e-6, "m/s", "path speed along the spiral", "positive")
    force_n: float = param(30e-6, "N", "axial force the pin slides on the plate with", "positive")
    drop_m: float = param(5e-6, "m", "where the plate stops carrying the pin (the tool sensor below a quarter of "
                          "force_n), the axis advancing this far from there means the pin found the mouth", "positive")
    timeout_s: float = param(10.0, "s", "the search fails after this (the full 100 um spiral takes ~8 s)", "positive")


@dataclasses.dataclass(frozen=True)
class InsertionParams(MoveParams, TaskParams):
    """task.kind = "insertion": the holes, the pins and their cycle (module doc)."""

    kind: str = param("insertion", "-", "what the robot does (registry.TASK_KINDS)")
    sites: list[SiteParams] = param([], "-", "the holes on the process wafer ([[task.sites]])")
    parts: list[PinJobParams] = param([], "-", "the pins, in order ([[task.parts]])")
    travel_height_m: float = param(1e-3, "m", "lateral moves: the held pin's lowest point this far above the "
                                   "plate", "positive")
    collision_limit_n: float = param(1e-3, "N", "a contact force above this while travelling is a crash: the "
                                     "pin in play fails", "positive")
    hole: HoleParams = section(HoleParams, "the holes and their plate")
    insert: InsertParams = section(InsertParams, "chamfer crossing and insertion")
    search: SearchParams = section(SearchParams, "finding the hole")
    approach: ApproachParams = section(ApproachParams, "coming down onto the pin and onto the plate")
    grasp: GraspParams = section(GraspParams, "grasp")
    release: ReleaseParams = section(ReleaseParams, "release (strategy press: with task.insert.force_n)")


def grip_depth(layout) -> float:
    """How far the fingers reach down a held pin from its top [m]: the backstop's lowest point above the
    finger ends (a backstop tip; else the part's own size)."""
    t = layout.tool
    return -(t.tip_below_fingers_m + t.tip_radius_m) if t.tip_below_fingers_m + t.tip_radius_m < 0 else \
        layout.parts.size_m


def hole_width(s) -> float:
    """Side of the square hole [m]: the pin's width plus the clearance on both sides."""
    return s.layout.parts.size_m + 2 * s.task.hole.clearance_m


def chamfer_depth(h: HoleParams) -> float:
    """Vertical depth of the chamfer [m]."""
    return h.chamfer_width_m * math.tan(h.chamfer_angle_rad)


def check(s, origin, grip_depth_m: float | None = None) -> None:
    """Cross-checks of an insertion task against its layout (one-line errors naming the key).

    grip_depth_m: how far the fingers reach down the pin from its top (None: grip_depth(layout)); the pin
    sticks out below the fingers by height - grip_depth_m, the most it can go into a hole."""
    check_part_task(s, origin)
    t, lay = s.task, s.layout
    if lay.gripper_axis is None or lay.parts.rows * lay.parts.cols == 0:
        raise ScenarioError(origin("task.kind"), "task.kind", "a layout with a gripper and parts "
                            "(layout.parts.rows, cols) for insertion", t.kind)
    if grip_depth_m is None:
        grip_depth_m = grip_depth(lay)
    h, p = t.hole, lay.parts
    width = hole_width(s)
    if p.size_m >= width:
        raise ScenarioError(origin("layout.parts.size_m"), "layout.parts.size_m",
                            f"a pin narrower than its hole (task.hole: side {width:g} m)", p.size_m)
    if not 0 < h.chamfer_angle_rad < math.pi / 2:
        raise ScenarioError(origin("task.hole.chamfer_angle_rad"), "task.hole.chamfer_angle_rad",
                            "an angle in (0, pi/2) rad", h.chamfer_angle_rad)
    if not 0 < h.solimp_dmin < 0.999:
        raise ScenarioError(origin("task.hole.solimp_dmin"), "task.hole.solimp_dmin",
                            "in (0, 0.999) (below the micro-contacts' dmax, solimp[1] = 0.999)", h.solimp_dmin)
    margin = h.plate_size_m / 2 - (width / 2 + h.chamfer_width_m)
    if margin < 50e-6:
        limit = h.plate_size_m / 2 - width / 2 - 50e-6
        raise ScenarioError(origin("task.hole.chamfer_width_m"), "task.hole.chamfer_width_m",
                            f"<= {limit:g} m (the hole and its chamfer inside the plate piece of side "
                            f"{h.plate_size_m:g} m, with 50 um of plate left around it)", h.chamfer_width_m)
    if chamfer_depth(h) >= h.depth_m:
        raise ScenarioError(origin("task.hole.chamfer_angle_rad"), "task.hole.chamfer_angle_rad",
                            f"a chamfer shallower than the hole (its depth {chamfer_depth(h):g} m >= "
                            f"task.hole.depth_m = {h.depth_m:g})", h.chamfer_angle_rad)
    if t.insert.depth_m > h.depth_m:
        raise ScenarioError(origin("task.insert.depth_m"), "task.insert.depth_m",
                            f"<= task.hole.depth_m = {h.depth_m:g} m", t.insert.depth_m)
    height = p.height_m or p.size_m
    covered = grip_depth_m
    reach = height - covered
    if t.insert.depth_m >= reach:
        raise ScenarioError(origin("task.insert.depth_m"), "task.insert.depth_m",
                            f"< {reach:g} m (what the pin sticks out below the fingers: height {height:g} m "
                            f"less the {covered:g} m they hold)", t.insert.depth_m)
    if t.insert.max_force_n <= t.insert.force_n:
        raise ScenarioError(origin("task.insert.max_force_n"), "task.insert.max_force_n",
                            f"> task.insert.force_n = {t.insert.force_n:g} N", t.insert.max_force_n)
    if t.search.pitch_m >= h.chamfer_width_m + h.clearance_m:
        raise ScenarioError(origin("task.search.pitch_m"), "task.search.pitch_m",
                            f"< chamfer_width_m + clearance_m = {h.chamfer_width_m + h.clearance_m:g} m (a coarser "
                            "spiral can step over the hole)", t.search.pitch_m)
    r_ok = lay.wafer.diameter_m / 2 - h.plate_size_m / 2 * math.sqrt(2)
    # Two plate pieces (squares of side plate_size_m, each at its hole's yaw) never overlap beyond their
    # diagonal; the pin and the fingers need min_site_spacing (tasks/params.py).
    spacing = max(min_site_spacing(lay), h.plate_size_m * math.sqrt(2))
    check_sites_and_parts(t, lay, origin, "hole", "pin", lambda site: f"a hole on the wafer (its plate piece within "
                          f"{r_ok:g} m of the wafer's centre)" if math.hypot(site.x_m, site.y_m) > r_ok else None,
                          min_spacing_m=spacing, spacing_why=f"the plate pieces' diagonal {h.plate_size_m * math.sqrt(2):g} "
                          "m, or the pin's and the closed fingers' reach, whichever is larger")
    check_tray_clearance(lay, origin)
