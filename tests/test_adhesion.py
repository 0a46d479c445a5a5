"""The gap-dependent adhesion laws (physics/adhesion.py, issue 18): each checked against its formula
through MuJoCo's dynamics, a tip on a linear spring (a small model: a sphere on a slide joint whose
spring's rest position the test moves), a box part on a plane, and the robot through the kernel."""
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
SPRING_XML = """<mujoco><option timestep="{dt}" gravity="0 0 0"/>
<worldbody>
 <body name="plane"><geom name="wafer" type="box" size="1e-3 1e-3 1e-4" pos="0 0 -1e-4" contype="0" conaffinity="0"/>
 </body>
 <body name="tipbody" pos="0 0 {z0}">
  <joint name="z" type="slide" axis="0 0 1" stiffness="{k}" damping="{c}" springref="0"/>
  <geom name="tip" type="sphere" size="{R}" pos="0 0 {R}" mass="{m}" contype="0" conaffinity="0"/>
 </body>
</worldbody>
<contact><pair name="tw" geom1="tip" geom2="wafer" condim="1" solref="0.0002 1"/></contact>
<sensor>
 <distance name="gap" geom1="tip" geom2="wafer" cutoff="0.01"/>
 <normal name="normal" geom1="tip" geom2="wafer" cutoff="0.01"/>
 <contact name="contact" geom1="tip" geom2="wafer" data="found force dist linvel" reduce="mindist" num="1"/>
</sensor></mujoco>"""


@numba.njit(cache=True)
def _spring_run(pairs, mon, sensordata, xfrc, geom_xpos, geom_xmat, geom_size, xipos, qpos_spring, qpos, adr,
                m_addr, d_addr, dt, path, k, out):
    """The adhesion, the step and the monitor, as the kernel orders them, with the spring's rest
    position path[i] at step i; out[i] = (gap, spring tension k*(rest - q), law force)."""
    for i in range(path.shape[0]):
        qpos_spring[adr] = path[i]
        ad.apply(pairs, sensordata, mon, xfrc, geom_xpos, geom_xmat, geom_size, xipos, i * dt, dt)
        mj_step(m_addr, d_addr)
        update_monitor(mon[0], sensordata, i * dt)
        out[i, 0] = pairs[0].gap_m
        out[i, 1] = k * (path[i] - qpos[adr])
        out[i, 2] = pairs[0].f_total_n


def spring_tip(path, k, dt=2e-6, z0=15e-9, zeta=0.7, rh=0.0, **law):
    """A tip of radius R_TIP on a spring of stiffness k [N/m] with the tip-wafer laws `law`
    (AdhesionPairParams keys), its rest position following path(t) [m]. Returns (record, out)."""
    model = mujoco.MjModel.from_xml_string(SPRING_XML.format(dt=dt, z0=z0, k=k, c=2 * zeta * math.sqrt(k * MASS),
                                                             R=R_TIP, m=MASS))
    data = mujoco.MjData(model)
    rec = ad.pair_record("tip_wafer", ad.AdhesionPairParams(**law), ad.AdhesionParams(relative_humidity=rh), model,
                         ["tip_wafer"], R_TIP, int(model.sensor("gap").adr[0]), int(model.sensor("normal").adr[0]), k)
    pairs = records.array_of(ad.AdhesionPairRecord, [rec])
    mon = records.array_of(ContactMonitorRecord, [ContactMonitorRecord(adr=int(model.sensor("contact").adr[0]))])
    mujoco.mj_forward(model, data)
    out = np.zeros((len(path), 3))
    _spring_run(pairs, mon, data.sensordata, data.xfrc_applied, data.geom_xpos, data.geom_xmat,
                np.ascontiguousarray(model.geom_size), data.xipos, model.qpos_spring, data.qpos,
                int(model.jnt_qposadr[0]), model._address, data._address, dt, np.asarray(path, dtype=float), k, out)
    return pairs[0], out


def approach_and_retract(speed=2e-7, dt=2e-6, z0=15e-9, hold_s=0.02, retract_m=60e-9):
    """The spring's rest position: down at `speed` to 5 nm below the surface, held, back up by retract_m."""
    t_down = (z0 + 5e-9) / speed
    t = np.arange(0.0, t_down + hold_s + retract_m / speed, dt)
    return np.where(t < t_down, -speed * t, np.where(t < t_down + hold_s, -speed * t_down,
                                                     -speed * t_down + speed * (t - t_down - hold_s)))


@pytest.mark.parametrize("A, k", [(1e-19, 50.0), (4e-19, 20.0)])
def test_vdw_snap_in_gap_is_where_the_gradient_meets_the_spring(A, k):
    path = -2e-7 * np.arange(0.0, 20e-9 / 2e-7, 2e-6)  # 0.2 um/s from 15 nm to 5 nm below the surface
    rec, out = spring_tip(path, k, hamaker_j=A)
    expected = (A * R_TIP / (3 * k)) ** (1 / 3)
    assert abs(rec["snap_in_gap_m"] / expected - 1) < 0.05, (rec["snap_in_gap_m"], expected)
    # ... and the tip did jump: from that gap to contact far faster than its rest position moved
    i = int(np.argmax(out[:, 0] <= rec["snap_in_gap_m"]))
    j = int(np.argmax(out[:, 0] <= rec["cutoff_m"]))
    assert (out[i, 0] - out[j, 0]) / ((j - i) * 2e-6) > 5 * 2e-7


def test_vdw_pull_off_is_the_contact_value():
    A, D0 = 1e-19, 0.4e-9
    # (pressed 5 nm into the surface first: the pull acts towards the wafer in penetration too, where
    # MuJoCo's geom normal turns round; the tip rests there instead of chattering)
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=100e-9), 1000.0, hamaker_j=A, cutoff_m=D0)
    assert rec["releases"] >= 1 and out[-1, 0] > 50e-9
    assert abs(rec["pull_off_force_n"] / (A * R_TIP / (6 * D0 ** 2)) - 1) < 0.02
    # the spring held that tension, and a little more while the tip accelerated out of the cut-off's
    # 0.4 nm (its inertia: ~3 % at 0.5 um/s on 1000 N/m), when it let go
    assert 0.0 <= out[:, 1].max() / (A * R_TIP / (6 * D0 ** 2)) - 1 < 0.05


def test_capillary_pull_off_and_the_humidity_threshold():
    gamma, theta = 0.073, 0.3
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=250e-9), 1000.0, rh=0.6,
                          surface_tension_n_per_m=gamma, contact_angle_rad=theta)
    f0 = 4 * math.pi * gamma * R_TIP * math.cos(theta)
    assert abs(rec["pull_off_force_n"] / f0 - 1) < 0.02 and abs(out[:, 1].max() / f0 - 1) < 0.02
    assert rec["meniscus"][0] == 0.0 and out[-1, 0] > rec["rupture_m"] and rec["releases"] >= 1  # broke at the rupture distance
    assert 0 < rec["condensation_m"] < rec["rupture_m"] < 200e-9
    dry, _ = spring_tip(approach_and_retract(speed=5e-7), 1000.0, rh=0.1, surface_tension_n_per_m=gamma, contact_angle_rad=theta)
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


def test_robot_touchdown_snaps_in_at_the_formula(run_scenario):
    """The compliant gantry's force-controlled touch-down with van der Waals on the tip: the kernel applies
    it (the flexure's 50 N/m force path), the snap-in gap and the pull-off of its bounces are the formulas'."""
    A = 1e-19
    r = run_scenario("robot_touchdown_compliant_gantry", **{"layout.adhesion.tip_wafer.hamaker_j": A,
                                                            "duration_s": 0.7})
    assert r.status == "ok", r.message
    m = json.loads((Path(r.out_dir) / "metrics.json").read_text())["contacts"]["tip_wafer"]
    assert abs(m["snap_in_gap_m"] / ad.vdw_snap_in_gap(A, R_TIP, 50.0) - 1) < 0.05
    if m["pull_off_force_n"] is not None:
        assert abs(m["pull_off_force_n"] / (A * R_TIP / (6 * 0.4e-9 ** 2)) - 1) < 0.02
    from microrobot.results.output import read_timeseries
    cols, rows = read_timeseries(r.out_dir)
    f = rows[:, cols.index("f_adh_tip_wafer_vdw")]
    assert abs(f.max() / (A * R_TIP / (6 * 0.4e-9 ** 2)) - 1) < 1e-9


def test_analyze_reports_the_snap_in_as_a_negative_stiffness():
    """`microrobot analyze`: the laws' gradient against the force path (the 50 N/m flexure): the approach
    turns unstable at the formula's gap; stiffer than every gradient, it stays stable."""
    from microrobot.control.analysis import adhesion_lines

    s = scenario.load("adhesion_snapin_vdw_compliant")
    (head, line), = [adhesion_lines(s)]
    gap = float(line.split("unstable at a gap of ")[1].split(" m")[0])
    assert abs(gap / ad.vdw_snap_in_gap(1e-19, R_TIP, 50.0) - 1) < 1e-3
    stiff = scenario.load("adhesion_snapin_vdw_compliant", {"layout.adhesion.tip_wafer.path_stiffness_n_per_m": 1e5})
    assert "stable down to contact" in adhesion_lines(stiff)[1]
    assert adhesion_lines(scenario.load("robot_touchdown_compliant_gantry")) == []


def test_pick_lifts_the_part_off_the_tray_against_its_face_pull_off(run_scenario):
    """The face model through the kernel: the gantry demo with van der Waals between the part and the tray;
    each pick lifts a face off the tray, the tension held before it lets go is the face's 100 asperities'
    pull-off, and the demo still places every part."""
    r = run_scenario("pick_and_place_gantry", **{"layout.adhesion.part_tray.hamaker_j": 1e-19})
    assert r.status == "ok" and r.summary["successes"] == 4, r.message
    c = json.loads((Path(r.out_dir) / "metrics.json").read_text())["contacts"]["part_tray"]
    n = ad.grid_side(300e-6, 1e9) ** 2
    assert c["releases"] >= 4
    assert abs(c["pull_off_force_n"] / (n * 1e-19 * 1e-6 / (6 * 0.4e-9 ** 2)) - 1) < 0.02
