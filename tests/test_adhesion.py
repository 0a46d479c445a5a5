"""The gap-dependent adhesion laws (physics/adhesion.py, issues 18 and 29): each checked against the
textbook formula, written here, through MuJoCo's dynamics: a tip on a linear spring (a small model: a
sphere on a sprung slide joint under a support body the test drives), a box part on a plane, and the
robot through the kernel. Snap-in and pull-off are measured (from the motion, from the spring's tension),
never computed from the laws."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numba
import numpy as np
import pytest

from microrobot.kernel._mujoco_c import mj_step
from microrobot.physics import adhesion as ad
from microrobot.physics.monitors import ContactMonitorRecord
from microrobot.physics.monitors import update as update_monitor
from microrobot.schema import records, scenario
from microrobot.schema.params import ScenarioError

R_TIP = 50e-6
MASS = 4e-5  # kg on the spring (the gantry's flexure carries about this)
# The bench: a support body driven along z (the test sets its position and velocity every step: what a stage
# imposes), the tip's body hanging from it on a slide joint with a spring of stiffness k (its positive
# direction towards the wafer, read by a jointpos sensor: the force path physics/adhesion.py finds).
SPRING_XML = """<mujoco><option timestep="{dt}" gravity="0 0 0"/>
<worldbody>
 <body name="plane"><geom name="wafer" type="box" size="1e-3 1e-3 1e-4" pos="0 0 -1e-4" contype="0" conaffinity="0"/>
 </body>
 <body name="support" pos="0 0 {z0}">
  <joint name="drive" type="slide" axis="0 0 1"/>
  <inertial pos="0 0 0" mass="1" diaginertia="1e-4 1e-4 1e-4"/>
  <body name="tipbody">
   <joint name="spring" type="slide" axis="0 0 -1" stiffness="{k}" damping="{c}"/>
   <geom name="tip" type="sphere" size="{R}" pos="0 0 {R}" mass="{m}" contype="0" conaffinity="0"/>
  </body>
 </body>
</worldbody>
<contact><pair name="tw" geom1="tip" geom2="wafer" condim="1" solref="0.0002 1"/></contact>
<sensor>
 <distance name="gap" geom1="tip" geom2="wafer" cutoff="0.01"/>
 <normal name="normal" geom1="tip" geom2="wafer" cutoff="0.01"/>
 <contact name="contact" geom1="tip" geom2="wafer" data="found force dist linvel" reduce="mindist" num="1"/>
 <jointpos name="deflection" joint="spring"/>
</sensor></mujoco>"""


@numba.njit(cache=True)
def _spring_run(pairs, mon, sensordata, xfrc, geom_xpos, geom_xmat, geom_size, xipos, qpos, qvel, drive_adr,
                drive_dof, spring_adr, m_addr, d_addr, dt, path, k, out):
    """The adhesion, the step and the monitor, as the kernel orders them, with the support at path[i] (moving
    at the path's rate) at step i; out[i] = (gap, the spring's tension k*deflection after the step: > 0
    pulls the tip away from the wafer, law force)."""
    n = path.shape[0]
    for i in range(n):
        qpos[drive_adr] = path[i]
        qvel[drive_dof] = ((path[i + 1] - path[i]) if i + 1 < n else (path[i] - path[i - 1])) / dt
        ad.apply(pairs, sensordata, mon, xfrc, geom_xpos, geom_xmat, geom_size, xipos, i * dt, dt)
        mj_step(m_addr, d_addr)
        update_monitor(mon[0], sensordata, i * dt)
        out[i, 0] = pairs[0].gap_m
        out[i, 1] = k * qpos[spring_adr]
        out[i, 2] = pairs[0].f_total_n


def spring_tip(path, k, dt=2e-6, z0=15e-9, zeta=0.7, rh=0.0, declared_k=0.0, **law):
    """A tip of radius R_TIP on a spring of stiffness k [N/m] with the tip-wafer laws `law`
    (AdhesionPairParams keys), its support following path(t) [m] from z0 (the tip's gap with the spring at
    rest). declared_k: the stiffness handed to pair_record as declared (it must not matter). Returns (record,
    out)."""
    model = mujoco.MjModel.from_xml_string(SPRING_XML.format(dt=dt, z0=z0, k=k, c=2 * zeta * math.sqrt(k * MASS),
                                                             R=R_TIP, m=MASS))
    data = mujoco.MjData(model)
    rec = ad.pair_record("tip_wafer", ad.AdhesionPairParams(**law), ad.AdhesionParams(relative_humidity=rh), model,
                         ["tip_wafer"], R_TIP, int(model.sensor("gap").adr[0]), int(model.sensor("normal").adr[0]),
                         declared_k)
    pairs = records.array_of(ad.AdhesionPairRecord, [rec])
    mon = records.array_of(ContactMonitorRecord, [ContactMonitorRecord(adr=int(model.sensor("contact").adr[0]))])
    mujoco.mj_forward(model, data)
    out = np.zeros((len(path), 3))
    _spring_run(pairs, mon, data.sensordata, data.xfrc_applied, data.geom_xpos, data.geom_xmat,
                np.ascontiguousarray(model.geom_size), data.xipos, data.qpos, data.qvel,
                int(model.joint("drive").qposadr[0]), int(model.joint("drive").dofadr[0]),
                int(model.joint("spring").qposadr[0]), model._address, data._address, dt,
                np.asarray(path, dtype=float), k, out)
    return pairs[0], out


def approach_and_retract(speed=2e-7, dt=2e-6, z0=15e-9, hold_s=0.02, retract_m=60e-9):
    """The support's path: down at `speed` to 5 nm below the surface, held, back up by retract_m."""
    t_down = (z0 + 5e-9) / speed
    t = np.arange(0.0, t_down + hold_s + retract_m / speed, dt)
    return np.where(t < t_down, -speed * t, np.where(t < t_down + hold_s, -speed * t_down,
                                                     -speed * t_down + speed * (t - t_down - hold_s)))


def slow_approach(speed, dt=1e-5, z0=12e-9, below_m=2e-9):
    """The support's path: down at `speed` from z0 to below_m past touching (the spring at rest)."""
    return -speed * np.arange(0.0, (z0 + below_m) / speed, dt)


@pytest.mark.parametrize("A", [1e-19, 4e-19])
@pytest.mark.parametrize("k", [50.0, 200.0])
def test_vdw_snap_in_is_measured_where_the_tip_jumps_ahead_of_its_support(A, k):
    """A quasi-static approach (the support at 2 nm/s): snap_in_gap_m is read from the motion (the gap closing
    10 times as fast as the support: physics/adhesion.py), against the textbook's (A*R/(3*k))^(1/3)."""
    v, dt = 2e-9, 1e-5
    rec, out = spring_tip(slow_approach(v, dt), k, dt=dt, z0=12e-9, hamaker_j=A)
    expected = (A * R_TIP / (3 * k)) ** (1 / 3)  # SPEC sec. 8
    assert abs(rec["snap_in_gap_m"] / expected - 1) < 0.05, (rec["snap_in_gap_m"], expected)
    assert abs(rec["snap_in_support_speed_m_per_s"] / v - 1) < 1e-6  # judged against the support's own speed
    # ... and the tip did jump: from that gap to contact while its support moved a tenth of that gap at most
    i = int(np.argmax(out[:, 0] <= rec["snap_in_gap_m"]))
    j = int(np.argmax(out[:, 0] <= rec["cutoff_m"]))
    assert 0 < (j - i) * dt * v < 0.1 * rec["snap_in_gap_m"]
    assert rec["snaps"] == 1 and rec["releases"] == 0


def test_a_fast_approach_shows_no_jump_and_the_declared_stiffness_does_not_matter():
    """At 33 um/s (the force-controlled touch-down's speed) the tip reaches the wafer no faster than its
    support drives it: no snap-in is seen (null), not the law's gap. A declared path stiffness does not enter
    the measurement (the bench's run is the same step for step)."""
    v, dt = 33e-6, 1e-6
    rec, out = spring_tip(slow_approach(v, dt, z0=100e-9), 50.0, dt=dt, z0=100e-9, hamaker_j=1e-19)
    assert rec["snap_in_gap_m"] == -1.0 and rec["snaps"] == 0
    j = int(np.argmax(out[:, 0] <= rec["cutoff_m"]))
    closing = -np.diff(out[: j + 1, 0]) / dt
    assert 0.9 * v < closing[-50:].min() and closing[-50:].max() < 1.5 * v  # it arrives at the support's speed
    slow = slow_approach(2e-9)
    a, _ = spring_tip(slow, 50.0, dt=1e-5, z0=12e-9, hamaker_j=1e-19)
    b, _ = spring_tip(slow, 50.0, dt=1e-5, z0=12e-9, hamaker_j=1e-19, declared_k=1000.0)
    assert a["snap_in_gap_m"] > 0 and a["snap_in_gap_m"] == b["snap_in_gap_m"]


def test_vdw_pull_off_is_the_spring_s_tension_in_contact():
    A, D0 = 1e-19, 0.4e-9
    # (pressed 5 nm into the surface first: the pull acts towards the wafer in penetration too, where
    # MuJoCo's geom normal turns round; the tip rests there instead of chattering)
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=100e-9), 1000.0, hamaker_j=A, cutoff_m=D0)
    assert rec["releases"] == 1 and out[-1, 0] > 50e-9  # it let go, and the tip left
    assert abs(rec["pull_off_force_n"] / (A * R_TIP / (6 * D0 ** 2)) - 1) < 0.02
    # the record's value is the spring's own tension (its largest over the run: after the release it relaxes)
    assert abs(rec["pull_off_force_n"] / out[:, 1].max() - 1) < 1e-3


def test_a_fast_pull_off_is_what_the_spring_carried_not_the_law_s_contact_value():
    """Retracted at 10 um/s the tip leaves the wafer with the momentum of the contact's spring-back before the
    spring has reached the law's contact value: pull_off_force_n is the spring's largest tension in contact
    (d <= D0, read here from the trace), well below A*R/(6*D0^2), as a measurement must be."""
    A, D0 = 1e-19, 0.4e-9
    rec, out = spring_tip(approach_and_retract(speed=1e-5, retract_m=100e-9, hold_s=0.005), 1000.0, hamaker_j=A,
                          cutoff_m=D0)
    in_contact = out[:, 0] <= D0
    assert rec["releases"] == 1 and not in_contact[-1]
    assert abs(rec["pull_off_force_n"] / out[in_contact, 1].max() - 1) < 0.01
    assert rec["pull_off_force_n"] / (A * R_TIP / (6 * D0 ** 2)) < 0.95


def test_capillary_pull_off_and_the_humidity_threshold():
    """A meniscus on top of van der Waals: the spring's largest tension in contact is both contact values."""
    A, D0, gamma, theta = 1e-19, 0.4e-9, 0.073, 0.3
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=250e-9), 1000.0, rh=0.6, hamaker_j=A,
                          cutoff_m=D0, surface_tension_n_per_m=gamma, contact_angle_rad=theta)
    f0 = A * R_TIP / (6 * D0 ** 2) + 4 * math.pi * gamma * R_TIP * math.cos(theta)
    assert abs(rec["pull_off_force_n"] / f0 - 1) < 0.02 and abs(out[:, 1].max() / f0 - 1) < 0.02
    # broke at the rupture distance
    assert rec["meniscus"][0] == 0.0 and out[-1, 0] > rec["rupture_m"] and rec["releases"] == 1
    assert 0 < rec["condensation_m"] < rec["rupture_m"] < 200e-9
    dry, _ = spring_tip(approach_and_retract(speed=5e-7), 1000.0, rh=0.1, surface_tension_n_per_m=gamma,
                        contact_angle_rad=theta)
    assert dry["condensation_m"] == 0.0 and dry["pull_off_force_n"] < 0  # below the threshold RH: no meniscus


@pytest.mark.parametrize("gap", [10e-9, 100e-9, 500e-9])
def test_electrostatic_force_held_by_a_stiff_spring(gap):
    U, k = 10.0, 1e5
    rec, out = spring_tip(np.zeros(1500), k, z0=gap, zeta=1.0, potential_v=U)
    d = out[-1, 0]
    assert abs(d / gap - 1) < 0.05  # the spring hardly gives
    expected = math.pi * ad.EPS0 * R_TIP * U ** 2 / d
    assert abs(out[-1, 1] / expected - 1) < 0.02  # what the spring holds: the force on the body


# --- a part's face, edge and corner (the roughness model) -------------------------------------------------------

PART_XML = """<mujoco><option gravity="0 0 0"/><worldbody>
 <body name="chuck"><geom name="wafer_surface" type="box" size="2e-3 2e-3 2.5e-4" pos="0 0 -2.5e-4"/></body>
 <body name="part" pos="0 0 {z}" quat="{quat}"><freejoint/><geom name="part" type="box" size="{h} {h} {h}" mass="1e-3"/></body>
</worldbody></mujoco>"""


def part_force(quat, side=300e-6, A=1e-19, r=1e-6, density=1e9, D0=0.4e-9):
    """The part_wafer law's force on a cube resting with its lowest point on the surface, orientation quat."""
    h = side / 2
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(quat, dtype=float))
    corners = np.array([[sx, sy, sz] for sx in (-h, h) for sy in (-h, h) for sz in (-h, h)]) @ rot.reshape(3, 3).T
    z = -corners[:, 2].min()  # the lowest corner on the surface
    model = mujoco.MjModel.from_xml_string(PART_XML.format(z=z, quat=" ".join(map(str, quat)), h=h))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    p = ad.AdhesionPairParams(hamaker_j=A, cutoff_m=D0, asperity_radius_m=r, asperity_density_per_m2=density)
    rec = ad.pair_record("part_wafer", p, ad.AdhesionParams(), model, [], R_TIP, -1, -1, 50.0)
    pairs = records.array_of(ad.AdhesionPairRecord, [rec])
    ad.apply(pairs, data.sensordata, records.array_of(ContactMonitorRecord, [ContactMonitorRecord()]),
             data.xfrc_applied, data.geom_xpos, data.geom_xmat, np.ascontiguousarray(model.geom_size), data.xipos,
             0.0, 1e-5)
    # The model's own count: an n x n grid on the bottom face, edge to edge, each asperity at its height.
    n = ad.grid_side(side, density)
    u = np.linspace(-h, h, n)
    pts = np.array([[a, b, -h] for a in u for b in u]) @ rot.reshape(3, 3).T
    gaps = pts[:, 2] + z
    expected = float(np.sum(A * r / (6 * np.maximum(gaps, D0) ** 2)))
    return pairs[0], data.xfrc_applied[model.body("part").id].copy(), data.xfrc_applied[model.body("chuck").id], \
        expected, n


def _axis_quat(axis, angle):
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.array(axis, dtype=float) / np.linalg.norm(axis), angle)
    return q


@pytest.mark.parametrize("pose", ["face", "edge", "corner"])
def test_part_pull_off_on_face_edge_and_corner(pose):
    q = {"face": [1.0, 0, 0, 0], "edge": _axis_quat([1, 0, 0], 0.05),
         "corner": _axis_quat([1, 1, 0], 0.05)}[pose]
    rec, on_part, on_chuck, expected, n = part_force(q)
    f0 = 1e-19 * 1e-6 / (6 * 0.4e-9 ** 2)  # one asperity's contact value
    assert abs(rec["f_vdw_n"] / expected - 1) < 1e-9
    assert abs(-on_part[2] / expected - 1) < 1e-9  # pulled down onto the surface, all of it on the part
    np.testing.assert_allclose(on_chuck[:3], -on_part[:3], rtol=1e-12, atol=0)  # and back on the chuck
    touching = {"face": n * n, "edge": n, "corner": 1}[pose]
    assert touching * f0 * (1 - 1e-12) <= rec["f_vdw_n"] < touching * f0 * 1.01  # no split: every asperity in contact pulls
    assert 5e-7 < n * n * f0 < 1e-3  # a 300 um face: micronewtons to a millinewton (Fearing 1995)


# --- keys, validation, the robot ---------------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, words", [
    ("layout.adhesion.tip_wafer.hamaker_j", -1e-19, ">= 0"),
    ("layout.adhesion.part_wafer.surface_tension_n_per_m", -0.07, ">= 0"),
    ("layout.adhesion.relative_humidity", 1.5, "[0, 1)"),
    ("layout.adhesion.relative_humidity", -0.1, ">= 0"),
    ("layout.adhesion.tip_wafer.cutoff_m", 0.0, "> 0"),
    ("layout.adhesion.tip_wafer.contact_angle_rad", 2.0, "pi/2"),
])
def test_unphysical_values_name_their_key(key, value, words):
    over = {key: value, "layout.adhesion.tip_wafer.hamaker_j": 1e-19} if "hamaker" not in key else {key: value}
    with pytest.raises(ScenarioError) as e:
        scenario.load("robot_touchdown_compliant_gantry", over)
    assert key in str(e.value) and words in str(e.value)


def test_one_adhesion_model_per_pair():
    with pytest.raises(ScenarioError, match="layout.parts.pull_off_n.wafer"):
        scenario.load("pick_and_place_gantry", {"layout.adhesion.part_wafer.hamaker_j": 1e-19,
                                                "layout.parts.pull_off_n.wafer": 1e-6})


def test_cli_exit_2_on_a_bad_key(tmp_path):
    p = subprocess.run([sys.executable, "-m", "microrobot", "run", "robot_touchdown_compliant_gantry", "--no-record",
                        "--set", "layout.adhesion.tip_wafer.hamaker_j=-1e-19"], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "layout.adhesion.tip_wafer.hamaker_j" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_adhesion_off_builds_the_same_model():
    from microrobot.kernel.sim import Simulation
    for name in ("robot_touchdown_compliant_gantry", "pick_and_place_gantry"):
        s = scenario.load(name)
        sim = Simulation(s)
        assert sim.adhesion.shape == (0,) and not any("adh" in c for c in sim.columns)
        assert "tip_wafer_normal" not in [sim.model.sensor(i).name for i in range(sim.model.nsensor)]


def test_robot_touchdown_under_force_control_shows_no_jump(run_scenario):
    """The compliant gantry's force-controlled touch-down with van der Waals on the tip: the kernel applies
    it, but the approach closes at 33 um/s, far faster than the jump develops: no snap-in is seen (null); the
    landing's bounce lets go while the flexure pushes the tip down, so it is no pull-off either."""
    A = 1e-19
    r = run_scenario("robot_touchdown_compliant_gantry", **{"layout.adhesion.tip_wafer.hamaker_j": A,
                                                            "duration_s": 0.7})
    assert r.status == "ok", r.message
    m = json.loads((Path(r.out_dir) / "metrics.json").read_text())["contacts"]["tip_wafer"]
    assert m["snap_in_gap_m"] is None and m["snap_in_support_speed_m_per_s"] is None
    assert m["releases"] >= 1 and m["pull_off_force_n"] is None
    from microrobot.results.output import read_timeseries
    cols, rows = read_timeseries(r.out_dir)
    f = rows[:, cols.index("f_adh_tip_wafer_vdw")]
    assert abs(f.max() / (A * R_TIP / (6 * 0.4e-9 ** 2)) - 1) < 1e-9  # the law's contact value, applied
    t, gap, fm = rows[:, cols.index("t")], rows[:, cols.index("tip_gap")], rows[:, cols.index("f_measured")]
    first = int(np.argmax(rows[:, cols.index("f_contact")] > 0))
    left = first + int(np.argmax(gap[first:] > 1.8e-9))  # the bounce's release (the law below 5 % of contact)
    assert t[left] < 0.46 and fm[left] > 0  # the flexure pushed (a pull reads negative)


# adhesion_snapin_vdw_compliant through its snap-in (3.5 s; 4.1 s on a 200 N/m flexure), before force control
SNAP = {"duration_s": 5.0}


def test_the_robot_s_snap_in_is_measured_against_its_flexure(run_scenario):
    """adhesion_snapin_vdw_compliant's 3 nm/s approach: the jump, read from the motion, is at the textbook's
    (A*R/(3*k))^(1/3) for the layout's 50 N/m flexure, and for a 200 N/m one; a declared stiffness
    (path_stiffness_n_per_m, what `microrobot analyze` predicts with) changes nothing."""
    A = 1e-19
    runs = {}
    for label, over in (("shipped", {}), ("declared", {"layout.adhesion.tip_wafer.path_stiffness_n_per_m": 1000.0}),
                        ("stiff", {"layout.tool.stiffness_n_per_m": 200.0})):
        r = run_scenario("adhesion_snapin_vdw_compliant", **SNAP, **over)
        assert r.status == "ok", r.message
        runs[label] = json.loads((Path(r.out_dir) / "metrics.json").read_text())["contacts"]["tip_wafer"]
    for label, k in (("shipped", 50.0), ("stiff", 200.0)):
        m = runs[label]
        assert abs(m["snap_in_gap_m"] / (A * R_TIP / (3 * k)) ** (1 / 3) - 1) < 0.05, (label, m)
        assert 1e-9 < m["snap_in_support_speed_m_per_s"] <= 3e-9  # the gripper moved at the move's pace
    assert runs["declared"] == runs["shipped"]


def test_analyze_reports_the_snap_in_as_a_negative_stiffness():
    """`microrobot analyze`: the laws' gradient against the force path (the 50 N/m flexure): the approach
    turns unstable at the formula's gap; stiffer than every gradient, it stays stable."""
    from microrobot.design.analysis import adhesion_lines

    s = scenario.load("adhesion_snapin_vdw_compliant")
    (head, line), = [adhesion_lines(s)]
    gap = float(line.split("unstable at a gap of ")[1].split(" m")[0])
    assert abs(gap / (1e-19 * R_TIP / (3 * 50.0)) ** (1 / 3) - 1) < 1e-3  # the prediction: where dF/dd = k
    stiff = scenario.load("adhesion_snapin_vdw_compliant", {"layout.adhesion.tip_wafer.path_stiffness_n_per_m": 1e5})
    assert "stable down to contact" in adhesion_lines(stiff)[1]
    assert adhesion_lines(scenario.load("robot_touchdown_compliant_gantry")) == []


def test_pick_lifts_the_part_off_the_tray_against_its_face_pull_off(run_scenario):
    """The face model through the kernel: the gantry demo with van der Waals between the part and the tray;
    each pick lifts a face off the tray and the demo still places every part. The part hangs from no spring
    of its own, so its pull-off is the laws' side (the adhesion minus MuJoCo's contact force: physics/
    adhesion.py): it counts the asperities that touched, the face's 100, not a measured tension."""
    two = [{"slot": "0_0", "site": "a"}, {"slot": "0_2", "site": "c"}]  # two cycles: each lifts a face off
    r = run_scenario("pick_and_place_gantry", **{"layout.adhesion.part_tray.hamaker_j": 1e-19, "task.parts": two})
    assert r.status == "ok" and r.summary["successes"] == 2, r.message
    c = json.loads((Path(r.out_dir) / "metrics.json").read_text())["contacts"]["part_tray"]
    n = ad.grid_side(300e-6, 1e9) ** 2
    assert c["releases"] >= 2
    assert abs(c["pull_off_force_n"] / (n * 1e-19 * 1e-6 / (6 * 0.4e-9 ** 2)) - 1) < 0.02
