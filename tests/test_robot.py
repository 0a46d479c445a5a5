"""The Fig. 1 robot in both layouts: kinematics, reach, breakaway, gravity, touch-down, bad layouts."""
import json
import math

import mujoco
import numpy as np
import pytest

from conftest import cli, cli_in_process
from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.results.output import read_timeseries
from microrobot.kernel.sim import Simulation, SimulationError
from microrobot.tasks.drive import drive
from microrobot.tasks.schedule import ScheduledTask

LAYOUTS = ["gantry", "wafer_stage"]
AXES = ["x", "y", "z", "theta", "grip"]


def _robot(layout: str, **over):
    raw = {"control": {"mode": "motion"}, "layout": {"file": layout}, "duration_s": 0.1}
    s = scenario.from_raw(raw, "<test>")
    return scenario.load("robot_corners_" + layout, over) if over else s


def _simulate(s, sim=None):
    """Run scenario s to its end under its scheduled task; returns (sim, all rows)."""
    sim = sim or Simulation(s)
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    kept = []
    drive(sim, ScheduledTask(s, sim), rows, on_rows=lambda done: kept.append(done.copy()))
    return sim, np.concatenate(kept)


def _frame(d, body):
    return d.body(body).xpos.copy(), d.body(body).xmat.reshape(3, 3).copy()


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("axis", ["x", "y", "z", "theta"])
def test_each_joint_moves_tool_relative_to_wafer_along_its_axis_only(layout, axis):
    s = _robot(layout)
    built = model.build(s.layout, s.dt_s)
    m = built.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)

    def tip_in_chuck():
        c, R = _frame(d, "chuck")
        g, Rg = _frame(d, "gripper")
        return R.T @ (d.site("tip").xpos - c), R.T @ Rg

    p0, R0 = tip_in_chuck()
    delta = 0.3 if axis == "theta" else 0.01
    d.qpos[m.jnt_qposadr[m.joint(axis).id]] += delta
    mujoco.mj_kinematics(m, d)
    p1, R1 = tip_in_chuck()
    sign = 1.0 if axis in s.layout.stack.tool else -1.0  # a work-chain stage moves the wafer instead
    if axis == "theta":
        assert np.allclose(p1, p0, atol=1e-12)  # the rotary axis passes through the tip / wafer centre
        rel = R0.T @ R1
        assert np.arctan2(rel[1, 0], rel[0, 0]) == pytest.approx(sign * delta, abs=1e-12)
    else:
        expected = np.zeros(3)
        expected["xyz".index(axis)] = sign * delta
        assert np.allclose(p1 - p0, expected, atol=1e-12)
        assert np.allclose(R1, R0, atol=1e-12)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_all_eight_workspace_corners_are_reached(run_scenario, layout):
    # Parts are not needed to check the stages' reach (and cost 4x on the moving chuck).
    r = run_scenario(f"robot_corners_{layout}", **{"layout.parts.rows": 0})
    assert r.status == "ok", r.message
    cols, rows = read_timeseries(r.out_dir)
    pos = np.stack([rows[:, cols.index(f"{a}.pos")] for a in "xyz"], axis=1)
    reached = set()
    for cx in (-0.05, 0.05):
        for cy in (-0.05, 0.05):
            for cz in (-0.025, 0.005):
                err = np.max(np.abs(pos - [cx, cy, cz]), axis=1)
                if np.min(err) < 1e-6:
                    reached.add((cx, cy, cz))
    assert len(reached) == 8
    for a in AXES:  # on the way too (and back home, around the wafer, not through it)
        unit = "rad" if a == "theta" else "m"
        assert r.metrics[f"{a}.max_abs_tracking_error_{unit}"] < 5e-6, a
    assert r.metrics["max_force_n"] == 0.0
    home = [0.0, 0.0, 0.0]
    assert np.max(np.abs(pos[-1] - home)) < 1e-6


def _breakaway(layout: str, axis: str, ripple: bool):
    s0 = _robot(layout)
    st = s0.layout.axes[axis]
    rate = st.friction.F_s / 2.0  # reaches F_s in 2 s
    over = {"control.mode": "open_loop", "drive.kind": "ramp", "drive.axis": axis, "drive.ramp_rate_n_per_s": rate,
            "duration_s": 2.3, "record.every_n_steps": 1, "moves": [], "layout.parts.rows": 0}
    if not ripple:
        over[f"layout.axes.{axis}.ripple.enabled"] = False
    s = scenario.load(f"robot_corners_{layout}", over)
    sim = Simulation(s)
    kept = []
    try:
        drive(sim, ScheduledTask(s, sim), np.empty((50_000, len(sim.columns))),
              on_rows=lambda done: kept.append(done.copy()))
    except SimulationError:  # once it slides it may run into its end stop: fine, we have the rows
        pass
    rows = np.concatenate(kept)
    v = rows[:, sim.columns.index(f"{axis}.vel")]
    moving = np.nonzero(np.abs(v) > st.friction.v_s)[0]
    assert len(moving), f"{axis} never broke away"
    t_break = rows[moving[0], 0]
    ripple_at_home = (st.ripple.A_r1 * np.sin(st.ripple.omega * st.home)
                      + st.ripple.A_r2 * np.cos(st.ripple.omega * st.home)) if ripple and st.ripple.enabled else 0.0
    return rate * t_break, st.friction.F_s + ripple_at_home


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("axis", ["x", "y", "z", "theta"])
def test_slow_force_ramp_breaks_away_at_static_friction(layout, axis):
    applied, expected = _breakaway(layout, axis, ripple=False)
    assert applied == pytest.approx(expected, rel=0.02)


def test_the_flexure_guided_gripper_drive_creeps_without_stick_slip():
    # The grip drive's viscous friction sigma_2 exceeds the steepest fall of its Stribeck curve,
    # (F_s - F_c) * sqrt(2/e) / v_s: its steady-state friction rises with speed, so it never breaks
    # away (no stick-slip to detect). Under a slow force ramp below F_c it creeps in presliding: with
    # g(v) ~ F_s at creep speeds, LuGre's dz/dx = 1 - sigma_0 z / F_s and z = F / sigma_0 give
    # x = -(F_s / sigma_0) ln(1 - F / F_s): 1.4 times the linear-spring F / sigma_0 at F = F_s / 2.
    s0 = _robot("gantry")
    f = s0.layout.axes["grip"].friction
    assert f.sigma_2 > (f.F_s - f.F_c) * math.sqrt(2 / math.e) / f.v_s
    rate = f.F_c / 2.0
    s = scenario.load("robot_corners_gantry", {"control.mode": "open_loop", "drive.kind": "ramp", "drive.axis": "grip",
                                               "drive.ramp_rate_n_per_s": rate, "duration_s": 1.5, "moves": [],
                                               "layout.parts.rows": 0, "record.every_n_steps": 100})
    sim, rows = _simulate(s)
    t, pos = rows[:, 0], rows[:, sim.columns.index("grip.pos")] - s.layout.axes["grip"].home
    late = t > 0.5  # past the start-up transient of the bristles (sigma_0 / m: ~0.1 s)
    expected = -(f.F_s / f.sigma_0) * np.log(1 - rate * t[late] / f.F_s)
    assert np.max(np.abs(pos[late] - expected)) < 0.05 * np.max(expected)


def test_breakaway_includes_the_ripple_at_home():
    applied, expected = _breakaway("gantry", "x", ripple=True)
    assert expected != pytest.approx(3.2, rel=0.02)  # the ripple shifts it measurably
    assert applied == pytest.approx(expected, rel=0.02)


def test_gripper_closes_and_opens_over_its_whole_stroke(run_scenario):
    # Both fingers follow grip from closed (0) to fully open (0.5 mm each: 1 mm stroke).
    r = run_scenario("robot_corners_gantry", **{"moves": [{"to": {"grip": 0.0}, "dwell_s": 0.05},
                                                          {"to": {"grip": 0.0005}, "dwell_s": 0.05}],
                                                "duration_s": 0.7, "layout.parts.rows": 0})
    assert r.status == "ok", r.message
    cols, rows = read_timeseries(r.out_dir)
    g = rows[:, cols.index("grip.pos")]
    assert abs(g.min()) < 1e-6 and abs(g.max() - 0.0005) < 1e-6


@pytest.mark.parametrize("layout", LAYOUTS)
def test_random_moves_raise_no_mujoco_warning(layout):
    rng = np.random.default_rng(7)
    s0 = _robot(layout)
    moves = []
    for _ in range(5):
        to = {}
        for a in AXES:
            st = s0.layout.axes[a]
            span = st.max_pos - st.min_pos
            to[a] = float(rng.uniform(st.min_pos + 0.05 * span, st.max_pos - 0.05 * span))
            if a == "z":
                to[a] = float(rng.uniform(-0.0045, 0.0045))  # keep the tip above the wafer
            if a in ("x", "y"):
                to[a] = float(rng.uniform(-0.01, 0.01))  # short moves: five of them in 1 s
        moves.append({"to": to, "dwell_s": 0.0})
    s = scenario.load(f"robot_corners_{layout}", {"moves": moves, "duration_s": 1.0})
    sim, _ = _simulate(s)
    assert [w.number for w in sim.data.warning] == [0] * len(sim.data.warning)
    assert sim.step_index == s.n_steps
    x = sim.data.qpos[sim.built.axis("x").qpos_adr]
    assert abs(x) > 1e-3  # the moves ran (they take longer than the run)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_z_holds_against_gravity_only_with_the_feed_forward(run_scenario, layout):
    hold = {"moves": [], "duration_s": 0.5, "layout.parts.rows": 0}
    r = run_scenario(f"robot_corners_{layout}", **hold)
    cols, rows = read_timeseries(r.out_dir)
    z = rows[:, cols.index("z.pos")]
    assert np.max(np.abs(z[rows[:, 0] > 0.1])) < 1e-7  # holds to 0.1 um
    sag = run_scenario(f"robot_corners_{layout}", **hold, **{"control.gravity_feedforward": False})
    cols, rows = read_timeseries(sag.out_dir)
    assert np.max(np.abs(rows[:, cols.index("z.pos")])) > 10e-6  # without it the sliding mode sags


@pytest.mark.parametrize("layout", LAYOUTS)
def test_touchdown_settles_at_50_uN(run_scenario, layout):
    r = run_scenario(f"robot_touchdown_{layout}")
    m = r.metrics
    assert r.status == "ok", r.message
    assert m["steady_force_mean_n"] == pytest.approx(50e-6, rel=0.01)
    assert m["settle_time_s"] is not None and m["settle_time_s"] < 3.0
    assert m["first_contact_s"] > 0.4  # after force control took over from the approach move
    cols, rows = read_timeseries(r.out_dir)
    late = rows[:, 0] > 3.5
    # The tared site sensor reads what the wafer pushes (plus the gripper's inertia).
    f_meas = rows[late, cols.index("f_measured")]
    assert np.mean(f_meas) == pytest.approx(50e-6, rel=0.01)


def test_a_part_on_the_tray_rides_the_moving_chuck():
    # The physical part, put on a tray slot as the pick-and-place task does, stays where it lies while
    # the wafer stage moves its chuck 22 mm: the tray's friction holds it (this is what lets the
    # task keep the parts not in play as poses in the chuck frame).
    s = scenario.load("robot_corners_wafer_stage", {"duration_s": 1.2, "moves": [{"to": {"x": 0.02, "y": -0.01}}]})
    sim = Simulation(s)
    m, d = sim.model, sim.data
    lay = s.layout
    body, adr = sim.built.handled_part, sim.built.handled_part_qpos_adr
    c, R = _frame(d, "chuck")
    x, y = model.part_slot(lay, 0, 0)
    d.qpos[adr:adr + 3] = c + R @ np.array([x, y, model.CHUCK_TOP_Z + lay.wafer.thickness_m + lay.parts.size_m / 2])
    d.qpos[adr + 3:adr + 7] = d.body("chuck").xquat
    m.body_gravcomp[body] = 0.0
    mujoco.mj_forward(m, d)

    def in_chuck():
        c, R = _frame(d, "chuck")
        return R.T @ (d.xpos[body] - c)

    before = in_chuck()
    _simulate(s, sim)
    after = in_chuck()
    assert np.max(np.abs(after - before)) < 2e-6  # resting on the tray within 2 um over a 22 mm move
    assert abs(d.qpos[sim.built.axes[0].qpos_adr] - 0.02) < 1e-6
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert m.body_mass[body] == pytest.approx(2330 * (300e-6) ** 3, rel=1e-6)  # a 300 um silicon cube


def test_robot_runs_are_byte_identical(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"r{i}"
        r = cli("run", "robot_touchdown_gantry", "--no-record", "--set", "duration_s=0.3", "--out", str(out),
                cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.append((out / "timeseries.parquet").read_bytes())
    assert outs[0] == outs[1]


BAD_LAYOUTS = [
    ("[axes.z]\nbogus = 1\n", ["layout.axes.z.bogus", "known keys"]),
    ("[stack]\ntool = [\"x\", \"x\", \"z\", \"theta\"]\n", ["layout.stack", "exactly once"]),
    ("[stack]\ntool = [\"x\", \"y\", \"grip\", \"z\", \"theta\"]\n", ["layout.stack.tool", "last in the tool chain"]),
    ("[stack]\ntool = [\"x\", \"y\", \"z\", \"grip\"]\n", ["layout.axes.theta", "layout.stack"]),
    ("[axes.theta]\nkind = \"screw\"\n", ["layout.axes.theta.kind", "linear"]),
    ("[axes.y]\ncarriage_mass_kg = -1.6\n", ["layout.axes.y.carriage_mass_kg", ">= 1e-9 kg"]),
    ("[axes.x]\nhome = 0.08\n", ["layout.axes.x.home", "inside the end stops"]),
    ("[axes.x]\nmin_pos = 0.06\n", ["layout.axes.x.max_pos", "> min_pos"]),
]


@pytest.mark.parametrize("patch, words", BAD_LAYOUTS)
def test_bad_layout_files(tmp_path, patch, words):
    from microrobot.schema.resources import scenarios_dir

    base = (scenarios_dir() / "layouts" / "gantry.toml").read_text()
    # Replace whole tables the patch names, so that a key is not defined twice.
    layout = tmp_path / "bad_layout.toml"
    layout.write_text(_patched(base, patch))
    scen = tmp_path / "s.toml"
    scen.write_text(f'[control]\nmode = "motion"\n[layout]\nfile = "{layout}"\n')
    r = cli_in_process("run", str(scen), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "bad_layout.toml" in line
    for w in words:
        assert w in line
    assert not (tmp_path / "o").exists()


def test_move_beyond_the_end_stops_is_rejected(tmp_path):
    r = cli("run", "robot_corners_gantry", "--set", "moves=[{to = {x = 0.07}}]", "--out", str(tmp_path / "o"),
            cwd=tmp_path)
    assert r.returncode == 2
    assert "moves[0].to.x" in r.stderr and "end stops" in r.stderr


def test_set_reaches_layout_values(tmp_path):
    r = cli_in_process("run", "robot_corners_gantry", "--no-record", "--set", "duration_s=0.01", "--set",
            "layout.axes.z.carriage_mass_kg=1.1", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    saved = json.loads((tmp_path / "o" / "scenario.json").read_text())
    assert saved["layout"]["axes"]["z"]["carriage_mass_kg"] == 1.1
    r = cli_in_process("run", "robot_corners_gantry", "--set", "layout.axes.z.carriage_mass_kg=-1", "--out",
            str(tmp_path / "p"), cwd=tmp_path)
    assert r.returncode == 2 and "--set: layout.axes.z.carriage_mass_kg" in r.stderr


def test_moving_masses_are_what_each_motor_carries():
    sg, sw = _robot("gantry"), _robot("wafer_stage")
    g = model.build(sg.layout, sg.dt_s)
    w = model.build(sw.layout, sw.dt_s)
    mass = {a.name: a.moving_mass for a in g.axes}
    lay = sg.layout
    t = lay.tool  # the gripper body, its flexure's moving part, two fingers with their fingertips
    tool = t.body_mass_kg + t.flexure_mass_kg + 2 * (lay.axes["grip"].carriage_mass_kg + t.fingertip_mass_kg)
    assert mass["z"] == pytest.approx(lay.axes["z"].carriage_mass_kg + lay.axes["theta"].carriage_mass_kg + tool)
    assert mass["x"] > mass["y"] > mass["z"]
    zw = w.axis("z")
    layw = _robot("wafer_stage").layout
    assert zw.moving_mass == pytest.approx(layw.axes["z"].carriage_mass_kg + tool)
    assert zw.load == pytest.approx(zw.moving_mass * 9.81)  # gravity on z only
    assert w.axis("x").load == 0.0


def _patched(base: str, patch: str) -> str:
    """base TOML with the tables of `patch` merged in (patch keys win)."""
    import tomllib

    def dump(d, prefix=""):
        lines, subs = [], []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {json.dumps(v)}")
        out = ([f"[{prefix}]"] if prefix and lines else []) + lines
        for k, v in subs:
            out += dump(v, f"{prefix}.{k}" if prefix else k)
        return out

    merged = tomllib.loads(base)
    for k, v in tomllib.loads(patch).items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if isinstance(v2, dict):
                    merged[k].setdefault(k2, {}).update(v2)
                else:
                    merged[k][k2] = v2
        else:
            merged[k] = v
    return "\n".join(dump(merged)) + "\n"


def test_force_control_from_t0_tares_the_gripper_weight(run_scenario):
    # Force control from the first sample, the tip 2 um above the wafer: the tare must remove
    # the 0.51 N the gripper weighs on the sensor, or the loop presses with half a newton.
    r = run_scenario("robot_touchdown_gantry", **{"moves": [], "force.start_s": 0.0, "duration_s": 3.0,
                                                  "layout.tool.clearance_m": 2e-6, "layout.parts.rows": 0})
    assert r.status == "ok", r.message
    assert r.metrics["steady_force_mean_n"] == pytest.approx(50e-6, rel=0.01)
    assert r.metrics["max_force_n"] < 1e-3


def test_analysis_counts_the_force_sensors_own_inertia(run_scenario):
    from microrobot.design.analysis import analyze

    over = {"control.gains.K_p": 30.0, "duration_s": 0.7, "layout.parts.rows": 0}
    s = scenario.load("robot_touchdown_gantry", over)
    assert not analyze(s).stable
    m = run_scenario("robot_touchdown_gantry", **over).metrics
    assert m["max_current_a"] == pytest.approx(s.layout.axes["z"].motor.current_limit_a)  # chatters at the limits
    assert analyze(scenario.load("robot_touchdown_gantry")).stable


@pytest.mark.parametrize("layout", LAYOUTS)
def test_the_tip_gap_column_is_the_clearance_less_the_approach_then_minus_the_penetration(run_scenario, layout):
    """tip_gap (MuJoCo's tip-wafer distance sensor) against the kinematics: at rest it is the clearance
    less how far Z has moved down; in steady contact it is minus the contact's penetration."""
    s = scenario.load(f"robot_touchdown_{layout}")
    r = run_scenario(f"robot_touchdown_{layout}")  # the touch-down run of test_touchdown_settles_at_50_uN
    cols, rows = read_timeseries(r.out_dir)
    col = {c: rows[:, i] for i, c in enumerate(cols)}
    t, gap, z = col["t"], col["tip_gap"], col["z.pos"]
    assert gap[0] == pytest.approx(s.layout.tool.clearance_m, abs=1e-12)
    rest = (t > 0.3) & (t < 0.39)  # the move is done, force control not yet on
    np.testing.assert_allclose(gap[rest], s.layout.tool.clearance_m + (z[rest] - z[0]), rtol=0, atol=1e-10)
    assert 1e-6 < gap[rest].min() < 3e-6, "the move leaves the tip ~2 um above the wafer"
    steady = t > 2.8  # to the run's end (4 s)
    pen = col["f_contact"][steady] / model.build(s.layout, s.dt_s).contact_stiffness_n_per_m
    assert (gap[steady] < 0).all()
    np.testing.assert_allclose(-gap[steady], pen, rtol=0.05)
