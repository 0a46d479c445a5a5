"""Visual-only structure: what makes the model look like the paper's Fig. 1 robot, changing no physics.

The stages, the tool and the wafer are what the physics needs. A designer also needs to see the
machine they stand for: the base plate, the guide rail under each linear stage spanning its travel,
the bridge (gantry) or column (wafer stage) that carries the tool chain, the rotary stage's stator,
the hanger that carries the gripper from the stage above it, the force sensor between them, and the
pedestal or stages under the chuck.

Stages are drawn by what their joint does: a rotary stage as a rotor under its stator, any other
(a linear stage, or a kind added later) as a carriage on a rail. Every geom added here is in
STRUCTURE_GROUP with contype = conaffinity = 0 and density 0: no contact and no mass
(tests/test_structure.py runs a scenario with and without it and compares every output bit for bit). Where a carriage is drawn is free as well: a stage body sits at its parent's
origin (stage_kinds.py) and weighs its own carriage_mass_kg whatever its geoms, so `carriage_offsets`
stacks the carriages like a real machine's: the tool chain upwards from the gripper (horizontal
carriages hang under their rails, a vertical one stands in front of its rail), the work chain
downwards from the chuck to the base plate.

All lengths in metres, in the frame of the stage's parent body at home.
"""
from __future__ import annotations

import numpy as np

from microrobot.plant.stage_kinds import CARRIAGE_HALF_M as HORIZONTAL_CARRIAGE_HALF
from microrobot.plant.stage_kinds import DIRECTION_VECTORS, GEOM, KINDS
from microrobot.plant.stage_kinds import VERTICAL_CARRIAGE_HALF_M as VERTICAL_CARRIAGE_HALF

CHUCK_TOP_Z = 0.01  # m, chuck surface above the base (model.py builds the chuck to it)
STRUCTURE_GROUP = 2  # shown by MuJoCo's viewer and the recorder (groups 0-2), apart from the stages (1)
RAIL_HALF_THICKNESS = 0.002
RAIL_HALF_WIDTH = 0.012
ROTOR_HALF = (0.02, 0.004)  # radius, half height [m]
STATOR_HALF = (0.024, 0.003)
SENSOR_HALF = (0.003, 0.002)  # the force sensor between hanger and gripper: radius, half height [m]
HANGER_HALF_WIDTH = 0.002
HANGER_MIN_LENGTH = 0.01
BEAM_HALF = (0.012, 0.01)  # bridge beam / cantilever arm: half width, half height [m]
POST_HALF = 0.01
BASE_HALF = (0.16, 0.16, 0.02)
PEDESTAL_HEIGHT = 0.01  # under a chuck that no stage carries
BENCH_ARM_CLEARANCE = 1e-3  # the bench's carriage top, under its tool arm [m]
COLUMN_Y = 0.13  # the wafer stage's column stands at the back of the base, clear of the wafer's travel

STEEL = (0.62, 0.64, 0.68, 1)
DARK = (0.22, 0.23, 0.26, 1)
GRANITE = (0.3, 0.3, 0.32, 1)
SENSOR_RGBA = (0.85, 0.2, 0.2, 1)


def _vertical(st) -> bool:
    return not KINDS[st.kind].rotary and st.direction == "z"


def carriage_offsets(layout) -> dict[str, tuple[float, float, float]]:
    """Where each stage's carriage (or rotor) is drawn, in its body's frame [m] (see module doc)."""
    offsets: dict[str, tuple[float, float, float]] = {}
    tool = [n for n in layout.stack.tool if not KINDS[layout.axes[n].kind].fingers]
    if layout.tool.approach != "-z":  # the bench: carriages stacked under the tool arm, each on its rail
        for k, name in enumerate(tool + list(layout.stack.work)):
            offsets[name] = (0.0, 0.0, -BENCH_ARM_CLEARANCE - HORIZONTAL_CARRIAGE_HALF[2] - 0.016 * k)
        return offsets
    for name, h in _tool_stack(layout, tool):
        offsets[name] = (0.0, 0.0, h)
    for name, h in _work_stack(layout):
        offsets[name] = (0.0, 0.0, h)
    return offsets


def _tool_stack(layout, tool: list[str]) -> list[tuple[str, float]]:
    """(stage, carriage centre height above the tool body's origin), from the lowest stage up."""
    h = 2 * SENSOR_HALF[1] + HANGER_MIN_LENGTH
    out = []
    for name in reversed(tool):
        st = layout.axes[name]
        if KINDS[st.kind].rotary:
            out.append((name, h + ROTOR_HALF[1]))
            h += 2 * ROTOR_HALF[1] + 2 * STATOR_HALF[1]
        elif _vertical(st):
            out.append((name, h + VERTICAL_CARRIAGE_HALF[2]))
            h += 2 * VERTICAL_CARRIAGE_HALF[2] + max(st.max_pos, 0.0)
        else:
            out.append((name, h + HORIZONTAL_CARRIAGE_HALF[2]))
            h += 2 * HORIZONTAL_CARRIAGE_HALF[2] + 2 * RAIL_HALF_THICKNESS
    return out


def _work_stack(layout) -> list[tuple[str, float]]:
    """(stage, carriage centre height relative to the work mount, <= 0), from the chuck down."""
    h = 0.0
    out = []
    for name in reversed(list(layout.stack.work)):
        st = layout.axes[name]
        if KINDS[st.kind].rotary:
            out.append((name, h - ROTOR_HALF[1]))
            h -= 2 * ROTOR_HALF[1] + 2 * STATOR_HALF[1]
        elif _vertical(st):
            out.append((name, h - VERTICAL_CARRIAGE_HALF[2] - max(st.max_pos, 0.0)))
            h -= 2 * VERTICAL_CARRIAGE_HALF[2] + max(st.max_pos, 0.0) - min(st.min_pos, 0.0)
        else:
            out.append((name, h - HORIZONTAL_CARRIAGE_HALF[2]))
            h -= 2 * HORIZONTAL_CARRIAGE_HALF[2] + 2 * RAIL_HALF_THICKNESS
    return out


def _box(body, name: str, centre, half, rgba=STEEL) -> None:
    body.add_geom(name=name, type=GEOM.mjGEOM_BOX, size=[float(v) for v in half], pos=[float(v) for v in centre],
                  rgba=rgba, contype=0, conaffinity=0, density=0, group=STRUCTURE_GROUP)


def _cylinder(body, name: str, centre, radius: float, half_height: float, rgba=STEEL) -> None:
    body.add_geom(name=name, type=GEOM.mjGEOM_CYLINDER, size=[radius, half_height, 0], pos=[float(v) for v in centre],
                  rgba=rgba, contype=0, conaffinity=0, density=0, group=STRUCTURE_GROUP)


def _rail(parent, name: str, st, carriage: np.ndarray, below: bool) -> tuple[float, float]:
    """The stage's guide rail in its parent body, spanning the carriage over the whole travel; returns
    (the rail's far face height, how far the rail reaches along its direction from the centre)."""
    d = np.array(DIRECTION_VECTORS[st.direction])
    mid = (st.min_pos + st.max_pos) / 2
    if _vertical(st):
        c = VERTICAL_CARRIAGE_HALF
        half = np.array([RAIL_HALF_WIDTH, RAIL_HALF_THICKNESS, (st.max_pos - st.min_pos) / 2 + c[2]])
        centre = carriage + np.array([0.0, c[1] + RAIL_HALF_THICKNESS, mid])
        _box(parent, f"{name}_rail", centre, half, DARK)
        return float(centre[2] + half[2]), float(half[2])
    c = HORIZONTAL_CARRIAGE_HALF
    reach = (st.max_pos - st.min_pos) / 2 + c[int(np.argmax(np.abs(d)))]
    half = np.abs(d) * reach + (1 - np.abs(d)) * np.array([RAIL_HALF_WIDTH, RAIL_HALF_WIDTH, 0.0])
    half[2] = RAIL_HALF_THICKNESS
    sign = -1.0 if below else 1.0
    centre = carriage + d * mid + np.array([0.0, 0.0, sign * (c[2] + RAIL_HALF_THICKNESS)])
    _box(parent, f"{name}_rail", centre, half, DARK)
    return float(centre[2] + sign * RAIL_HALF_THICKNESS), float(reach)


def add(spec, layout, offsets: dict[str, tuple[float, float, float]], tool_body_name: str | None) -> None:
    """Add the structure to a built spec (model.build_spec calls this after the chains and the tool).

    tool_body_name: the body that carries the force-sensor site (the gripper or tool body; the last
    stage's body for a massless probe)."""
    mount = spec.body("tool_mount")
    mount_z = float(mount.pos[2])
    base = spec.geom("base")
    parents = {}
    for chain, first in ((layout.stack.tool, "tool_mount"), (layout.stack.work, "work_mount")):
        parent = first
        for name in chain:
            if not KINDS[layout.axes[name].kind].fingers:
                parents[name] = parent
                parent = f"{name}_stage"
    if layout.tool.approach != "-z":  # the bench: a rail under each linear carriage, a riser under the rails
        bottom = 0.0
        for name, parent in parents.items():
            st = layout.axes[name]
            if not KINDS[st.kind].rotary:
                face, _ = _rail(spec.body(parent), name, st, np.array(offsets[name]), below=True)
                bottom = min(bottom, face)
        base_top = -layout.wafer.diameter_m / 2 - 1e-3  # the wafer stands on the base
        base.pos = [0.0, 0.0, base_top - BASE_HALF[2]]
        _box(spec.body("tool_mount"), "riser", [0, 0, (bottom + base_top) / 2 - mount_z],
             [0.09, 0.02, (bottom - base_top) / 2], DARK)
        return

    # The work chain, downwards from the chuck; the base plate under its lowest rail.
    bottom = 0.0
    for name in reversed(list(layout.stack.work)):
        st, parent = layout.axes[name], spec.body(parents[name])
        carriage = np.array(offsets[name])
        if KINDS[st.kind].rotary:
            z = carriage[2] - ROTOR_HALF[1] - STATOR_HALF[1]
            _cylinder(parent, f"{name}_stator", [0, 0, z], STATOR_HALF[0], STATOR_HALF[1], DARK)
            bottom = z - STATOR_HALF[1]
        else:
            bottom, _ = _rail(parent, name, st, carriage, below=True)
    if not layout.stack.work:
        bottom = -PEDESTAL_HEIGHT
        _box(spec.body("work_mount"), "pedestal", [0, 0.005, -PEDESTAL_HEIGHT / 2], [0.05, 0.06, PEDESTAL_HEIGHT / 2],
             DARK)
    base_top = bottom
    base.pos = [0.0, 0.0, base_top - BASE_HALF[2]]
    base.size = list(BASE_HALF)

    # The tool chain, upwards from the gripper: force sensor, hanger, stages, then what carries them.
    tool = [n for n in layout.stack.tool if n in parents]
    body = spec.body(tool_body_name)
    _cylinder(body, "force_sensor_body", [0, 0, SENSOR_HALF[1]], SENSOR_HALF[0], SENSOR_HALF[1], SENSOR_RGBA)
    if not tool:
        return
    lowest = tool[-1]
    st = layout.axes[lowest]
    low = offsets[lowest][2] - (ROTOR_HALF[1] if KINDS[st.kind].rotary else
                                VERTICAL_CARRIAGE_HALF[2] if _vertical(st) else HORIZONTAL_CARRIAGE_HALF[2])
    top = 2 * SENSOR_HALF[1]
    _box(spec.body(f"{lowest}_stage"), "hanger", [0, 0, (low + top) / 2],
         [HANGER_HALF_WIDTH, HANGER_HALF_WIDTH, (low - top) / 2])
    top_face, reach = 0.0, 0.0
    for name in tool:
        st, parent = layout.axes[name], spec.body(parents[name])
        carriage = np.array(offsets[name])
        if KINDS[st.kind].rotary:
            z = carriage[2] + ROTOR_HALF[1] + STATOR_HALF[1]
            _cylinder(parent, f"{name}_stator", [0, 0, z], STATOR_HALF[0], STATOR_HALF[1], DARK)
            face = z + STATOR_HALF[1]
        else:
            face, r = _rail(parent, name, st, carriage, below=False)
            reach = max(reach, r) if name == tool[0] else reach
        if name == tool[0]:
            top_face = face
    _carrier(spec, layout, tool[0], offsets, top_face, reach, base_top - mount_z)


def _carrier(spec, layout, first: str, offsets, top_face: float, reach: float, floor: float) -> None:
    """What carries the tool chain, in the tool mount's frame: a bridge over the first stage's rail
    when that stage is horizontal (a gantry), else a column at the back of the base with an arm out
    to the first stage (a wafer stage's Z). floor: the base top in this frame."""
    mount = spec.body("tool_mount")
    st = layout.axes[first]
    if not KINDS[st.kind].rotary and not _vertical(st):
        d = np.array(DIRECTION_VECTORS[st.direction])
        span = reach + 0.02
        beam_z = top_face + BEAM_HALF[1]
        half = np.abs(d) * span + (1 - np.abs(d)) * BEAM_HALF[0]
        half[2] = BEAM_HALF[1]
        _box(mount, "bridge_beam", [0, 0, beam_z], half)
        for k, sign in enumerate((-1.0, 1.0)):
            centre = d * sign * (span - POST_HALF)
            height = beam_z + BEAM_HALF[1] - floor
            _box(mount, f"bridge_post_{k}", [centre[0], centre[1], floor + height / 2],
                 [POST_HALF, POST_HALF, height / 2])
        return
    # A column with a cantilever arm; the first stage hangs from the arm's end.
    arm_z = top_face + BEAM_HALF[1]
    y0 = float(offsets[first][1])
    _box(mount, "arm", [0, (y0 + COLUMN_Y) / 2, arm_z], [BEAM_HALF[0], (COLUMN_Y - y0) / 2 + POST_HALF, BEAM_HALF[1]])
    height = arm_z + BEAM_HALF[1] - floor
    _box(mount, "column", [0, COLUMN_Y, floor + height / 2], [0.02, POST_HALF, height / 2])



def _stage_height(st) -> float:
    """A stage's height in its stack (rail and carriage, or rotor and stator; a vertical stage with its
    stroke), as _tool_stack and _work_stack stack them [m]."""
    if KINDS[st.kind].rotary:
        return 2 * ROTOR_HALF[1] + 2 * STATOR_HALF[1]
    if _vertical(st):
        return 2 * VERTICAL_CARRIAGE_HALF[2] + max(st.max_pos, 0.0)
    return 2 * HORIZONTAL_CARRIAGE_HALF[2] + 2 * RAIL_HALF_THICKNESS


def thermal_members(layout) -> list[tuple[str, float, tuple[float, float, float]]]:
    """The structural loop of an approach -z layout (physics/thermal.py): (member, side, L), side +1 for a
    member of the tool chain (from the base top to the tip), -1 for one of the work chain (from the base
    top to the wafer surface); L [m], world frame: how far that member carries its chain's end from its
    foot, so that its expansion moves the end by alpha * dT * L. The lengths are the drawn structure's
    (add, _carrier, with the stacking of carriage_offsets) and the tool's (tool_kinds.tip_reach): the loop
    closes, its z lengths summing to the tip's height above the wafer surface at home (the clearance).

    Gantry: the bridge posts stand up from the base top to the beam's top, the beam hangs from them, the
    stages from the beam, the hanger and the tool from the lowest stage; the bridge is symmetric about
    the tool, so the beam's and the base's lengthwise expansions leave the tip where it is. Wafer stage:
    the column stands at COLUMN_Y on the base (the base's expansion moves its foot away from the base
    centre, where the work stack stands), its arm reaches back from it to the first tool stage. Work
    side: the work stages' (or the pedestal's) heights, the chuck's, the wafer's thickness."""
    from microrobot.plant.tool_kinds import tip_reach
    tool = [n for n in layout.stack.tool if not KINDS[layout.axes[n].kind].fingers]
    if layout.tool.approach != "-z" or not tool:
        raise ValueError("thermal_members: a layout approaching along -z with a tool stage")
    out: list[tuple[str, float, tuple[float, float, float]]] = []
    # The work side: the work stack from the base top up to the work mount (add(): its `bottom`).
    work = list(layout.stack.work)
    stack = sum(_stage_height(layout.axes[n]) - (min(layout.axes[n].min_pos, 0.0) if _vertical(layout.axes[n])
                                                 else 0.0) for n in work)
    if work:
        out.append(("stages", -1.0, (0.0, 0.0, stack)))
    else:
        stack = PEDESTAL_HEIGHT
        out.append(("pedestal", -1.0, (0.0, 0.0, stack)))
    out.append(("chuck", -1.0, (0.0, 0.0, CHUCK_TOP_Z)))
    out.append(("wafer", -1.0, (0.0, 0.0, layout.wafer.thickness_m)))
    # The tool side, in the tool mount's frame (the tool body's origin at home).
    h0 = 2 * SENSOR_HALF[1] + HANGER_MIN_LENGTH  # the lowest carriage's bottom
    top_face = h0 + sum(_stage_height(layout.axes[n]) for n in tool)  # the first stage's top: under the beam
    reach = tip_reach(layout) + layout.tool.tip_radius_m  # tool body origin -> the tip's lowest point
    mount_z = CHUCK_TOP_Z + layout.wafer.thickness_m + layout.tool.clearance_m + reach  # build_spec
    floor = -stack - mount_z  # the base top
    out.append(("posts", 1.0, (0.0, 0.0, top_face + 2 * BEAM_HALF[1] - floor)))
    first = layout.axes[tool[0]]
    if not KINDS[first.kind].rotary and not _vertical(first):  # a bridge
        out.append(("beam", 1.0, (0.0, 0.0, -2 * BEAM_HALF[1])))
    else:  # a column with its arm back to the first stage
        y0 = carriage_offsets(layout)[tool[0]][1]
        out.append(("base", 1.0, (0.0, COLUMN_Y, 0.0)))
        out.append(("beam", 1.0, (0.0, -(COLUMN_Y - y0), -2 * BEAM_HALF[1])))
    out.append(("stages", 1.0, (0.0, 0.0, -(top_face - h0))))
    out.append(("hanger", 1.0, (0.0, 0.0, -HANGER_MIN_LENGTH)))
    out.append(("tool", 1.0, (0.0, 0.0, -(2 * SENSOR_HALF[1] + reach))))
    return out
