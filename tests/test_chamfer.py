"""The chamfered hole on its own (plant/hole_plate.py, monitors.py's world force vector): a standalone
MuJoCo bench, no robot.

A square silicon pin (200 x 200 um, 600 um long, its true mass) on slide joints x, y, z over one hole
of the plate (the defaults: 210 um square, 300 um deep, 30 um chamfer), the robot's options (elliptic
cones, impratio 10, tolerance 1e-12, Euler) and micro-contact settings. A constant axial force presses
it down; a viscous damper on x and y lets it slide sideways quasi-statically. While its edge slides
down a chamfer face, the true pin-plate contact force (the monitor's world vector) must have
|lateral| / |axial| = tan(gamma - atan(mu)) (Whitney 1982; SPEC section 8), whatever the damper.

Measured (dt = 1e-5 s, 80 uN, damper 0.05 N*s/m: the pin slides at ~0.9 mm/s): the ratio equals
tan(gamma - atan mu) to < 1e-4 for the three pairs below, and halving dt changes it by < 1e-4.
MuJoCo's friction is regularised: below a creep speed the friction force falls short of mu * N and
the ratio grows towards tan(gamma) (pi/4, mu = 0.3, this pin at 80 uN, wedge value 0.538: 0.538 at 22
um/s, 0.712 at 11 um/s, 0.908 at 3.7 um/s; with impratio 100 instead of 10, 0.538 at 8.7 um/s; with
impratio 1, a 1e-7 kg pin: 0.933 at 15 um/s, where impratio 10 gives 0.581).
The creep speed scales with the force over the pin's mass times (1 - d)/d / impratio (solimp's d):
a chamfer crossing has to slide faster than ~30 um/s for Coulomb friction (the insertion task's
admittance does). Run as a script, it prints the table:
    PYTHONPATH=$PWD python tests/test_chamfer.py
"""
from __future__ import annotations

import math

import mujoco
import numba
import numpy as np
import pytest

from microrobot.schema import records
from microrobot.plant.model import _contact_dataspec
from microrobot.physics.monitors import ContactMonitorRecord, configure, ratio_median, update
from microrobot.plant.hole_plate import ContactSettings, HoleGeometry, add_hole_plate, hole_boxes

PIN_HALF = (100e-6, 100e-6, 300e-6)
PIN_MASS = 2330.0 * 200e-6 * 200e-6 * 600e-6  # kg, 5.6e-8
HOLE = dict(width_m=210e-6, depth_m=300e-6, chamfer_width_m=30e-6, plate_size_m=1.5e-3)
FORCE_N = 80e-6
DAMPING = 0.05  # N*s/m, lateral
SLOTS = 16
PAIRS = ((math.pi / 4, 0.3), (math.pi / 3, 0.2), (math.pi / 4, 0.1))


def _bench(gamma: float, mu: float, dt: float, x0: float, z_gap: float = 0.2e-6, swap: bool = False):
    """The bench model and its data with the pin at x0 off the hole's axis, its bottom z_gap above the
    surface under its +x bottom edge (the chamfer face, or the plate's top)."""
    spec = mujoco.MjSpec()
    spec.compiler.boundmass, spec.compiler.boundinertia = 1e-12, 2e-15
    o = spec.option
    o.timestep, o.gravity, o.integrator = dt, [0, 0, -9.81], mujoco.mjtIntegrator.mjINT_EULER
    o.cone, o.impratio, o.tolerance = mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0, 1e-12  # as mjcf/robot.xml
    g = HoleGeometry(chamfer_angle_rad=gamma, **HOLE)
    plate = spec.worldbody.add_body(name="plate")
    names = add_hole_plate(spec, plate, g, [(0.0, 0.0, 0.0)], 0.0, ContactSettings(friction=mu), floor=True)
    pin = spec.worldbody.add_body(name="pin")
    for ax, v in (("x", [1, 0, 0]), ("y", [0, 1, 0]), ("z", [0, 0, 1])):
        pin.add_joint(name=ax, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=v, damping=DAMPING if ax != "z" else 0.0)
    pin.add_geom(name="pin", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(PIN_HALF), contype=0, conaffinity=0,
                 density=0)
    pin.mass, pin.inertia, pin.explicitinertial = PIN_MASS, [1e-12] * 3, True
    for n in names:  # explicit pairs with the micro-contact settings, as the robot's part pairs
        p = spec.add_pair(name=f"pin_{n}", geomname1=n if swap else "pin", geomname2="pin" if swap else n, condim=3)
        p.solref, p.solimp = [2e-5, 1.0], [0.9, 0.999, 1e-6, 0.5, 2]
        p.friction = [mu, mu, 0.005, 1e-4, 1e-4]
    spec.add_sensor(name="pin_hole_contact", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="pin", reftype=mujoco.mjtObj.mjOBJ_BODY, refname="plate",
                    intprm=[_contact_dataspec(frame=True), 1, SLOTS])
    m = spec.compile()
    d = mujoco.MjData(m)
    edge = x0 + PIN_HALF[0]
    w, c, h = g.width_m / 2, g.chamfer_width_m, g.chamfer_depth_m
    surface = 0.0 if edge >= w + c else -h + (edge - w) * math.tan(gamma) if edge > w else -g.depth_m
    d.qpos[:3] = [x0, 0.0, surface + z_gap + PIN_HALF[2]]
    return m, d, g


@numba.njit
def _update(monitors, sensordata, t):
    return update(monitors[0], sensordata, t)


def _slide(gamma, mu, dt, x0, T, force=FORCE_N, check_frames=False, swap=False):
    """Press the pin down for T seconds; rows of (t, x, z, force_world (3), contact slots found)."""
    m, d, g = _bench(gamma, mu, dt, x0, swap=swap)
    mon = records.array_of(ContactMonitorRecord, [ContactMonitorRecord(adr=int(m.sensor("pin_hole_contact").adr[0]),
                                                                       num=SLOTS)])
    configure(mon, m, ["pin_hole"])
    mon[0]["ratio_on"] = 1
    pin = m.body("pin").id
    rows, f6 = [], np.zeros(6)
    for _ in range(int(round(T / dt))):
        d.qfrc_applied[2] = -force
        t = d.time
        mujoco.mj_step(m, d)
        _update(mon, d.sensordata, t)
        if check_frames:  # the same force from MuJoCo's contact list, independent of the sensor
            ref = np.zeros(3)
            for i in range(d.ncon):
                con = d.contact[i]
                mujoco.mj_contactForce(m, d, i, f6)
                f = con.frame.reshape(3, 3).T @ f6[:3]  # on geom[1] from geom[0], world frame
                ref += f if m.geom_bodyid[con.geom[1]] == pin else -f
            np.testing.assert_allclose(mon[0]["force_world"], ref, rtol=1e-9, atol=1e-15)
        rows.append((d.time, d.qpos[0], d.qpos[2], *mon[0]["force_world"], d.ncon))
    _slide.last = mon[0]
    return np.array(rows), g


def chamfer_ratio(gamma, mu, dt=1e-5, x0=20e-6, T=0.04):
    """Median |F_lateral| / |F_axial| of the true pin-plate force while the pin's edge is on the middle
    60 % of the chamfer face and touching; also the share of those steps in contact."""
    r, g = _slide(gamma, mu, dt, x0, T)
    w, c = g.width_m / 2, g.chamfer_width_m
    edge = r[:, 1] + PIN_HALF[0]
    on = (edge > w + 0.2 * c) & (edge < w + 0.8 * c)
    touching = on & (r[:, 6] > 0)
    assert touching.sum() > 100, "the pin did not slide down the chamfer"
    ratio = np.hypot(r[touching, 3], r[touching, 4]) / np.abs(r[touching, 5])
    return float(np.median(ratio)), touching.sum() / on.sum()


def wedge(gamma, mu):
    return math.tan(gamma - math.atan(mu))


@pytest.mark.parametrize("gamma, mu", PAIRS)
def test_chamfer_ratio_is_the_wedge_relation(gamma, mu):
    ratio, touching = chamfer_ratio(gamma, mu)
    assert touching > 0.9  # slides in contact, does not hop
    assert ratio == pytest.approx(wedge(gamma, mu), rel=0.05)
    assert abs(ratio - math.tan(gamma)) > 0.1 * math.tan(gamma)  # friction counted (frictionless: tan gamma)


def test_chamfer_ratio_converged_in_dt():
    coarse, _ = chamfer_ratio(math.pi / 4, 0.3, dt=1e-5)
    fine, _ = chamfer_ratio(math.pi / 4, 0.3, dt=5e-6)
    assert fine == pytest.approx(coarse, rel=0.01)


@pytest.mark.parametrize("swap", [False, True])
def test_world_vector_against_mj_contact_force(swap):
    """The monitor's force_world against mj_contactForce rotated out of each contact's frame (signs by
    geom order), every step of a chamfer crossing, the pin first or second in the pairs; it pushes the
    pin up and towards the hole's axis."""
    r, _ = _slide(math.pi / 4, 0.3, 1e-5, 20e-6, 0.01, check_frames=True, swap=swap)
    touching = r[:, 6] > 0
    assert touching.sum() > 500
    assert np.all(r[touching, 5] > 0) and np.median(r[touching, 3]) < 0
    # The monitor's accumulators: peaks and the histogram's median against the rows'.
    mon = _slide.last
    lateral, axial = np.hypot(r[touching, 3], r[touching, 4]), np.abs(r[touching, 5])
    assert mon["max_axial_n"] == pytest.approx(axial.max(), rel=1e-12)
    assert mon["max_lateral_n"] == pytest.approx(lateral.max(), rel=1e-12)
    assert mon["ratio_hist"].sum() == touching.sum()
    assert ratio_median(mon["ratio_hist"]) == pytest.approx(np.median(lateral / axial), abs=2e-3)


def test_centred_pin_enters_without_contact():
    r, g = _slide(math.pi / 4, 0.3, 1e-5, 0.0, 0.002)
    below_top = -(r[:, 2] - PIN_HALF[2])  # the pin's end below the plate's top
    assert below_top[-1] > 0.9 * g.depth_m  # down to the floor ...
    reached = below_top > 0.8 * g.depth_m
    assert np.all(np.abs(r[:np.argmax(reached), 3:6]) == 0.0)  # ... touching nothing on the way


def test_pin_outside_the_chamfer_rests_on_the_top():
    r, _ = _slide(math.pi / 4, 0.3, 1e-5, 300e-6, 0.01)
    bottom = r[:, 2] - PIN_HALF[2]
    assert abs(bottom[-1]) < 1e-7  # on the plate's top surface (sub-100 nm penetration)
    assert abs(r[-1, 1] - 300e-6) < 1e-9  # not pushed sideways
    assert r[-1, 5] == pytest.approx(FORCE_N + PIN_MASS * 9.81, rel=1e-3)  # carries the force and its weight
    assert np.hypot(r[-1, 3], r[-1, 4]) < 1e-3 * r[-1, 5]


@pytest.mark.parametrize("gamma", [math.pi / 4, math.pi / 3])
def test_plate_boxes_stay_in_the_plate(gamma):
    """No box reaches above the plate's top or into the hole; each chamfer box's top face is the chamfer
    plane from the hole's edge to the plate's top edge."""
    g = HoleGeometry(chamfer_angle_rad=gamma, **HOLE)
    w, c, h = g.width_m / 2, g.chamfer_width_m, g.chamfer_depth_m
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    tol = 1e-12
    for role, half, centre, quat in hole_boxes(g):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array(quat, dtype=float))
        rot = rot.reshape(3, 3)
        corners = np.array(centre) + (signs * np.array(half)) @ rot.T
        assert corners[:, 2].max() <= tol, role
        assert corners[:, 2].min() >= -g.depth_m - tol, role
        inside = (np.abs(corners[:, 0]) < w - tol) & (np.abs(corners[:, 1]) < w - tol)
        assert not inside.any(), role
        if role.startswith("chamfer"):
            top = corners[signs[:, 2] > 0]
            out = {"px": (1, 0), "nx": (-1, 0), "py": (0, 1), "ny": (0, -1)}[role.removeprefix("chamfer_")]
            radial = top[:, :2] @ np.array(out, dtype=float)  # distance from the axis across this side
            np.testing.assert_allclose(np.sort(radial)[[0, -1]], [w, w + c], atol=1e-12)
            np.testing.assert_allclose(top[:, 2], -h + (radial - w) * math.tan(gamma), atol=1e-12)


if __name__ == "__main__":
    print(f"{'gamma [rad]':>12} {'mu':>5} {'measured':>9} {'tan(g-atan mu)':>15} {'error':>9}   (dt = 1e-5 s)")
    for gamma, mu in PAIRS:
        ratio, _ = chamfer_ratio(gamma, mu)
        print(f"{gamma:12.4f} {mu:5.2f} {ratio:9.5f} {wedge(gamma, mu):15.5f} {ratio / wedge(gamma, mu) - 1:+9.2e}")
