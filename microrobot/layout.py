"""Robot layouts as data: which stage carries which, masses, travel, motors, friction, geometry.

A layout file (TOML, shipped ones in scenarios/layouts/) describes one robot
built only from linear motor stages x, y, z, a direct-drive rotary stage theta
and a two-finger microgripper grip, after the paper's Fig. 1. A scenario names
its layout with `[layout] file = "gantry"` and may override any layout key
under `[layout]` (or `--set layout.axes.z.carriage_mass_kg=1.2`).

Units: SI. Axis quantities are in m, m/s, N for the linear axes and grip, and
in rad, rad/s, N*m for theta (its LuGre and ripple parameters are torques,
its motor constant K_f is N*m/A, its ripple omega is cogging periods per radian).
"""
from __future__ import annotations

import dataclasses

from microrobot.params import ScenarioError, param, section
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.motor import MotorParams
from microrobot.physics.ripple import RippleParams

ROBOT_AXES = ("x", "y", "z", "theta", "grip")
STACKED_AXES = ("x", "y", "z", "theta")  # grip is always at the tool end


@dataclasses.dataclass(frozen=True)
class StageParams:
    """One stage of the robot (or the gripper's finger drive, for grip)."""

    carriage_mass_kg: float = param(1.0, "kg", "mass of this stage's own moving carriage (what it carries is "
                                    "added from the layout); for grip, the mass of one finger", "positive")
    carriage_inertia_kg_m2: float = param(1e-4, "kg*m^2", "rotor inertia about the axis (theta only)", "positive")
    min_pos: float = param(-0.05, "m (rad for theta)", "lower end stop (joint range)")
    max_pos: float = param(0.05, "m (rad for theta)", "upper end stop (joint range)")
    home: float = param(0.0, "m (rad for theta)", "start position")
    max_vel: float = param(0.2, "m/s (rad/s)", "trajectory velocity limit", "positive")
    max_acc: float = param(2.0, "m/s^2 (rad/s^2)", "trajectory acceleration limit", "positive")
    max_jerk: float = param(100.0, "m/s^3 (rad/s^3)", "trajectory jerk limit", "positive")
    friction: LuGreParams = section(LuGreParams, "LuGre friction (N, m; N*m, rad for theta)")
    ripple: RippleParams = section(RippleParams, "force ripple / cogging torque")
    motor: MotorParams = section(MotorParams, "motor and amplifier")


@dataclasses.dataclass(frozen=True)
class StackParams:
    """Stacking order, from the base outwards."""

    tool: list[str] = param(["x", "y", "z", "theta"], "-", "stages between the base and the gripper, base first")
    work: list[str] = param([], "-", "stages between the base and the wafer chuck, base first")


@dataclasses.dataclass(frozen=True)
class GripperParams:
    """Two-finger microgripper with a force sensor at its mount and a probe tip."""

    body_mass_kg: float = param(0.05, "kg", "gripper body (below the force sensor)", "positive")
    finger_length_m: float = param(0.01, "m", "finger length below the gripper body", "positive")
    tip_radius_m: float = param(50e-6, "m", "radius of the probe tip that touches the wafer", "positive")
    clearance_m: float = param(5e-3, "m", "tip height above the process wafer at z = home", "positive")


@dataclasses.dataclass(frozen=True)
class WaferParams:
    """The 75 mm process wafer on its chuck, with marked target sites on a grid."""

    diameter_m: float = param(0.075, "m", "wafer diameter", "positive")
    thickness_m: float = param(5e-4, "m", "wafer thickness", "positive")
    chuck_mass_kg: float = param(0.5, "kg", "chuck + wafer + parts tray (what theta carries in wafer_stage)",
                                 "positive")
    target_pitch_m: float = param(0.01, "m", "pitch of the 3 x 3 grid of target sites around the centre",
                                  "positive")


@dataclasses.dataclass(frozen=True)
class PartsParams:
    """Micro-parts (cubes) on a grid in a tray beside the process wafer."""

    rows: int = param(2, "-", "rows of parts", "nonnegative")
    cols: int = param(3, "-", "columns of parts", "nonnegative")
    size_m: float = param(300e-6, "m", "cube edge length (100-500 um)", "positive")
    pitch_m: float = param(1e-3, "m", "grid pitch", "positive")
    tray_y_m: float = param(0.046, "m", "tray centre, y, in the chuck frame (beside the wafer)")
    density_kg_per_m3: float = param(2330.0, "kg/m^3", "part material density (silicon)", "positive")


@dataclasses.dataclass(frozen=True)
class LayoutParams:
    """A robot layout (see module doc)."""

    file: str = param("gantry", "-", "layout name (scenarios/layouts/NAME.toml) or path")
    name: str = param("", "-", "layout name")
    description: str = param("", "-", "one line about the layout")
    stack: StackParams = section(StackParams, "stacking order")
    axes: dict[str, StageParams] = param({}, "-", "per-axis stage parameters [layout.axes.A]")
    gripper: GripperParams = section(GripperParams, "microgripper")
    wafer: WaferParams = section(WaferParams, "process wafer")
    parts: PartsParams = section(PartsParams, "micro-parts")


def check(layout: LayoutParams, origin) -> LayoutParams:
    """Checks across keys: a possible stacking, every axis present, travel inside the end stops."""
    stack = list(layout.stack.tool) + list(layout.stack.work)
    for where, names in (("layout.stack.tool", layout.stack.tool), ("layout.stack.work", layout.stack.work)):
        for n in names:
            if n not in STACKED_AXES:
                raise ScenarioError(origin(where), where, f"stages from {', '.join(STACKED_AXES)}", n)
    if sorted(stack) != sorted(STACKED_AXES):
        raise ScenarioError(origin("layout.stack"), "layout.stack",
                            "each of x, y, z, theta exactly once in tool + work", stack)
    if "z" not in layout.stack.tool:
        raise ScenarioError(origin("layout.stack.tool"), "layout.stack.tool",
                            "z in the tool chain (the gripper is lowered onto the wafer)", layout.stack.tool)
    for axis in layout.axes:
        if axis not in ROBOT_AXES:
            key = f"layout.axes.{axis}"
            raise ScenarioError(origin(key), key, f"an axis of the robot ({', '.join(ROBOT_AXES)})")
    missing = [a for a in ROBOT_AXES if a not in layout.axes]
    if missing:
        raise ScenarioError(origin("layout.axes"), "layout.axes", f"parameters for every axis, missing {missing}")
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
    return layout
