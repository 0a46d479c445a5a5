"""What the robot cannot sense, seen at the part: pick-and-place placements under a stage's geometric error,
a thermal drift and a camera calibration error, against expectations derived from the compiled model.

The robot plans on its nominal model (robot/nominal.py: every joint that is not a stage at its compiled
reference, the stages at the encoders) and sees the part only through its camera's calibrated pose
(robot/camera.py). The truth differs, and each check here predicts by how much every placement must be
off. Why the prediction is independent of the code under test: it is computed from the compiled MuJoCo
model alone, by mj_kinematics on an MjData this file sets up itself (Kinematics below), at stage positions
from this file's own Newton IK on that forward kinematics, with the unsensed joints set to values this file
derives (the error polynomial, the thermal loop's sum, the calibration offset); nothing of robot/ (its
nominal model, IK, camera mapping) or tasks/ (phases, skills, vision, the scorer's arithmetic) enters it.
The simulation supplies only the measured outcome (the scorer's placement errors, and what the world drew:
the pocket offsets) and, for the cross-checks, its own state at the grasp and the dwell's end.

  the mechanism  At the pick the nominal tip is over where the robot believes the part is; the true tip
                 is off it by d_pick = (true minus nominal tip, chuck frame, at the same stage positions),
                 plus, with a camera, the located point's error. The part's centre is then at
                 o = -(that) from the true tip. The two fingers close symmetrically along their slide
                 (the gripper joint's axis, read from the model: the tool's x) and centre the part along
                 it, so o keeps only its component across the slide. The part rides in the fingers, turning
                 with the tool from its true yaw at the pick to its true yaw at the place. At the place the
                 nominal tip is over the site and the true tip off by d_place, so the part lands off its
                 site by
                     e = d_place + R(yaw_place - yaw_pick) o_across     (chuck frame)
                 and turned by the tool's true-minus-nominal yaw at the place (the fingers square the part
                 at the grasp). Z errors do not enter: every descent is guarded by touch.
  (a) gantry     A yaw of the X stage growing along its travel, angle_z = 1e-4 u (u = x / half travel): the
                 error joint set to the polynomial at the stage's position (this file evaluates it; MuJoCo's
                 joint equality holds the simulation to it); it pivots at the carriage's guide, so the tip
                 moves by the angle times the arm. Parts placed at x = -10 and +10 mm: +-198 nm in x at the
                 site, while the pick's +-90 nm lie along the fingers and are removed.
  (b) wafer      A settled 1 K step of the whole machine ([thermal], step at t = 0, tau 20 ms): the thermal
      stage      slides at alpha * dT * L summed over each chain's members (physics/thermal.py's loop,
                 plant/structure.py's lengths; the closed-form first-order dT at the grasp's and the
                 dwell's end times). The drift is a world translation (-585 nm in y); the rotary stage under
                 the chuck turns it in the chuck frame, and the pick's offset across the fingers, carried
                 and turned with the chuck's rotation, cancels the place's: in general
                 e = R_chuck(place)^T (drift_x, 0), the world drift's part along the fingers' slide (world
                 x: this tool does not turn), and this drift has none, so e = 0 at every site while each
                 term is 585 nm. A step during the carry (after the grasp, settled before the place) leaves
                 the pick without offset, and the part lands off by the drift at the site, turned by its
                 theta.
  (c) camera     A calibration error of the tool camera's pose, (3, 2) um along its x and y: a pixel is
                 mapped from a camera 3 um right and 2 um up of where it is, so the part is located (and
                 picked) off by that, turned into the chuck frame by the camera's orientation at the look
                 (the model's camera frame). The fingers remove the part along their slide (3 um) and the
                 2 um across it ride to the site, turned by (site theta - the pick's yaw, the part's own
                 yaw in its pocket, which the camera measures): e ~ 2 um * (sin theta, -cos theta).

Each reference run (nothing unsensed, ideal sensors) places within 10 nm; the expectations are compared with
10 % or 20 nm, whichever is larger, per component. The run's own state (the error joints, the thermal
slides, the stages at the grasp and the dwell's end) is checked against the same derivation, so that a
disagreement says which step of the chain moved.

The camera checks need an OpenGL platform (EGL; tests/test_camera.py), like every camera test here.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from microrobot.kernel.sim import Simulation
from microrobot.plant.model import part_slot
from microrobot.plant.structure import thermal_members
from microrobot.schema import scenario as scenario_mod
from microrobot.tasks.drive import drive
from microrobot.tasks.registry import make_task

REL, ABS_M = 0.10, 20e-9  # expected vs simulated: within 10 % or 20 nm, whichever is larger
ABS_RAD = 1e-6  # the same for an orientation (the ideal-sensor runs turn parts to < 0.01 urad of the target)
BASELINE_M = 10e-9  # every placement with nothing unsensed, ideal sensors
IDEAL = {"sensors.ideal": True}

GANTRY, WAFER, CAMERA = "pick_and_place_gantry", "pick_and_place_wafer_stage", "pick_and_place_gantry_camera"
YAW_OF_X = [0.0, 1e-4]  # rad: c0, c1 of u = (x - home) / half travel
THERMAL = {"thermal.delta_t_k": 1.0, "thermal.start_s": 0.0, "thermal.time_constant_s": 0.02}
CARRY_STEP = {"thermal.delta_t_k": 1.0, "thermal.start_s": 1.1, "thermal.time_constant_s": 0.02}
CALIBRATION = (3e-6, 2e-6)  # m, along the camera's x (image right) and y (image up)
CASES = {  # scenario, its unsensed error, the parts (two sites of different theta; x = +-10 mm for the yaw)
    "gantry": (GANTRY, {"layout.axes.x.errors.angle_z_rad": YAW_OF_X},
               [{"slot": "0_0", "site": "a"}, {"slot": "0_2", "site": "c"}]),
    "wafer": (WAFER, THERMAL, [{"slot": "0_1", "site": "b"}, {"slot": "1_0", "site": "d"}]),
    "wafer_carry": (WAFER, CARRY_STEP, [{"slot": "0_1", "site": "b"}]),
    "camera": (CAMERA, {"layout.camera.calibration_error_x_m": CALIBRATION[0],
                        "layout.camera.calibration_error_y_m": CALIBRATION[1]},
               [{"slot": "0_1", "site": "b"}, {"slot": "1_0", "site": "d"}]),
}


# --- running a scenario, and the simulation's state at the pick and the place ---------------------------

def run(name: str, overrides: dict) -> dict:
    """Run scenario `name` with --set style overrides in-process. Returns the scenario, the simulation, the
    parts' results and, per part, MuJoCo's qpos and the time at the end of its grasp and at the end of its
    place's dwell (taken beside the scorer's readings, which the phases call at exactly those moments)."""
    s = scenario_mod.load(name, overrides)
    sim = Simulation(s)
    sim.load_kernel()
    task = make_task(s, sim)
    score, states = task.ctx.score, []
    grasped, dwell_end = score.grasped, score.dwell_end

    def at_grasp():
        states.append({"grasp": sim.data.qpos.copy(), "grasp_t": sim.time_s})
        grasped()

    def at_dwell_end(r, site):
        states[-1]["place"], states[-1]["place_t"] = sim.data.qpos.copy(), sim.time_s
        dwell_end(r, site)

    score.grasped, score.dwell_end = at_grasp, at_dwell_end
    rows = np.empty((5000, len(sim.columns)))
    drive(sim, task, rows, max_steps_per_call=50_000)
    parts = task.results(sim.time_s)["parts"]
    # Every part was grasped and placed (no check below may pass on fewer parts than asked for).
    assert len(parts) == len(states) == len(overrides["task.parts"]), (parts, len(states))
    assert all("place" in st for st in states), [p["failure_reason"] for p in parts]
    return {"scenario": s, "sim": sim, "parts": parts, "states": states}


@pytest.fixture(scope="module")
def runs():
    """runs(case, unsensed): the case's run with its unsensed error (True) or without it (the reference)."""
    cache = {}

    def get(case: str, unsensed: bool = True) -> dict:
        if (case, unsensed) not in cache:
            name, error, parts = CASES[case]
            cache[case, unsensed] = run(name, {**IDEAL, "task.parts": parts, **(error if unsensed else {})})
        return cache[case, unsensed]

    return get


# --- the compiled model's kinematics, on an MjData of this file's own ------------------------------------

def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


class Kinematics:
    """MuJoCo's forward kinematics of the compiled model (mj_kinematics on a scratch MjData): every joint at
    its compiled reference (qpos0) but the stages given and the extra joints given (by qpos address)."""

    def __init__(self, model: mujoco.MjModel):
        self.m, self.d = model, mujoco.MjData(model)
        self.chuck, self.tip, self.tool = model.body("chuck").id, model.site("tip").id, model.body("gripper").id
        self.closing = model.joint("grip").id  # the first finger's slide (the second mirrors it)

    def adr(self, joint: str) -> int:
        return int(self.m.jnt_qposadr[self.m.joint(joint).id])

    def pose(self, stages: dict, extra: dict | None = None):
        """(tip x, y, z; tool yaw; the fingers' slide direction in x-y), all in the chuck frame."""
        m, d = self.m, self.d
        d.qpos[:] = m.qpos0
        for name, v in stages.items():
            d.qpos[self.adr(name)] = v
        for a, v in (extra or {}).items():
            d.qpos[a] = v
        mujoco.mj_kinematics(m, d)
        R = d.xmat[self.chuck].reshape(3, 3)
        tip = R.T @ (d.site_xpos[self.tip] - d.xpos[self.chuck])
        Rt = R.T @ d.xmat[self.tool].reshape(3, 3)
        axis = (R.T @ d.xaxis[self.closing])[:2]
        return tip, math.atan2(Rt[1, 0], Rt[0, 0]), axis / np.linalg.norm(axis)

    def camera(self, stages: dict) -> np.ndarray:
        """The camera's orientation in the chuck frame (chuck from camera) at these stage positions."""
        self.pose(stages)
        mujoco.mj_camlight(self.m, self.d)
        R = self.d.xmat[self.chuck].reshape(3, 3)
        return R.T @ self.d.cam_xmat[self.m.camera("microscope").id].reshape(3, 3)

    def ik(self, lateral: list[str], xy, yaw: float) -> dict:
        """Positions of the lateral stages putting the nominal tip over chuck point xy at tool yaw `yaw`
        (Newton on central differences of the forward kinematics; the other stages at home)."""
        q = {n: 0.0 for n in lateral}

        def f(q):
            tip, y, _ = self.pose(q)
            return np.array([tip[0] - xy[0], tip[1] - xy[1], math.remainder(y - yaw, 2 * math.pi)])

        for _ in range(30):
            r = f(q)
            if np.max(np.abs(r)) < 1e-14:
                break
            h, J = 1e-6, np.empty((3, len(lateral)))
            for k, n in enumerate(lateral):
                J[:, k] = (f({**q, n: q[n] + h}) - f({**q, n: q[n] - h})) / (2 * h)
            q = {n: q[n] - s for n, s in zip(lateral, np.linalg.lstsq(J, r, rcond=None)[0])}
        return q


def expected_error(kin: Kinematics, pick: dict, place: dict, true_pick: dict, true_place: dict,
                   aimed_off=(0.0, 0.0)):
    """The mechanism (module doc): the placement error (x, y) [m] and the orientation error [rad], chuck
    frame, for a pick at stage positions `pick` and a place at `place`, the unsensed joints at true_pick /
    true_place ({qpos address: value}); aimed_off: where the nominal tip was aimed at the pick minus where
    the part truly was. Also returns the two tip offsets (for the reports)."""
    tip_n, _, _ = kin.pose(pick)
    tip_t, yaw_pick, slide = kin.pose(pick, true_pick)
    d_pick = (tip_t - tip_n)[:2]
    site_n, yaw_n, _ = kin.pose(place)
    site_t, yaw_place, _ = kin.pose(place, true_place)
    d_place = (site_t - site_n)[:2]
    o = -(np.asarray(aimed_off) + d_pick)  # the part's centre from the true tip at the pick
    across = o - slide * (slide @ o)  # the fingers centre it along their slide
    e = d_place + _rot(yaw_place - yaw_pick) @ across
    return e, math.remainder(yaw_place - yaw_n, math.pi / 2), d_pick, d_place


def _lateral(sim) -> list[str]:
    lay = sim.scenario.layout
    return [n for n in sim.built.axis_names if n not in (lay.gripper_axis, lay.force_axis())]


def _site_and_slot(s, job: dict):
    site = next(st for st in s.task.sites if st.name == job["site"])
    i, j = (int(v) for v in job["slot"].split("_"))
    return site, part_slot(s.layout, i, j)


def _close(simulated: float, expected: float, floor: float = ABS_M) -> bool:
    return abs(simulated - expected) <= max(REL * abs(expected), floor)


def _check_parts(r: dict, expectations: list) -> list[str]:
    """Each part's placement against (e_xy, e_theta); returns the mismatches, described."""
    bad = []
    for p, (e, e_theta) in zip(r["parts"], expectations):
        assert p["placement_error_x_m"] is not None, p["failure_reason"]
        got = (p["placement_error_x_m"], p["placement_error_y_m"])
        text = (f"part {p['slot']} -> {p['site']}: expected ({e[0] * 1e9:.1f}, {e[1] * 1e9:.1f}) nm, "
                f"{e_theta * 1e6:.2f} urad; simulated ({got[0] * 1e9:.1f}, {got[1] * 1e9:.1f}) nm, "
                f"{p['placement_error_theta_rad'] * 1e6:.2f} urad")
        if not (_close(got[0], e[0]) and _close(got[1], e[1])
                and _close(p["placement_error_theta_rad"], e_theta, ABS_RAD)):
            bad.append(text)
    return bad


def _stages_where_planned(kin: Kinematics, state: dict, planned: dict, tol_m: float, tol_rad: float = 1e-6) -> None:
    """The run's lateral stages at this moment are where this file's IK put them."""
    for n, v in planned.items():
        tol = tol_rad if n == "theta" else tol_m
        assert abs(state[kin.adr(n)] - v) < tol, (n, state[kin.adr(n)], v)


# --- (a) a yaw of the gantry's X ---------------------------------------------------------------------------

def test_a_yaw_of_x_moves_each_placement_by_the_tip_offset_at_the_site_not_the_pick(runs):
    r = runs("gantry")
    s, sim = r["scenario"], r["sim"]
    kin, lateral = Kinematics(sim.model), _lateral(sim)
    st = s.layout.axes["x"]
    half = (st.max_pos - st.min_pos) / 2
    error_joint = kin.adr("x_angle_z")

    def yaw(q):  # the error joint where the physics holds it: the polynomial at the stage's position
        u = (q["x"] - st.home) / half
        return {error_joint: sum(c * u ** k for k, c in enumerate(YAW_OF_X))}

    expectations = []
    for job, state in zip(CASES["gantry"][2], r["states"]):
        site, slot = _site_and_slot(s, job)
        pick, place = kin.ik(lateral, slot, 0.0), kin.ik(lateral, (site.x_m, site.y_m), site.theta_rad)
        _stages_where_planned(kin, state["grasp"], pick, 10e-9)
        _stages_where_planned(kin, state["place"], place, 10e-9)
        for moment, q in (("grasp", pick), ("place", place)):  # MuJoCo's equality holds the joint there
            assert state[moment][error_joint] == pytest.approx(yaw(q)[error_joint], rel=1e-3)
        e, e_theta, d_pick, d_place = expected_error(kin, pick, place, yaw(pick), yaw(place))
        # The case means something: the site's offset is large, the pick's lies along the fingers (x here).
        assert abs(d_place[0]) > 150e-9 and abs(d_pick[0]) > 80e-9
        expectations.append((e, e_theta))
    bad = _check_parts(r, expectations)
    assert not bad, "\n".join(bad)


# --- (b) a settled thermal drift of the wafer stage, and a step during the carry --------------------------

def _thermal_joints(kin: Kinematics, s, t: float) -> dict:
    """Each thermal slide where the physics puts it at time t: the sum over its chain's members of
    alpha * dT(t) * L along its axis, dT the first-order response to the machine's step (closed form)."""
    h = s.thermal
    dT = h.delta_t_k * -math.expm1(-(t - h.start_s) / h.time_constant_s) if t > h.start_s else 0.0
    out = {}
    for j in range(kin.m.njnt):
        name = kin.m.joint(j).name
        if name.startswith("thermal_"):
            _, side, axis = name.split("_")
            sign = 1.0 if side == "tool" else -1.0
            out[int(kin.m.jnt_qposadr[j])] = sum(s.layout.thermal.alpha(member) * dT * L["xyz".index(axis)]
                                                 for member, m_side, L in thermal_members(s.layout)
                                                 if m_side == sign)
    return out


def _thermal_expectations(r: dict, case: str) -> list:
    s, sim = r["scenario"], r["sim"]
    kin, lateral = Kinematics(sim.model), _lateral(sim)
    out = []
    for job, state in zip(CASES[case][2], r["states"]):
        site, slot = _site_and_slot(s, job)
        pick, place = kin.ik(lateral, slot, 0.0), kin.ik(lateral, (site.x_m, site.y_m), site.theta_rad)
        _stages_where_planned(kin, state["grasp"], pick, 10e-9)
        _stages_where_planned(kin, state["place"], place, 10e-9)
        at_pick, at_place = _thermal_joints(kin, s, state["grasp_t"]), _thermal_joints(kin, s, state["place_t"])
        for moment, joints in (("grasp", at_pick), ("place", at_place)):  # the slides where the physics has them
            for a, v in joints.items():
                assert state[moment][a] == pytest.approx(v, abs=1e-10), (moment, a)
        out.append(expected_error(kin, pick, place, at_pick, at_place))
    return out


def test_b_a_settled_drift_cancels_between_the_pick_and_the_place(runs):
    r = runs("wafer")
    expectations = _thermal_expectations(r, "wafer")
    for e, _, d_pick, d_place in expectations:
        # Each offset is the whole drift (0.585 um, in y of the world: turned by the chuck's theta); the
        # pick's rides across the fingers and cancels the place's.
        assert np.linalg.norm(d_pick) == pytest.approx(585e-9, rel=0.01)
        assert np.linalg.norm(d_place) == pytest.approx(585e-9, rel=0.01)
        assert np.linalg.norm(e) < 1e-9
    bad = _check_parts(r, [(e, t) for e, t, _, _ in expectations])
    assert not bad, "\n".join(bad)


def test_b_a_step_during_the_carry_moves_the_part_by_the_drift_at_the_site(runs):
    r = runs("wafer_carry")
    state = r["states"][0]
    # The step begins after the grasp (cold: no offset at the pick) and has settled long before the
    # dwell's end (e^-10 of it left at the latest).
    tau = CARRY_STEP["thermal.time_constant_s"]
    assert state["grasp_t"] < CARRY_STEP["thermal.start_s"] < state["place_t"] - 10 * tau
    expectations = _thermal_expectations(r, "wafer_carry")
    (e, _, d_pick, d_place), = expectations
    assert np.linalg.norm(d_pick) < 1e-12 and np.linalg.norm(e) == pytest.approx(585e-9, rel=0.01)
    bad = _check_parts(r, [(e, t) for e, t, _, _ in expectations])
    assert not bad, "\n".join(bad)


# --- (c) a calibration error of the gantry's tool camera ---------------------------------------------------

def test_c_a_camera_calibration_error_lands_the_part_off_by_its_part_across_the_fingers(runs):
    r = runs("camera")
    s, sim = r["scenario"], r["sim"]
    kin, lateral = Kinematics(sim.model), _lateral(sim)
    c = s.layout.camera
    expectations = []
    for job, state, p in zip(CASES["camera"][2], r["states"], r["parts"]):
        site, slot = _site_and_slot(s, job)
        # The look: the tool at yaw 0 with the camera's axis over the slot; the calibrated camera is off
        # the true one by the error in the camera's own frame, so is every point located on the plane.
        look = kin.ik(lateral, (slot[0] - c.offset_x_m, slot[1] - c.offset_y_m), 0.0)
        located_off = (kin.camera(look) @ np.array([*CALIBRATION, 0.0]))[:2]
        assert p["location_error_x_m"] == pytest.approx(located_off[0], abs=ABS_M)
        assert p["location_error_y_m"] == pytest.approx(located_off[1], abs=ABS_M)
        part = np.array(slot) + (p["pocket_offset_x_m"], p["pocket_offset_y_m"])
        yaw = p["pocket_offset_theta_rad"]  # the pick turns the tool to the part's yaw (which the camera measures)
        pick = kin.ik(lateral, part + located_off, yaw)
        place = kin.ik(lateral, (site.x_m, site.y_m), site.theta_rad)
        # The located centre and yaw: to the camera's accuracy (tests/test_camera.py: 0.1 px, 0.5 mrad).
        _stages_where_planned(kin, state["grasp"], pick, ABS_M, 0.5e-3)
        _stages_where_planned(kin, state["place"], place, 10e-9)
        e, e_theta, _, _ = expected_error(kin, pick, place, {}, {}, aimed_off=located_off)
        expectations.append((e, e_theta))
    bad = _check_parts(r, expectations)
    assert not bad, "\n".join(bad)


# --- the reference: nothing unsensed --------------------------------------------------------------------

@pytest.mark.parametrize("case", ["gantry", "wafer", "camera"])
def test_with_nothing_unsensed_every_placement_is_within_10_nm(runs, case):
    for p in runs(case, unsensed=False)["parts"]:
        assert p["success"], p["failure_reason"]
        assert abs(p["placement_error_x_m"]) < BASELINE_M and abs(p["placement_error_y_m"]) < BASELINE_M, p
