"""Every shipped layout, other stackings the kinds allow, and what the compiled model carries.

After MuJoCo Menagerie's model test: each layout compiles and takes random in-range
moves without a single MuJoCo warning.
"""
import mujoco
import numpy as np
import pytest

from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.plant.layout import MAX_PARTS
from microrobot.schema.params import ScenarioError
from microrobot.schema.resources import scenarios_dir
from microrobot.kernel.sim import Simulation
from microrobot.tasks.schedule import ScheduledTask

SHIPPED = sorted(p.stem for p in (scenarios_dir() / "layouts").glob("*.toml"))


def _scenario(layout: str = "gantry", **over):
    raw = {"control": {"mode": "motion", "sample_period_s": 1e-4}, "layout": {"file": layout}, "duration_s": 1.0}
    for key, value in over.items():
        node = raw
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return scenario.from_raw(raw, "<test>")


def test_the_bench_is_a_shipped_layout():
    assert {"single_stage", "gantry", "wafer_stage"} <= set(SHIPPED)


@pytest.mark.parametrize("layout", SHIPPED)
def test_every_layout_takes_random_moves_without_a_mujoco_warning(layout):
    s0 = _scenario(layout)
    rng = np.random.default_rng(11)
    moves = []
    for _ in range(4):
        to = {}
        for name, st in s0.layout.axes.items():
            lo, hi = st.min_pos, st.max_pos
            span = min(hi - lo, 0.02 if st.kind == "linear" else hi - lo)  # short moves: four in 1 s
            centre = st.home
            to[name] = float(np.clip(centre + rng.uniform(-0.4, 0.4) * span, lo + 0.05 * (hi - lo),
                                     hi - 0.05 * (hi - lo)))
        if s0.layout.force_axis():  # keep the tip off the wafer
            axis = s0.layout.force_axis()
            to[axis] = s0.layout.axes[axis].home - 0.3 * s0.layout.pressing_direction(axis) * \
                s0.layout.tool.clearance_m
        moves.append({"to": to})
    s = scenario.from_raw({**_raw(layout), "moves": moves}, "<test>")
    sim = Simulation(s)
    task = ScheduledTask(s, sim)
    task.start(sim)
    rows = np.empty((4096, len(sim.columns)))
    while True:
        status = sim.run_until(rows)
        if status == 1:  # EVENT
            task.on_event(sim)
        elif status == 4:  # END
            break
    assert [w.number for w in sim.data.warning] == [0] * len(sim.data.warning)
    assert sim.step_index == s.n_steps
    assert sim.monitor_stats()["tip_wafer"]["max_force_n"] == 0.0


def _raw(layout: str) -> dict:
    return {"control": {"mode": "motion", "sample_period_s": 1e-4}, "layout": {"file": layout}, "duration_s": 1.0}


def test_compiled_model_carries_the_contact_and_visual_settings():
    s = _scenario("gantry")
    built = model.build(s.layout, s.dt_s)
    m = built.model
    pair = m.pair("tip_wafer")
    assert int(pair.dim[0]) == 1  # frictionless normal contact
    assert built.contact_stiffness_n_per_m == pytest.approx(s.layout.contact.stiffness_n_per_m, rel=1e-12)
    # Tray, fingers and the wafer's surface: the `micro` class (friction 0.5, the parts' solimp and time
    # constant); the handled part touches them through pairs with the same settings.
    p = s.layout.parts
    for name in ("parts_tray", "finger_left", "finger_right", "wafer_surface"):
        g = m.geom(name)
        assert g.friction[0] == p.friction and int(g.condim[0]) == 3, name
        np.testing.assert_allclose(g.solimp, model.MICRO_SOLIMP)
        np.testing.assert_allclose(g.solref, [p.contact_timeconst_s, 1.0])
        assert int(g.contype[0]) == 2 and int(g.conaffinity[0]) == 2
    for name, other, *_ in model.PART_PAIRS:
        pr = m.pair(name)
        assert {m.geom(int(pr.geom1[0])).name, m.geom(int(pr.geom2[0])).name} == {"part", other}
        np.testing.assert_allclose(pr.solref, [p.contact_timeconst_s, 1.0])
        np.testing.assert_allclose(pr.solimp, model.MICRO_SOLIMP)
        assert pr.friction[0] == p.friction
    part = m.body("part").id
    assert m.body_mass[part] == pytest.approx(2330 * (300e-6) ** 3, rel=1e-9)  # a 300 um silicon cube
    assert int(m.geom("part").contype[0]) == 0  # only its pairs touch it
    # Visual geometry collides with nothing and weighs nothing.
    for name in ("x_carriage", "theta_rotor", "gripper_body", "base"):
        g = m.geom(name)
        assert int(g.contype[0]) == 0 and int(g.conaffinity[0]) == 0 and int(g.group[0]) == 1, name
    assert m.body("x_stage").mass[0] == s.layout.axes["x"].carriage_mass_kg


def test_the_bench_tip_is_a_single_sphere_point_and_its_stage_carries_it_alone():
    s = _scenario("single_stage")
    built = model.build(s.layout, s.dt_s)
    a = built.axis("x")
    assert a.moving_mass == 2.0 and a.load == 0.0
    assert built.model.geom("tip").type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert s.layout.pressing_direction("x") == 1.0


def _moves_tip(built, axis, delta):
    m = built.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    wafer = m.geom("wafer").id
    def tip_rel():
        return d.site("tip").xpos - d.geom_xpos[wafer]
    p0 = tip_rel()
    d.qpos[built.axis(axis).qpos_adr] += delta
    mujoco.mj_kinematics(m, d)
    return tip_rel() - p0


def test_two_z_stages_and_no_rotary_stage(tmp_path):
    # A coarse and a fine Z stage, no rotary stage: the kinds allow it (a layout file of one's own).
    layout = scenario.read_toml(scenarios_dir() / "layouts" / "gantry.toml")
    del layout["axes"]["theta"]
    layout["axes"]["zf"] = {"kind": "linear", "direction": "z", "carriage_mass_kg": 0.2, "min_pos": -1e-3,
                            "max_pos": 1e-3}
    layout["stack"] = {"tool": ["x", "y", "z", "zf", "grip"], "work": []}
    path = tmp_path / "two_z.toml"
    path.write_text(_toml(layout))
    raw = {**_raw(str(path))}
    s = scenario.from_raw(raw, "<test>")
    built = model.build(s.layout, s.dt_s)
    np.testing.assert_allclose(_moves_tip(built, "zf", 5e-4), [0, 0, 5e-4], atol=1e-12)
    assert built.axis("zf").moving_mass < built.axis("z").moving_mass
    assert s.layout.force_axis() is None  # two stages move along the approach: force.axis must be named
    with pytest.raises(ScenarioError, match="force.axis"):
        scenario.from_raw({**raw, "control": {"mode": "force", "sample_period_s": 1e-4}}, "<test>")
    ok = scenario.from_raw({**raw, "control": {"mode": "force", "sample_period_s": 1e-4},
                            "force": {"axis": "zf"}}, "<test>")
    assert ok.force_axis == "zf"


def _toml(table: dict, prefix: str = "") -> str:
    """A nested dict as TOML (tables after plain keys)."""
    import json

    plain = [f"{k} = {json.dumps(v)}" for k, v in table.items() if not isinstance(v, dict)]
    out = ([f"[{prefix}]"] if prefix and plain else []) + plain
    for k, v in table.items():
        if isinstance(v, dict):
            out.append(_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out) + "\n"


def test_rotary_stage_under_the_wafer_turns_the_wafer_about_its_centre():
    s = _scenario("wafer_stage")
    built = model.build(s.layout, s.dt_s)
    m = built.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    centre = d.geom_xpos[m.geom("wafer").id].copy()
    d.qpos[built.axis("theta").qpos_adr] += 0.3
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.geom_xpos[m.geom("wafer").id], centre, atol=1e-12)
    site = d.site("target_2_1").xpos - centre
    assert np.arctan2(site[1], site[0]) == pytest.approx(0.3, abs=1e-9)


@pytest.mark.parametrize("stack, words", [
    ({"tool": ["x", "y", "grip", "z", "theta"]}, ["layout.stack.tool", "last in the tool chain"]),
    ({"tool": ["x", "y", "z", "theta"], "work": ["grip"]}, ["last in the tool chain"]),
    ({"tool": ["x", "y", "z", "theta", "grip", "x"]}, ["layout.stack", "exactly once"]),
    ({"tool": ["x", "y", "z", "theta", "grip", "w"]}, ["layout.stack.tool", "declared in layout.axes"]),
])
def test_impossible_stacks_are_clear_errors(stack, words):
    raw = _raw("gantry")
    raw["layout"]["stack"] = stack
    with pytest.raises(ScenarioError) as err:
        scenario.from_raw(raw, "<test>")
    for w in words:
        assert w in str(err.value)


def test_part_names_are_unique_at_any_count():
    # Parts are simulated one at a time; the model for looking at (viewer, MJCF export) shows them all.
    s = _scenario("gantry", **{"layout.parts.rows": 12, "layout.parts.cols": 11, "layout.parts.pitch_m": 8e-4})
    built = model.build(s.layout, s.dt_s, parts_as_geoms=True)
    m = built.model
    names = [m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith("part_")]
    assert len(names) == 132 == len(set(names)) and "part_1_10" in names and "part_11_0" in names


def test_resting_parts_cost_nothing():
    # The simulated model is the same with 1 or 100 parts on the tray: only the handled part is a body.
    one = model.build(_scenario("gantry", **{"layout.parts.rows": 1, "layout.parts.cols": 1}).layout, 2e-5).model
    many = model.build(_scenario("gantry", **{"layout.parts.rows": 10, "layout.parts.cols": 10}).layout, 2e-5).model
    assert (one.nbody, one.ngeom, one.nv) == (many.nbody, many.ngeom, many.nv)


def test_a_part_count_beyond_the_limit_is_rejected_before_building():
    with pytest.raises(ScenarioError, match=str(MAX_PARTS)):
        _scenario("gantry", **{"layout.parts.rows": 200, "layout.parts.cols": 100})
    with pytest.raises(ScenarioError, match=r"at most 2\*\*62"):  # before any product is formed
        _scenario("gantry", **{"layout.parts.rows": 10**30, "layout.parts.cols": 2})
