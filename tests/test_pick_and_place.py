"""Pick-and-place: the demos, grasping that does not cheat, adhesion and release, failures, bad task files.

The slip and pull-off checks use a bench built from the compiled robot's own contact settings (pair
solref, solimp, friction, adhesion, and its options), where an acceleration or a pull can be ramped
far beyond what the stages give; the rest runs the task on the robot.
"""
import json
import math

import mujoco
import numpy as np
import pytest

from conftest import cli, cli_in_process
from microrobot.plant import model
from microrobot.schema import scenario

DEMO = "pick_and_place_gantry"
IDEAL = {"sensors.ideal": True}
TWO_PARTS = {"task.parts": [{"slot": "0_0", "site": "a"}, {"slot": "0_1", "site": "b"}]}
PEAK_LIMIT_N = 100e-6  # see test_default_demo_places_every_part_within_a_micrometre


def _within_targets(result, tol_m=1e-6, tol_rad=1e-3, real_sensors=False):
    """Every part placed within tol, its peak under PEAK_LIMIT_N and the force at the dwell's end within
    10 % of the 50 uN wanted: each part's with ideal sensors; with real ones (20 nm encoders) the Z stage
    sticks and slips under the force loop during the dwell, so the force at the dwell's last instant is a
    sample of that cycle (43.8-56.4 uN over the gantry demo's 64 parts of seeds 0-15, 47.3 +- 1.7 uN; 43.0-54.9 uN before
    the robot interface: `microrobot run pick_and_place_gantry --set sensors.seed=S`): there the mean over the run's parts."""
    assert result.status == "ok", result.message
    for p in result.parts:
        assert p["success"], p["failure_reason"]
        assert abs(p["placement_error_x_m"]) < tol_m and abs(p["placement_error_y_m"]) < tol_m
        assert abs(p["placement_error_theta_rad"]) < tol_rad
        assert p["peak_place_force_n"] < PEAK_LIMIT_N
        if not real_sensors:
            assert p["force_at_dwell_end_n"] == pytest.approx(50e-6, rel=0.1)
    if real_sensors:
        mean = sum(p["force_at_dwell_end_n"] for p in result.parts) / len(result.parts)
        assert mean == pytest.approx(50e-6, rel=0.1)


def test_default_demo_places_every_part_within_a_micrometre(run_scenario):
    # Peak limit 100 uN: twice the placement force and half the 2*mu*F_g = 200 uN the fingers' friction
    # holds at the default grip, so that the placement never pushes the part up between the fingers;
    # through the 50 N/m flexure it is 2 um of overshoot, easily seen by the force loop.
    r = run_scenario(DEMO)
    assert len(r.parts) == 4
    _within_targets(r, real_sensors=True)
    assert r.summary["successes"] == 4 and r.summary["parts_per_hour"] > 1000
    sites = {s.name: s.theta_rad for s in scenario.load(DEMO).task.sites}
    assert len(set(sites.values())) == 4  # every site wants another orientation
    contacts = json.loads((r.out_dir / "metrics.json").read_text())["contacts"]
    for name in ("part_finger_left", "part_finger_right", "part_wafer", "part_tray"):
        assert 0 < contacts[name]["max_penetration_m"] < 1e-6, name  # no contact lets the part through


def test_wafer_stage_demo_succeeds(run_scenario):
    _within_targets(run_scenario("pick_and_place_wafer_stage"), real_sensors=True)


# The demo with ideal sensors is run once for these and tests/test_geometric_errors.py: one worker (xdist_group).
@pytest.mark.xdist_group("pick_and_place_ideal")
def test_ideal_sensors_meet_the_targets_too(run_scenario):
    r = run_scenario(DEMO, **IDEAL)
    _within_targets(r, tol_m=0.1e-6)  # without encoder quantization the servos do not dither


@pytest.mark.xdist_group("pick_and_place_ideal")
def test_halving_dt_changes_each_placement_by_less_than_a_tenth_of_a_micrometre(run_scenario):
    # Ideal sensors: a 20 nm encoder's limit cycle is not a quantity that converges in dt. (With
    # MuJoCo's default solver tolerance, 1e-8, this failed: the micronewton contact forces on a 63 ug
    # part were left unconverged by enough to slip it a little every step, ~0.1 um per halving.)
    # One cycle (the part turned by 90 degrees on the way) at both steps: every cycle of the demo is
    # the same sequence of phases, and one at dt / 2 costs a whole demo's time at dt.
    one = {"task.parts": [{"slot": "0_2", "site": "c"}]}
    a = run_scenario(DEMO, **IDEAL, **one).parts
    b = run_scenario(DEMO, **IDEAL, **one, dt_s=1e-5).parts
    assert [p["success"] for p in a + b] == [True] * 2
    for p, q in zip(a, b):
        assert abs(p["placement_error_x_m"] - q["placement_error_x_m"]) < 0.1e-6
        assert abs(p["placement_error_y_m"] - q["placement_error_y_m"]) < 0.1e-6


def test_an_under_gripped_part_fails_with_the_reason_and_the_next_part_runs(run_scenario):
    # Tungsten-dense cubes (19300 kg/m^3: 5.1 uN of weight) and 3 uN per finger on the first:
    # 2*mu*F_g = 3 uN < the weight. It stays behind at the lift; the second, at the default 200 uN, goes.
    r = run_scenario(DEMO, **IDEAL, **{"layout.parts.density_kg_per_m3": 19300.0,
                                       "task.parts": [{"slot": "0_0", "site": "a", "grip_force_n": 3e-6},
                                                      {"slot": "0_1", "site": "b"}]})
    first, second = r.parts
    assert not first["success"] and "lift" in first["failure_reason"] and "not carried" in first["failure_reason"]
    assert second["success"], second["failure_reason"]


def test_strong_finger_adhesion_defeats_a_plain_release_and_the_press_strategy_succeeds(run_scenario):
    # 300 uN pull-off on the left finger, 500 times the part's weight (with the same on both fingers
    # their pulls cancel and a plain release works). Pressing at 800 uN makes the wafer's friction
    # (mu * 800 uN = 400 uN) exceed it before the fingers open.
    sticky = {**IDEAL, "layout.parts.pull_off_n.finger_left": 300e-6, "task.parts": [{"slot": "0_0", "site": "a"}]}
    plain = run_scenario(DEMO, **sticky, **{"task.release.strategy": "plain"}).parts[0]
    assert not plain["success"] and "release" in plain["failure_reason"]
    press = run_scenario(DEMO, **sticky, **{"task.release.strategy": "press", "task.release.press_force_n": 800e-6})
    _within_targets(press)


def test_a_phase_timeout_fails_its_part_with_the_reason(run_scenario):
    r = run_scenario(DEMO, **IDEAL, **TWO_PARTS, **{"task.approach.timeout_s": 1e-3})
    for p in r.parts:
        assert not p["success"] and "no contact within 0.001 s" in p["failure_reason"]


def test_a_part_leaving_the_workspace_is_detected_with_time_and_position():
    from microrobot.tasks.pick_and_place.task import PickAndPlaceTask
    from microrobot.kernel.sim import Simulation

    s = scenario.load(DEMO, {**IDEAL, "task.parts": [{"slot": "0_0", "site": "a"}], "duration_s": 2.0})
    sim = Simulation(s)
    task = PickAndPlaceTask(s, sim)
    task.start(sim)
    rows = np.empty((20000, len(sim.columns)))
    while not task.part.active:
        if sim.run_until(rows) == 1:
            task.on_event(sim)
    # Knock it off the tray: it falls past the chuck.
    sim.data.qvel[task.part.dof_adr:task.part.dof_adr + 3] = [0.0, 3.0, 0.0]
    while task.parts[0].failure_reason == "":
        if sim.run_until(rows) == 1:
            task.on_event(sim)
    reason = task.parts[0].failure_reason
    assert "left the workspace at t = " in reason and ") m" in reason


# --- the contact physics on its own, with the robot's contact settings -------------------------

def _robot_contacts():
    s = scenario.load(DEMO)
    m = model.build(s.layout, s.dt_s).model
    def pair(name):
        p = m.pair(name)
        return {"solref": list(p.solref), "solimp": list(p.solimp), "friction": list(p.friction),
                "margin": float(p.margin[0]), "gap": float(p.gap[0]), "adhesion": float(m.pair_adhesion[p.id])}
    return s, m, pair


def _bench(dt, part_half, pairs, extra_bodies, mass, inertia):
    """A part (free body) and the named surfaces, the robot's option and contact settings."""
    def attrs(p):
        return (f'solref="{p["solref"][0]} {p["solref"][1]}" solimp="{" ".join(map(str, p["solimp"]))}" '
                f'friction="{" ".join(map(str, p["friction"]))}" condim="3" margin="{p["margin"]}" gap="{p["gap"]}" '
                f'adhesion="{p["adhesion"]}"')
    contact = "".join(f'<pair geom1="part" geom2="{g}" {attrs(p)}/>' for g, p in pairs.items())
    return f"""<mujoco><option timestep="{dt}" gravity="0 0 -9.81" integrator="Euler" cone="elliptic" impratio="10"/>
      <worldbody>{extra_bodies}
        <body name="part" pos="0 0 0"><freejoint/>
          <inertial pos="0 0 0" mass="{mass}" diaginertia="{inertia} {inertia} {inertia}"/>
          <geom name="part" type="box" size="{part_half} {part_half} {part_half}" contype="0" conaffinity="0"/></body>
      </worldbody><contact>{contact}</contact></mujoco>"""


@pytest.mark.parametrize("grip_n", [1e-6, 2e-6])
def test_gripped_part_slips_where_coulomb_says(grip_n):
    s, m, pair = _robot_contacts()
    p = s.layout.parts
    h, mass = p.size_m / 2, float(m.body_mass[m.body("part").id])
    inertia = float(m.body_inertia[m.body("part").id][0])
    fingers = f"""<body name="hand" pos="0 0 0"><joint name="y" type="slide" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
        <body name="fl" pos="{-h - 1e-4} 0 0"><joint name="gl" type="slide" axis="1 0 0"/>
          <inertial pos="0 0 0" mass="1e-5" diaginertia="1e-12 1e-12 1e-12"/>
          <geom name="fl" type="box" size="1e-4 5e-4 5e-3" contype="0" conaffinity="0"/></body>
        <body name="fr" pos="{h + 1e-4} 0 0"><joint name="gr" type="slide" axis="-1 0 0"/>
          <inertial pos="0 0 0" mass="1e-5" diaginertia="1e-12 1e-12 1e-12"/>
          <geom name="fr" type="box" size="1e-4 5e-4 5e-3" contype="0" conaffinity="0"/></body></body>"""
    xml = _bench(s.dt_s, h, {"fl": pair("part_finger_left"), "fr": pair("part_finger_right")}, fingers, mass, inertia)
    bm = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(bm)
    jy, jl, jr = (bm.joint(n).dofadr[0] for n in ("y", "gl", "gr"))
    d.qfrc_applied[jl] = d.qfrc_applied[jr] = grip_n  # each finger squeezes with the grip force
    mujoco.mj_step(bm, d, nstep=int(0.2 / s.dt_s))
    hand_mass = 1.0 + 2e-5
    t, rate = 0.0, 40.0  # ramp the hand's acceleration at 40 m/s^3
    y0 = d.body("part").xpos[1] - d.body("hand").xpos[1]
    while True:
        a = rate * t
        d.qfrc_applied[jy] = hand_mass * a
        mujoco.mj_step(bm, d)
        t += s.dt_s
        if abs(d.body("part").xpos[1] - d.body("hand").xpos[1] - y0) > 2e-6:
            break
        assert t < 3.0, "never slipped"
    mu = p.friction
    theory = math.sqrt((2 * mu * grip_n) ** 2 - (mass * 9.81) ** 2) / mass  # weight and inertia share the cone
    assert a == pytest.approx(theory, rel=0.05)


@pytest.mark.parametrize("pull_off_n", [5e-6, 50e-6])
def test_adhesion_pull_off_force_is_the_set_value(pull_off_n):
    s, m, _ = _robot_contacts()
    s2 = scenario.load(DEMO, {"layout.parts.pull_off_n.wafer": pull_off_n})
    m2 = model.build(s2.layout, s2.dt_s).model
    p2 = m2.pair("part_wafer")
    wafer = {"solref": list(p2.solref), "solimp": list(p2.solimp), "friction": list(p2.friction),
             "margin": float(p2.margin[0]), "gap": float(p2.gap[0]), "adhesion": float(m2.pair_adhesion[p2.id])}
    h = s.layout.parts.size_m / 2
    mass, inertia = float(m2.body_mass[m2.body("part").id]), float(m2.body_inertia[m2.body("part").id][0])
    plate = '<geom name="plate" type="box" size="0.01 0.01 0.001" pos="0 0 -0.001" contype="0" conaffinity="0"/>'
    bm = mujoco.MjModel.from_xml_string(_bench(s.dt_s, h, {"plate": wafer}, plate, mass, inertia))
    d = mujoco.MjData(bm)
    d.qpos[2] = h
    mujoco.mj_step(bm, d, nstep=int(0.05 / s.dt_s))
    weight, rate = mass * 9.81, pull_off_n  # ramp the pull at one pull-off per second
    t, z0 = 0.0, d.qpos[2]
    while d.qpos[2] - z0 < s.layout.parts.adhesion_range_m:  # off once beyond the adhesion's reach
        d.xfrc_applied[1, 2] = rate * t
        mujoco.mj_step(bm, d)
        t += s.dt_s
        assert t < 3.0, "never came off"
    assert rate * t - weight == pytest.approx(pull_off_n, rel=0.02)


# --- bad task files -------------------------------------------------------------------------

@pytest.mark.parametrize("sets, words", [
    (['task.phases=["move", "approach", "grasp", "fly", "place", "release"]'], ["task.phases[3]", "one of"]),
    (['task.parts=[{slot = "0_0", site = "z"}]'], ["task.parts[0].site", "one of the sites"]),
    (['task.parts=[{slot = "5_0", site = "a"}]'], ["task.parts[0].slot", "2 x 3 tray"]),
    (["task.grasp.grip_force_n=0.1"], ["task.grasp.grip_force_n", "less than the gripper can give"]),
    (['task.phases=["move", "grasp", "approach", "place", "release"]'], ["task.phases", "in that order"]),
    (["dt_s=1e-4", "control.sample_period_s=1e-4"], ["dt_s", "contact_timeconst_s"]),
])
def test_bad_task_files_are_one_line_errors(tmp_path, sets, words):
    args = [a for s_ in sets for a in ("--set", s_)]
    r = cli_in_process("run", DEMO, *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line
    for w in words:
        assert w in line
    assert not (tmp_path / "o").exists()


def test_the_demo_is_the_default_run_and_prints_the_part_table(tmp_path):
    r = cli("run", "--no-record", "--set", 'task.parts=[{slot = "0_0", site = "a"}]', cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "pick_and_place_gantry" in r.stdout and "1/1 placed" in r.stdout and "parts/hour" in r.stdout
    metrics = json.loads((tmp_path / "runs" / DEMO / "metrics.json").read_text())
    assert metrics["parts"][0]["success"] and metrics["summary"]["successes"] == 1
    kinds = {e["phase"].split(": ")[-1] for e in metrics["events"]}
    assert {"approach", "grasp", "place", "release", "retract", "placed"} <= kinds
