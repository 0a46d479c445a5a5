"""The plant: one layout schema for every robot, from the single-stage bench to the Fig. 1 robots.

A layout file (TOML; shipped ones in scenarios/layouts/: single_stage, gantry,
wafer_stage) describes

  [axes.A]    every stage: its kind (linear, rotary, gripper), direction,
              carriage mass, end stops, home, trajectory limits, friction, ripple, motor;
  [stack]     which stage carries which: `tool` from the base to the tool, `work`
              from the base to the wafer chuck;
  [tool]      what the tool chain ends in (a probe tip or a two-finger gripper),
              the direction it approaches the wafer from, and its clearance;
  [contact]   the tip-wafer contact's stiffness (the paper's Eq. 9);
  [wafer], [parts]   the process wafer and the micro-parts tray;
  [adhesion]  gap-dependent adhesion laws per pair (physics/adhesion.py; off by default);
  [thermal]   the structural members' materials and expansion coefficients (physics/thermal.py; the
              drift itself needs a temperature history: the scenario's [thermal]).

A scenario names its layout with `[layout] file = "gantry"` and may override
any of its keys under `[layout]` (or `--set layout.axes.z.carriage_mass_kg=1.2`).

Units: SI. An axis's quantities follow its kind: m, m/s, N on linear stages and
the gripper; rad, rad/s, N*m on rotary stages (LuGre and ripple parameters are
then torques, K_f is N*m/A, the ripple omega is cogging periods per radian).
"""
from __future__ import annotations

import dataclasses
import math
import re

from microrobot.schema.params import ScenarioError, param, section
from microrobot.physics import adhesion as adhesion_laws
from microrobot.physics.adhesion import AdhesionParams
from microrobot.physics.contact import ContactParams
from microrobot.physics.geometric_errors import MAX_COEFFICIENTS, GeometricErrorParams
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.motor import MotorParams
from microrobot.physics.ripple import RippleParams
from microrobot.physics.thermal import LayoutThermalParams
from microrobot.plant.stage_kinds import KINDS

DIRECTIONS = ("x", "y", "z")
APPROACH_VECTORS = {"-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
                    "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0)}
APPROACHES = tuple(APPROACH_VECTORS)
MAX_PARTS = 10_000  # parts per layout: far more than a tray holds; keeps model building bounded
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*$")
# Names the builder gives to its own bodies, geoms and sites: stage names must differ.
RESERVED_NAMES = ("world", "base", "tool", "gripper", "tip", "wafer", "wafer_surface", "chuck", "fixture",
                  "force_sensor", "flexure", "flexure_x", "flexure_y", "flexure_sensor", "finger_left", "finger_right", "fingertip_left", "fingertip_right",
                  "part", "parts_tray", "tool_mount", "work_mount")


@dataclasses.dataclass(frozen=True)
class StageParams:
    """One stage: a linear motor stage, a direct-drive rotary stage or the gripper's finger drive."""

    kind: str = param("linear", "-", "stage kind: what joint, units, encoder and ripple it has",
                      choices=tuple(KINDS))
    direction: str = param("x", "-", "joint axis: travel direction (linear), rotation axis (rotary), finger "
                           "opening direction (gripper)", choices=DIRECTIONS)
    carriage_mass_kg: float = param(1.0, "kg", "mass of this stage's own moving carriage (what it carries is "
                                    "added from the layout); for a gripper, the mass of one finger", "mass")
    carriage_inertia_kg_m2: float = param(1e-4, "kg*m^2", "rotor inertia about the axis (rotary stages only)",
                                          "inertia")
    min_pos: float = param(-0.05, "m (rad)", "lower end stop (joint range)")
    max_pos: float = param(0.05, "m (rad)", "upper end stop (joint range)")
    home: float = param(0.0, "m (rad)", "start position")
    max_vel: float = param(0.2, "m/s (rad/s)", "trajectory velocity limit", "positive")
    max_acc: float = param(2.0, "m/s^2 (rad/s^2)", "trajectory acceleration limit", "positive")
    max_jerk: float = param(100.0, "m/s^3 (rad/s^3)", "trajectory jerk limit", "positive")
    friction: LuGreParams = section(LuGreParams, "LuGre friction of the guide (N, m; N*m, rad on a rotary stage)")
    ripple: RippleParams = section(RippleParams, "force ripple (cogging) of the motor")
    motor: MotorParams = section(MotorParams, "motor and amplifier")
    errors: GeometricErrorParams = section(GeometricErrorParams, "geometric errors of a linear stage: "
                                           "straightness and tilts as polynomials of its position (off when empty)")


@dataclasses.dataclass(frozen=True)
class StackParams:
    """Stacking order, from the base outwards."""

    tool: list[str] = param(["x", "y", "z", "theta", "grip"], "-", "stages between the base and the tool, base "
                            "first (a gripper stage comes last)")
    work: list[str] = param([], "-", "stages between the base and the wafer chuck, base first")


@dataclasses.dataclass(frozen=True)
class ToolParams:
    """What the tool chain ends in: a probe tip, or a two-finger microgripper with a probe tip."""

    kind: str = param("gripper", "-", "probe: a sphere tip on an arm; gripper: two fingers and a probe tip",
                      choices=("probe", "gripper"))
    approach: str = param("-z", "-", "direction the tip moves to touch the wafer: -z (down onto a wafer lying on "
                          "its chuck) or horizontal (a wafer standing on a fixture)", choices=APPROACHES)
    body_mass_kg: float = param(0.05, "kg", "tool body below the force sensor (the gripper body; 0 for a bare "
                                "probe)", "mass_or_zero")
    finger_length_m: float = param(0.01, "m", "gripper: finger length below the gripper body", "positive")
    probe_length_m: float = param(0.0299, "m", "probe: from the tool body's origin to the tip sphere's centre",
                                  "positive")
    tip_radius_m: float = param(50e-6, "m", "radius of the probe tip that touches the wafer", "positive")
    tip_below_fingers_m: float = param(2e-4, "m", "gripper: how far the tip's lowest point is below the finger "
                                       "ends (negative: a backstop between the fingers that a gripped part's top "
                                       "rests against)")
    clearance_m: float = param(5e-3, "m", "tip-to-wafer distance with every stage at 0", "positive")
    stiffness_n_per_m: float = param(0.0, "N/m", "gripper: stiffness of the flexure that carries the fingers and "
                                     "the tip along the approach (0: rigid); a compliant gripper", "nonnegative")
    damping_ns_per_m: float = param(0.0, "N*s/m", "gripper: damping of that flexure", "nonnegative")
    stiffness_x_n_per_m: float = param(0.0, "N/m", "compliant gripper: stiffness of the flexure along x (0: rigid "
                                       "laterally, the force sensor's lateral components then come from the "
                                       "flexure's constraint force); > 0 adds an x slide to the flexure body, read "
                                       "as deflection x stiffness (approach -z; with stiffness_y_n_per_m)",
                                       "nonnegative")
    stiffness_y_n_per_m: float = param(0.0, "N/m", "compliant gripper: stiffness of the flexure along y (as "
                                       "stiffness_x_n_per_m)", "nonnegative")
    damping_x_ns_per_m: float = param(0.0, "N*s/m", "compliant gripper: damping of the flexure's x slide",
                                      "nonnegative")
    damping_y_ns_per_m: float = param(0.0, "N*s/m", "compliant gripper: damping of the flexure's y slide",
                                      "nonnegative")
    flexure_mass_kg: float = param(2e-5, "kg", "gripper: mass moving on the flexure besides the fingers",
                                   "mass")
    finger_stiffness_n_per_m: float = param(0.0, "N/m", "gripper: stiffness of each fingertip's flexure along the "
                                            "opening direction (0: rigid fingers); the grip-force sensor reads its "
                                            "deflection", "nonnegative")
    finger_damping_ns_per_m: float = param(0.0, "N*s/m", "gripper: damping of each fingertip's flexure",
                                           "nonnegative")
    fingertip_mass_kg: float = param(1e-6, "kg", "gripper: mass of each compliant fingertip", "mass")
    force_sensor: str = param("site", "-", "site: a force sensor between the tool and the stage above it "
                              "(it also feels the tool's weight and inertia); flexure: reads the compliant "
                              "gripper's flexure deflection times its stiffness (a capacitive microforce sensor); "
                              "contact_spring: reads the tip contact's spring force (the paper's bench)",
                              choices=("site", "flexure", "contact_spring"))


@dataclasses.dataclass(frozen=True)
class WaferParams:
    """The process wafer: on a chuck with a 3 x 3 grid of target sites (approach -z), or on a fixture."""

    diameter_m: float = param(0.075, "m", "wafer diameter (side of the plate on a fixture)", "positive")
    thickness_m: float = param(5e-4, "m", "wafer thickness", "positive")
    chuck_mass_kg: float = param(0.5, "kg", "chuck + wafer + parts tray (what a work-chain stage carries)",
                                 "mass")
    target_pitch_m: float = param(0.01, "m", "pitch of the 3 x 3 grid of target sites around the centre",
                                  "positive")


@dataclasses.dataclass(frozen=True)
class PullOffParams:
    """Adhesion of the handled part to each surface: the force that pulls a resting face off [N]."""

    finger_left: float = param(0.0, "N", "part-left finger pull-off force", "nonnegative")
    finger_right: float = param(0.0, "N", "part-right finger pull-off force (a part sticks to the finger that "
                                "holds it harder)", "nonnegative")
    wafer: float = param(0.0, "N", "part-process wafer pull-off force", "nonnegative")
    tray: float = param(0.0, "N", "part-tray pull-off force", "nonnegative")


@dataclasses.dataclass(frozen=True)
class PartsParams:
    """Micro-parts (cubes) on a grid in a tray beside the process wafer, and their contacts."""

    rows: int = param(0, "-", f"rows of parts (rows * cols <= {MAX_PARTS})", "nonnegative")
    cols: int = param(0, "-", "columns of parts", "nonnegative")
    size_m: float = param(300e-6, "m", "cube edge length (100-500 um); a pin's width (square section)", "positive")
    height_m: float = param(0.0, "m", "the part's height (a pin's length, its axis vertical); 0: size_m (a cube)",
                            "nonnegative")
    pocket_tolerance_m: float = param(0.0, "m", "a part rests off its tray slot's nominal centre by a seeded uniform "
                                      "offset within +-this in x and y (sensors.seed; 0: exactly on it)",
                                      "nonnegative")
    pocket_tolerance_rad: float = param(0.0, "rad", "pick-and-place: and turned off the slot's orientation by a seeded "
                                        "uniform angle within +-this (sensors.seed; 0: aligned)", "nonnegative")
    pitch_m: float = param(1e-3, "m", "grid pitch", "positive")
    tray_y_m: float = param(0.046, "m", "tray centre, y, in the chuck frame (beside the wafer)")
    density_kg_per_m3: float = param(2330.0, "kg/m^3", "part material density (silicon)", "positive")
    friction: float = param(0.5, "-", "friction coefficient of every part, finger, tray and wafer-surface contact",
                            "positive")
    contact_timeconst_s: float = param(2e-5, "s", "MuJoCo contact time constant of those contacts (solref; needs "
                                       "dt_s <= contact_timeconst_s / 2)", "positive")
    min_inertia_kg_m2: float = param(2e-14, "kg*m^2", "floor on the handled part's rotational inertia: MuJoCo resolves "
                                     "a free part rocking on its corner contacts at dt = 2e-5 s only above ~1e-14 "
                                     "(a 300 um cube has 9.4e-16, so its rotations run ~20x slow; its translation, "
                                     "weight and grip are exact)", "positive")
    noslip_iterations: int = param(0, "-", "MuJoCo's noslip solver (m.opt.noslip_iterations): after the main "
                                   "solver, up to this many projected Gauss-Seidel sweeps over the friction "
                                   "dimensions alone, without the soft-constraint regularization that lets a held "
                                   "part creep down the fingers (~0.26 um/s at 200 uN per finger). 100 (at noslip_"
                                   "tolerance 1e-16) holds the demo's part to < 1 nm/s, the demo's run taking ~2.5x "
                                   "as long; it acts on every contact of the model. 0: off (the shipped scenarios)",
                                   "nonnegative")
    hold_noslip_iterations: int = param(0, "-", "MuJoCo's noslip solver while a part is held: from a task phase "
                                        "that starts with both fingers on the part in play to the next phase "
                                        "start without (world/cell.py), up to this many sweeps; 0: never",
                                        "nonnegative")
    noslip_primal: bool = param(False, "-", "the noslip solver in MuJoCo's primal form (enable flag "
                                "mjENBL_PRIMALNOSLIP): on the demo's held part it converges in 3 sweeps to "
                                "0.008 nm/s of creep, at less cost per sweep (scripts/grip_creep.py)")
    noslip_tolerance: float = param(1e-16, "-", "the noslip solver's tolerance (m.opt.noslip_tolerance). MuJoCo's "
                                    "default, 1e-6, stops it early at these micronewton forces: the held part then "
                                    "climbs and turns in the grip (+0.19 um/s with the backstop touching)",
                                    "positive")
    wake_distance_m: float = param(1e-4, "m", "pick-and-place: a part not in play (on the tray, or placed) becomes a "
                                   "MuJoCo body with its contacts when a tool geom or the part in play comes this "
                                   "close to touching it (footprints seen from above, or heights), and every part "
                                   "within half of it is one (world/obstacles.py); larger costs solver time while "
                                   "they rest near the tool", "positive")
    pull_off_n: PullOffParams = section(PullOffParams, "adhesion (van der Waals, electrostatic, capillary)")
    adhesion_range_m: float = param(1e-6, "m", "separation up to which adhesion still pulls (the contact gap)",
                                    "positive")


@dataclasses.dataclass(frozen=True)
class CameraParams:
    """A top-view microscope camera (pick-and-place): MuJoCo's offscreen renderer draws what it sees
    (robot/camera.py), and each part is located in its image before the pick (tasks/vision.py)."""

    enabled: bool = param(False, "-", "a camera image locates each part before its pick (needs an OpenGL "
                          "platform for MuJoCo's offscreen renderer: EGL, or OSMesa with MUJOCO_GL=osmesa)")
    mount: str = param("tool", "-", "tool: on the tool (gripper) body, beside the tip by offset_*_m; the robot "
                       "brings it over each slot first. fixed: on the work side over the tray's centre (it rides "
                       "with the chuck, which carries the tray and the wafer), seeing the whole tray",
                       choices=("tool", "fixed"))
    field_of_view_m: float = param(1e-3, "m", "width of the imaged area at the working distance (the image's "
                                   "long side)", "positive")
    width_px: int = param(640, "px", "image width (the pixel pitch on the part is field_of_view_m / width_px)",
                          "positive")
    height_px: int = param(480, "px", "image height", "positive")
    working_distance_m: float = param(0.01, "m", "the distance at which the image is field_of_view_m wide (a "
                                      "perspective lens). fixed: the pinhole this far above the parts' top faces; "
                                      "tool: this far above the tip's lowest point (the image is taken from the "
                                      "travel height, a little further away: the localization uses the true "
                                      "distance)", "positive")
    lens: str = param("perspective", "-", "perspective: a pinhole (off its axis a part shows a dark side face, "
                      "which biases the located centre by ~0.1 px); telecentric: an orthographic projection, the "
                      "same scale at every distance and no side faces (a telecentric microscope objective)",
                      choices=("perspective", "telecentric"))
    supersampling: int = param(3, "-", "the renderer draws this many times the resolution in x and y and each "
                               "pixel averages its block, as a sensor pixel integrates the light over its area "
                               "(MuJoCo's multisampling alone resolves an edge along the pixel grid to half a pixel "
                               "on Mesa's EGL, 3 to ~1/20 px; the cost grows with its square)", "positive")
    offset_x_m: float = param(0.006, "m", "tool mount: the optical axis beside the tip, along the tool's x (clear "
                              "of the 8 mm gripper body)")
    offset_y_m: float = param(0.0, "m", "tool mount: and along the tool's y")
    lighting: str = param("coaxial", "-", "coaxial: a directional light along the optical axis (faces towards "
                          "the camera bright, side faces dark); diffuse: ambient light from every direction "
                          "(less contrast)", choices=("coaxial", "diffuse"))
    light_level: float = param(0.8, "-", "the light's intensity (0: dark, 1: full white)", "fraction")
    exposure_s: float = param(0.01, "s", "the robot holds still this long while the image is taken", "nonnegative")
    # What the robot believes of the camera (robot/camera.py): its calibrated pose is the nominal one off by
    # these, in the camera's own frame (x, y across the image, yaw about the optical axis).
    calibration_error_x_m: float = param(0.0, "m", "the calibrated camera pose's error along the camera's x (image "
                                         "right): every located part is off by it")
    calibration_error_y_m: float = param(0.0, "m", "the calibrated camera pose's error along the camera's y (image "
                                         "up)")
    calibration_error_yaw_rad: float = param(0.0, "rad", "the calibrated camera pose's error about its optical axis: "
                                             "located yaws are off by it, positions by it times their distance from "
                                             "the optical axis")
    noise_std: float = param(0.0, "DN", "image noise: a Gaussian of this standard deviation in grey levels of the "
                             "8-bit image added to every pixel and channel (seeded by sensors.seed; 0: none; the "
                             "camera scenarios use 2, a machine-vision CMOS camera's shot noise at half full well)",
                             "nonnegative")


@dataclasses.dataclass(frozen=True)
class LayoutParams:
    """A robot layout (see module doc)."""

    file: str = param("single_stage", "-", "layout name (scenarios/layouts/NAME.toml) or path")
    name: str = param("", "-", "layout name")
    description: str = param("", "-", "one line about the layout")
    stack: StackParams = section(StackParams, "stacking order")
    axes: dict[str, StageParams] = param({}, "-", "per-stage parameters [layout.axes.A]")
    tool: ToolParams = section(ToolParams, "the tool at the end of the tool chain")
    contact: ContactParams = section(ContactParams, "tip-wafer contact (the paper's Eq. 9)")
    wafer: WaferParams = section(WaferParams, "process wafer")
    parts: PartsParams = section(PartsParams, "micro-parts")
    camera: CameraParams = section(CameraParams, "a top-view microscope camera (off by default)")
    adhesion: AdhesionParams = section(AdhesionParams, "gap-dependent adhesion laws per pair (van der Waals, "
                                       "capillary, electrostatic: physics/adhesion.py); off by default")
    thermal: LayoutThermalParams = section(LayoutThermalParams, "materials of the structural members and their "
                                           "expansion coefficients (thermal drift: physics/thermal.py, the "
                                           "scenario's [thermal])")

    def kind(self, axis: str):
        """The StageKind of stage `axis`."""
        return KINDS[self.axes[axis].kind]

    @property
    def gripper_axis(self) -> str | None:
        """The name of the gripper stage, if the layout has one."""
        return next((n for n, st in self.axes.items() if KINDS[st.kind].fingers), None)

    def pressing_direction(self, axis: str) -> float:
        """+1 if moving stage `axis` towards + presses the tip onto the wafer, -1 if towards -, 0 if it
        cannot (a rotary stage, the gripper, or a linear stage across the approach)."""
        st = self.axes[axis]
        if not KINDS[st.kind].linear:
            return 0.0
        along = APPROACH_VECTORS[self.tool.approach]["xyz".index(st.direction)]
        sign = 1.0 if axis in self.stack.tool else -1.0  # a work-chain stage moves the wafer instead
        return sign * along

    def force_path_is_flexure(self) -> bool:
        """The compliant gripper's flexure is the force sensor (and sits in the force path)."""
        t = self.tool
        return t.force_sensor == "flexure" and t.kind == "gripper" and t.stiffness_n_per_m > 0

    def force_path(self) -> tuple[float, float]:
        """(Stiffness [N/m], damping [N*s/m]) from the force axis's motion to the force its sensor reads:
        the calibrated contact; with a compliant gripper whose flexure is the sensor, the flexure in
        series with the contact, taken quasi-static (the flexure's own resonance, kHz, lies far above
        the force loop) and with the flexure's damping."""
        K, B = self.contact.stiffness_n_per_m, self.contact.damping
        if self.force_path_is_flexure():
            k_f = self.tool.stiffness_n_per_m
            return k_f * K / (k_f + K), self.tool.damping_ns_per_m
        return K, B

    def force_axis(self, requested: str = "") -> str | None:
        """The stage that force control drives: `requested`, or else the one tool-chain linear
        stage that moves along the approach (None if there is not exactly one)."""
        if requested:
            return requested
        along = [n for n in self.stack.tool if self.pressing_direction(n) != 0.0]
        return along[0] if len(along) == 1 else None


def check(layout: LayoutParams, origin) -> LayoutParams:
    """Checks across keys: a possible stacking, names, end stops, friction levels, part counts."""
    tool, work = list(layout.stack.tool), list(layout.stack.work)
    for name in layout.axes:
        key = f"layout.axes.{name}"
        if not _NAME.match(name) or name in RESERVED_NAMES or name.startswith("part_"):
            raise ScenarioError(origin(key), key, "a stage name of letters, digits and _ (starting with a letter), "
                                f"not one of {', '.join(RESERVED_NAMES)} or part_*")
    for where, names in (("layout.stack.tool", tool), ("layout.stack.work", work)):
        for n in names:
            if n not in layout.axes:
                raise ScenarioError(origin(where), where, f"stages declared in layout.axes "
                                    f"({', '.join(layout.axes) or 'none'})", n)
    stacked = tool + work
    for n in layout.axes:
        if stacked.count(n) == 0:
            key = f"layout.axes.{n}"
            raise ScenarioError(origin(key), key, "a stage listed in layout.stack.tool or layout.stack.work", n)
        if stacked.count(n) > 1:
            raise ScenarioError(origin("layout.stack"), "layout.stack",
                                f"each stage exactly once in tool + work ({n!r} appears {stacked.count(n)} times)",
                                stacked)
    grippers = [n for n in stacked if KINDS[layout.axes[n].kind].fingers]
    if len(grippers) > 1:
        raise ScenarioError(origin("layout.stack"), "layout.stack", "at most one gripper stage", grippers)
    if grippers and (grippers[0] not in tool or tool[-1] != grippers[0]):
        raise ScenarioError(origin("layout.stack.tool"), "layout.stack.tool",
                            f"the gripper stage {grippers[0]!r} last in the tool chain (it moves the fingers)", tool)
    if (layout.tool.kind == "gripper") != bool(grippers):
        key = "layout.tool.kind"
        expected = ("a gripper stage at the end of layout.stack.tool for a gripper tool" if not grippers
                    else '"gripper" for a layout with a gripper stage')
        raise ScenarioError(origin(key), key, expected, layout.tool.kind)
    if layout.tool.approach != "-z" and (layout.parts.rows * layout.parts.cols or work):
        key = "layout.tool.approach"
        raise ScenarioError(origin(key), key, "-z for a layout with a work chain or parts (a wafer on a chuck)",
                            layout.tool.approach)
    for name, st in layout.axes.items():
        key = f"layout.axes.{name}"
        if not st.min_pos < st.max_pos:
            raise ScenarioError(origin(key + ".max_pos"), key + ".max_pos", f"> min_pos = {st.min_pos}", st.max_pos)
        if not st.min_pos < st.home < st.max_pos:
            raise ScenarioError(origin(key + ".home"), key + ".home",
                                f"a home strictly inside the end stops ({st.min_pos}, {st.max_pos})", st.home)
        if st.friction.F_s < st.friction.F_c:
            raise ScenarioError(origin(key + ".friction.F_s"), key + ".friction.F_s", f">= F_c = {st.friction.F_c}",
                                st.friction.F_s)
        _check_errors(st, key + ".errors", origin)
    t = layout.tool
    if t.force_sensor == "flexure" and not (t.kind == "gripper" and t.stiffness_n_per_m > 0):
        key = "layout.tool.force_sensor"
        raise ScenarioError(origin(key), key, '"site" or "contact_spring" unless the tool is a gripper with a '
                            'flexure (layout.tool.stiffness_n_per_m > 0)', t.force_sensor)
    if (t.stiffness_x_n_per_m > 0) != (t.stiffness_y_n_per_m > 0) or (
            t.stiffness_x_n_per_m > 0 and not (t.kind == "gripper" and t.stiffness_n_per_m > 0 and t.approach == "-z")):
        key = "layout.tool.stiffness_x_n_per_m" if t.stiffness_x_n_per_m > 0 else "layout.tool.stiffness_y_n_per_m"
        raise ScenarioError(origin(key), key, "lateral flexure stiffnesses both > 0 or both 0, and > 0 only on a "
                            "compliant gripper (layout.tool.stiffness_n_per_m > 0) approaching along -z",
                            getattr(t, key.rsplit(".", 1)[1]))
    if t.kind == "gripper" and t.tip_below_fingers_m < -t.finger_length_m / 2:
        key = "layout.tool.tip_below_fingers_m"
        raise ScenarioError(origin(key), key, f">= -finger_length_m/2 = {-t.finger_length_m / 2} (a backstop "
                            "between the fingers)", t.tip_below_fingers_m)
    n_parts = layout.parts.rows * layout.parts.cols
    if n_parts > MAX_PARTS:
        raise ScenarioError(origin("layout.parts.rows"), "layout.parts.rows",
                            f"rows * cols <= {MAX_PARTS} parts", n_parts)
    adhesion_laws.check(layout.adhesion, layout.parts.pull_off_n, n_parts > 0, origin)
    if layout.parts.pocket_tolerance_rad >= math.pi / 4:
        key = "layout.parts.pocket_tolerance_rad"
        raise ScenarioError(origin(key), key, "< pi/4 (a square part looks the same every quarter turn)",
                            layout.parts.pocket_tolerance_rad)
    _check_camera(layout, n_parts, origin)
    return layout


MAX_IMAGE_PX = 4096  # MuJoCo's offscreen buffer is sized to the image (robot/camera.py)


def _check_camera(layout: LayoutParams, n_parts: int, origin) -> None:
    """The camera: parts to see, an image the renderer can make, each part wide enough in it to be located,
    a lens no wider than 120 degrees, and (fixed mount) the whole tray in view."""
    c, p = layout.camera, layout.parts
    if not c.enabled:
        return
    key = "layout.camera."
    if n_parts == 0:
        raise ScenarioError(origin(key + "enabled"), key + "enabled", "a layout with parts (layout.parts.rows, cols) "
                            "for a camera", c.enabled)
    for name in ("width_px", "height_px"):
        if getattr(c, name) * c.supersampling > MAX_IMAGE_PX:
            raise ScenarioError(origin(key + name), key + name, f"<= {MAX_IMAGE_PX} px with supersampling "
                                f"{c.supersampling} (<= {MAX_IMAGE_PX // c.supersampling} px)", getattr(c, name))
    across = p.size_m / (c.field_of_view_m / c.width_px)
    if across < 10:
        raise ScenarioError(origin(key + "field_of_view_m"), key + "field_of_view_m", f"a part at least 10 px wide "
                            f"in the image (it is {across:.3g} px: field_of_view_m / width_px <= size_m / 10)",
                            c.field_of_view_m)
    if c.field_of_view_m / 2 > c.working_distance_m * math.tan(math.radians(60)):
        raise ScenarioError(origin(key + "working_distance_m"), key + "working_distance_m", "a lens no wider than "
                            f"120 degrees: >= field_of_view_m / (2 tan 60 deg) = "
                            f"{c.field_of_view_m / 2 / math.tan(math.radians(60)):.3g} m", c.working_distance_m)
    margin = p.size_m * math.sqrt(2) + 2 * p.pocket_tolerance_m
    seen = min(c.field_of_view_m, c.field_of_view_m * c.height_px / c.width_px)
    if c.mount == "fixed":
        span = max(p.cols - 1, p.rows - 1) * p.pitch_m + margin
        what = "the whole tray"
    else:
        span, what = margin, "a part anywhere in its pocket"
    if span > seen:
        raise ScenarioError(origin(key + "field_of_view_m"), key + "field_of_view_m", f"{what} in view: the "
                            f"image's short side >= {span:.3g} m", c.field_of_view_m)


ERROR_LIMITS = {"m": 1e-4, "rad": 1e-2}  # |coefficient| beyond this is no precision stage (0.1 mm, 10 mrad)


def _check_errors(st: StageParams, key: str, origin) -> None:
    """Geometric errors: on linear stages only, at most five coefficients, no straightness along the travel."""
    for f in dataclasses.fields(GeometricErrorParams):
        c = getattr(st.errors, f.name)
        k = f"{key}.{f.name}"
        if not c:
            continue
        if not KINDS[st.kind].linear:
            raise ScenarioError(origin(k), k, f"geometric errors on linear stages only (this one is {st.kind})", c)
        if len(c) > MAX_COEFFICIENTS:
            raise ScenarioError(origin(k), k, f"at most {MAX_COEFFICIENTS} coefficients c0..c4", c)
        if f.name == f"straightness_{st.direction}_m":
            raise ScenarioError(origin(k), k, f"a cross axis: straightness along the {st.direction} stage's own "
                                "travel is a positioning error, which its encoder measures", c)
        limit = ERROR_LIMITS[f.metadata["unit"]]
        if any(abs(v) > limit for v in c):
            raise ScenarioError(origin(k), k, f"coefficients within +-{limit:g} {f.metadata['unit']} "
                                "(a precision stage's errors)", c)
