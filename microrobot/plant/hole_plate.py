"""A plate with square, chamfered holes, built from convex boxes only (no mesh, no weld).

Per hole, in the hole's frame (origin on the hole's axis at the plate's top surface, z up):

  side w = hole width, c = chamfer width (horizontal), h = c * tan(gamma) its depth, D = plate
  thickness (the hole's depth; a through-hole: its floor is what the plate lies on, or `floor`).

  lower walls   four boxes outside the square |x|, |y| <= w/2, from z = -D up to z = -h
  upper walls   four boxes outside the square |x|, |y| <= w/2 + c, from z = -h up to z = 0
  chamfers      four boxes, each turned about its side's axis by gamma so that its top face is the
                chamfer plane, from the hole's edge (w/2, -h) up to the plate's top edge (w/2 + c, 0);
                a box's thickness goes into the plate (it overlaps the walls there, never the hole
                or the space above the plate). At a corner two chamfer boxes overlap: the material
                is their union, the chamfered square hole's pyramid faces exactly.

gamma is the angle between the chamfer face's normal and the insertion axis (z). The contacts
are MuJoCo box-box primitives with the micro-contact settings (model._micro_contact: solref
time constant, MICRO_SOLIMP, condim 3; elliptic cones from mjcf/robot.xml) and the pin-hole
friction. Nothing here knows the task: the caller gives the geometry.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

BOX = mujoco.mjtGeom.mjGEOM_BOX
MICRO_SOLIMP = (0.9, 0.999, 1e-6, 0.5, 2)  # as model.MICRO_SOLIMP (the `micro` default class)
PLATE_RGBA = (0.5, 0.55, 0.62, 1.0)
CHAMFER_RGBA = (0.62, 0.66, 0.72, 1.0)


@dataclasses.dataclass(frozen=True)
class HoleGeometry:
    """What add_hole_plate needs of a hole (SI)."""

    width_m: float  # side of the square hole
    depth_m: float  # plate thickness
    chamfer_width_m: float  # horizontal
    chamfer_angle_rad: float  # chamfer face normal vs the insertion axis
    plate_size_m: float  # outer side of the plate piece around the hole

    @property
    def chamfer_depth_m(self) -> float:
        return self.chamfer_width_m * math.tan(self.chamfer_angle_rad)


@dataclasses.dataclass(frozen=True)
class ContactSettings:
    """The micro-contact settings of the plate's geoms."""

    friction: float = 0.3
    timeconst_s: float = 2e-5  # solref time constant (needs dt <= timeconst / 2)
    solimp: tuple[float, ...] = MICRO_SOLIMP
    contype: int = 0  # 0, 0: the plate touches only what explicit pairs name
    conaffinity: int = 0


def _quat_about(axis: np.ndarray, angle: float) -> list[float]:
    axis = axis / np.linalg.norm(axis)
    return [math.cos(angle / 2), *(math.sin(angle / 2) * axis)]


def _quat_mul(a, b) -> list[float]:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]


def hole_boxes(g: HoleGeometry) -> list[tuple[str, list[float], list[float], list[float]]]:
    """The boxes of one hole in its frame: (role, half sizes, centre, quaternion wxyz)."""
    w, c, D, P = g.width_m / 2, g.chamfer_width_m, g.depth_m, g.plate_size_m / 2
    h = g.chamfer_depth_m
    out = []

    def ring(role, inner, z_lo, z_hi):
        hz, zc = (z_hi - z_lo) / 2, (z_lo + z_hi) / 2
        # +x / -x walls span the full y; +y / -y walls fill between them.
        out.append((f"{role}_px", [(P - inner) / 2, P, hz], [(P + inner) / 2, 0.0, zc], [1, 0, 0, 0]))
        out.append((f"{role}_nx", [(P - inner) / 2, P, hz], [-(P + inner) / 2, 0.0, zc], [1, 0, 0, 0]))
        out.append((f"{role}_py", [inner, (P - inner) / 2, hz], [0.0, (P + inner) / 2, zc], [1, 0, 0, 0]))
        out.append((f"{role}_ny", [inner, (P - inner) / 2, hz], [0.0, -(P + inner) / 2, zc], [1, 0, 0, 0]))

    if c > 0:
        ring("lower", w, -D, -h)
        ring("upper", w + c, -h, 0.0)
        gamma = g.chamfer_angle_rad
        length = c / math.cos(gamma)  # the face's extent along its slope
        # Thickness into the plate along -normal: deep enough for any contact, short of the plate's bottom.
        t = min(c, 0.5 * (D - h) / math.cos(gamma))
        for name, d in (("px", (1, 0)), ("nx", (-1, 0)), ("py", (0, 1)), ("ny", (0, -1))):
            out_dir = np.array([d[0], d[1], 0.0])  # away from the hole's axis
            normal = -math.sin(gamma) * out_dir + np.array([0.0, 0.0, math.cos(gamma)])  # up and towards the axis
            face_mid = out_dir * (w + c / 2) + np.array([0.0, 0.0, -h / 2])
            centre = face_mid - normal * t / 2
            # The box's local x along the slope (outwards and up), z along the face normal, y along the side.
            # Turn a box about the side's axis (the local y after the yaw) by -gamma towards the hole.
            yaw = math.atan2(d[1], d[0])
            q_yaw = _quat_about(np.array([0.0, 0.0, 1.0]), yaw)
            q_tilt = _quat_about(np.array([0.0, 1.0, 0.0]), -gamma)
            out.append((f"chamfer_{name}", [length / 2, w + c, t / 2], list(centre), _quat_mul(q_yaw, q_tilt)))
    else:
        ring("wall", w, -D, 0.0)
    return out


def add_hole_plate(spec: mujoco.MjSpec, parent, hole: HoleGeometry, sites, z_surface: float,
                   contact: ContactSettings = ContactSettings(), prefix: str = "hole",
                   floor: bool = False) -> list[str]:
    """Add one plate piece per hole site to body `parent` (e.g. the chuck); returns the geom names.

    sites: [(x, y, yaw)] of the hole axes in the parent's frame [m, rad]; z_surface: the plate's top
    surface in the parent's frame [m] (its bottom at z_surface - hole.depth_m); floor: also a floor
    piece under each hole (for a plate that lies on nothing)."""
    names = []
    for k, (x, y, yaw) in enumerate(sites):
        q_site = _quat_about(np.array([0.0, 0.0, 1.0]), yaw)
        rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1.0]])
        boxes = hole_boxes(hole)
        if floor:
            P = hole.plate_size_m / 2
            boxes.append(("floor", [P, P, 50e-6], [0.0, 0.0, -hole.depth_m - 50e-6], [1, 0, 0, 0]))
        for role, half, centre, quat in boxes:
            name = f"{prefix}_{k}_{role}"
            pos = np.array([x, y, z_surface]) + rot @ np.array(centre)
            geom = parent.add_geom(name=name, type=BOX, size=list(half), pos=list(pos), quat=_quat_mul(q_site, quat),
                                   rgba=CHAMFER_RGBA if role.startswith("chamfer") else PLATE_RGBA,
                                   contype=contact.contype, conaffinity=contact.conaffinity, density=0, condim=3)
            geom.solref = [contact.timeconst_s, 1.0]
            geom.solimp = list(contact.solimp)
            geom.friction = [contact.friction, 0.005, 0.0001]
            names.append(name)
    return names
