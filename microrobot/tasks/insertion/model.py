"""The insertion kind's model additions (registry extend_model hook): the hole plate on the chuck, the
handled pin's contact pairs with it and the pin-hole contact monitor (its world force vector)."""
from __future__ import annotations

import mujoco

from microrobot.plant.model import MICRO_SOLIMP, _contact_dataspec
from microrobot.plant.structure import CHUCK_TOP_Z
from microrobot.plant.hole_plate import ContactSettings, HoleGeometry, add_hole_plate
from microrobot.tasks.insertion.params import hole_width

PLATE_BODY = "hole_plate"
MONITOR = "pin_hole"  # the monitor: sensor pin_hole_contact, the pin (body "part") against the plate body
SLOTS = 16  # contacts it reports (a pin edge on a chamfer gives 2, a pin wedged in the hole up to ~8)


def geometry(s) -> HoleGeometry:
    h = s.task.hole
    return HoleGeometry(width_m=hole_width(s), depth_m=h.depth_m, chamfer_width_m=h.chamfer_width_m,
                        chamfer_angle_rad=h.chamfer_angle_rad, plate_size_m=h.plate_size_m)


def plate_top(s) -> float:
    """The plate's top surface in the chuck frame [m] (it lies on the wafer)."""
    return CHUCK_TOP_Z + s.layout.wafer.thickness_m + s.task.hole.depth_m


def extend_model(spec: mujoco.MjSpec, s) -> None:
    """Add the plate (one piece per [[task.sites]] hole) to the chuck and the pin's pairs with it."""
    p, h = s.layout.parts, s.task.hole
    plate = spec.body("chuck").add_body(name=PLATE_BODY)  # no joint: it rides the chuck
    plate.mass, plate.inertia, plate.explicitinertial = 1e-12, [2e-15] * 3, True
    solimp = [h.solimp_dmin, *MICRO_SOLIMP[1:]]  # a stiffer impedance: Coulomb friction down to ~3 um/s (params)
    contact = ContactSettings(friction=h.friction, timeconst_s=p.contact_timeconst_s, solimp=tuple(solimp))
    names = add_hole_plate(spec, plate, geometry(s), [(site.x_m, site.y_m, site.theta_rad) for site in s.task.sites],
                           plate_top(s), contact)
    for n in names:
        pair = spec.add_pair(name=f"part_{n}", geomname1="part", geomname2=n, condim=3)
        pair.solref, pair.solimp = [p.contact_timeconst_s, 1.0], solimp
        pair.friction = [h.friction, h.friction, 0.005, 0.0001, 0.0001]
    spec.add_sensor(name=f"{MONITOR}_contact", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="part", reftype=mujoco.mjtObj.mjOBJ_BODY, refname=PLATE_BODY,
                    intprm=[_contact_dataspec(frame=True), 1, SLOTS])
