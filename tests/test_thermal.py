"""Thermal drift (physics/thermal.py): the drift is prescribed (the chains' roots translated by the sum of
alpha * dT * L over each chain's members); these tests check what MuJoCo makes of it against a sum written
here, with the lengths read from the compiled model's geoms and the alphas from the layout's thermal
section (not from the builder's bookkeeping, plant/structure.py thermal_members, or physics/thermal.py's
functions), and the temperature history from its closed form written here: the shipped scenarios' drift
per kelvin, linear in dT, zero at dT = 0, a single member's ramp; bad input is a one-line error naming
the key."""
import json
import math

import mujoco
import numpy as np
import pytest

from microrobot.kernel.sim import Simulation
from microrobot.physics import thermal
from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.tasks.drive import drive
from microrobot.tasks.registry import make_task

TAU, DURATION = 0.05, 0.4  # s: the members settle to exp(-8) = 3e-4 of their step by the end


def _raw(layout: str, delta_t_k: float, **thermal_keys) -> dict:
    return {"control": {"mode": "motion"}, "duration_s": DURATION, "sensors": {"ideal": True},
            "stepping": {"adaptive": True}, "layout": {"file": layout},
            "thermal": {"delta_t_k": delta_t_k, "time_constant_s": TAU, **thermal_keys}}


def _held(layout: str, delta_t_k: float, built=None, **thermal_keys) -> Simulation:
    """Every stage held at home under motion control for DURATION while the machine's temperature steps."""
    s = scenario.from_raw(_raw(layout, delta_t_k, **thermal_keys), "<test>")
    sim = Simulation(s, built)
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    drive(sim, make_task(s, sim), rows)
    return sim


def _tip_against_wafer(sim: Simulation) -> np.ndarray:
    """The tip's lowest point relative to the chuck's origin (world axes), the stages' own displacements
    from home taken out [m]."""
    m, d = sim.model, sim.data
    dd = mujoco.MjData(m)
    dd.qpos[:] = d.qpos
    mujoco.mj_kinematics(m, dd)
    p = dd.geom("tip").xpos - dd.body("chuck").xpos
    for a in sim.built.axes:
        if a.kind.linear and not a.kind.fingers:
            moved = (dd.qpos[a.qpos_adr] - sim.scenario.layout.axes[a.name].home) * a.direction
            p -= moved if a.name in sim.scenario.layout.stack.tool else -moved
    return p


def _geom_box(m, d, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A geom's world centre and half sizes (boxes; a cylinder's half height in [2])."""
    g = m.geom(name).id
    size = m.geom_size[g].copy()
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        size = np.array([size[0], size[0], size[1]])
    return d.geom_xpos[g].copy(), size


def _alpha(lt, member: str) -> float:
    """The member's expansion coefficient [1/K] read off the layout's thermal section: its material's
    alpha_<material>_per_k (the section's fields, not LayoutThermalParams.alpha)."""
    return getattr(lt, f"alpha_{getattr(lt, member)}_per_k")


def _first_order(t: float, delta: float, start: float, ramp: float, tau: float) -> float:
    """dT(t) [K] of tau * y' = u - y, y(start) = 0, for u a ramp from 0 to delta over [start, start + ramp]
    then held (ramp > 0, tau > 0), solved by hand: during the ramp y = r * (s - tau * (1 - exp(-s/tau)))
    with r = delta / ramp and s = t - start; after it y relaxes from its value at the ramp's end to delta."""
    r, s = delta / ramp, t - start
    if s <= 0.0:
        return 0.0
    if s <= ramp:
        return r * (s - tau * (1.0 - math.exp(-s / tau)))
    y_end = r * (ramp - tau * (1.0 - math.exp(-ramp / tau)))
    return delta - (delta - y_end) * math.exp(-(s - ramp) / tau)


def _loop_from_geometry(layout: str, s=None) -> tuple[np.ndarray, float, dict]:
    """sum of side * alpha * L over the loop from the compiled model's geoms [m/K] (alpha: _alpha, from
    the layout's thermal section), the tip's height above the wafer that the z lengths add up to, and
    the z lengths themselves ({member: [(side, L)]}, side +1 tool chain, -1 work chain). s: the scenario
    whose layout is built (default: this file's, on `layout`)."""
    s = s if s is not None else scenario.from_raw(_raw(layout, 0.0), "<test>")
    lt = s.layout.thermal
    m = model.build(s.layout, s.dt_s).model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    box = lambda n: _geom_box(m, d, n)  # noqa: E731
    a = lambda member: _alpha(lt, member)  # noqa: E731
    tip_c, _ = box("tip")
    tip_low = tip_c[2] - s.layout.tool.tip_radius_m
    hanger_c, hanger_h = box("hanger")
    hanger_top, hanger_bottom = hanger_c[2] + hanger_h[2], hanger_c[2] - hanger_h[2]
    wafer_c, wafer_h = box("wafer")
    chuck_c, chuck_h = box("chuck")
    base_c, base_h = box("base")
    base_top = base_c[2] + base_h[2]
    if layout == "gantry":
        post_c, post_h = box("bridge_post_0")
        beam_c, beam_h = box("bridge_beam")
        up = 2 * post_h[2]
        beam_bottom = beam_c[2] - beam_h[2]
        lengths_z = [("posts", up), ("beam", -2 * beam_h[2]), ("stages", -(beam_bottom - hanger_top)),
                     ("hanger", -2 * hanger_h[2]), ("tool", -(hanger_bottom - tip_low))]
        ped_c, ped_h = box("pedestal")
        work_z = [("pedestal", 2 * ped_h[2]), ("chuck", 2 * chuck_h[2]), ("wafer", 2 * wafer_h[2])]
        lengths_y = []
    else:
        col_c, col_h = box("column")
        arm_c, arm_h = box("arm")
        arm_bottom = arm_c[2] - arm_h[2]
        lengths_z = [("posts", 2 * col_h[2]), ("beam", -2 * arm_h[2]), ("stages", -(arm_bottom - hanger_top)),
                     ("hanger", -2 * hanger_h[2]), ("tool", -(hanger_bottom - tip_low))]
        chuck_bottom = chuck_c[2] - chuck_h[2]
        work_z = [("stages", chuck_bottom - base_top), ("chuck", 2 * chuck_h[2]), ("wafer", 2 * wafer_h[2])]
        lengths_y = [("base", col_c[1] - base_c[1]), ("beam", -(col_c[1] - tip_c[1]))]
    total = np.zeros(3)
    total[2] = sum(a(n) * L for n, L in lengths_z) - sum(a(n) * L for n, L in work_z)
    total[1] = sum(a(n) * L for n, L in lengths_y)
    # The loop closes: the z lengths carry the base top to the tip, and to the wafer surface.
    assert base_top + sum(L for _, L in lengths_z) == pytest.approx(tip_low, abs=1e-12)
    assert base_top + sum(L for _, L in work_z) == pytest.approx(wafer_c[2] + wafer_h[2], abs=1e-12)
    z = {}
    for side, lengths in ((1, lengths_z), (-1, work_z)):
        for n, L in lengths:
            z.setdefault(n, []).append((side, L))
    return total, tip_low - (wafer_c[2] + wafer_h[2]), z


@pytest.mark.parametrize("name, layout", [("thermal_drift_gantry", "gantry"),
                                          ("thermal_drift_wafer_stage", "wafer_stage")])
def test_shipped_drift_per_kelvin_is_the_sum_over_the_compiled_geometry(run_scenario, name, layout):
    """`microrobot run thermal_drift_<layout>`: metrics.json's drift per kelvin (MuJoCo's displacement of
    the tool chain's root minus the work chain's, over the machine's dT at the end) equals the sum of
    side * alpha * L over the members, lengths from the compiled geoms, alphas from the layout's thermal
    section. Its tolerance, 1e-4 relative (0.12 nm/K in z; measured 1.2e-5 at most): the joint equalities
    lag their target by their sag, ~1e-11 m (physics/thermal.py SOLIMP); a length 10 um of aluminium off
    (0.23 nm/K), or any member but the 0.5 mm wafer in another material, is more than that."""
    r = run_scenario(name)
    assert r.status == "ok", r.message
    record = json.loads((r.out_dir / "metrics.json").read_text())
    block = record["thermal"]
    assert set(block) == {"model", "delta_t_k", *(f"tip_wafer_drift_{a}_m" for a in "xyz"),
                          *(f"drift_per_k_{a}_m_per_k" for a in "xyz")}  # no self-agreement (loop_drift_*)
    assert block["model"].startswith("prescribed: rigid translations of the tool and work chain roots")
    s = scenario.load(name)
    per_kelvin, _, _ = _loop_from_geometry(layout, s)
    measured = np.array([block[f"drift_per_k_{a}_m_per_k"] for a in "xyz"])
    big = np.abs(per_kelvin) > 1e-9
    assert big[2] and (layout == "gantry") != big[1]  # the wafer stage's arm drifts in y too
    np.testing.assert_allclose(measured[big], per_kelvin[big], rtol=1e-4)
    assert np.all(np.abs(measured[~big]) < 1e-12)
    # per kelvin of the machine's dT at the run's end, the first-order response to its step (written here)
    h = s.thermal
    assert h.ramp_s == 0.0 and not h.members
    dT = h.delta_t_k * (1.0 - math.exp(-(record["t_end_s"] - h.start_s) / h.time_constant_s))
    assert block["delta_t_k"] == pytest.approx(dT, rel=1e-12)
    np.testing.assert_allclose([block[f"tip_wafer_drift_{a}_m"] / dT for a in "xyz"], measured, rtol=1e-12)


@pytest.mark.parametrize("layout", ["gantry", "wafer_stage"])
def test_drift_is_the_loop_sum_and_linear_in_delta_t(layout):
    per_kelvin, gap, _ = _loop_from_geometry(layout)
    assert gap == pytest.approx(5e-3, rel=1e-9)  # the clearance: what the tool side does not span
    settled = -math.expm1(-DURATION / TAU)  # each member's dT / step at the run's end
    cold = _tip_against_wafer(_held(layout, 0.0))
    for dT in (1.0, -2.0):
        sim = _held(layout, dT)
        expected = per_kelvin * dT * settled
        moved = _tip_against_wafer(sim) - cold  # from MuJoCo's poses, stages taken out
        stats = sim.thermal_stats()
        metric = np.array([stats[f"tip_wafer_drift_{a}_m"] for a in "xyz"])
        big = np.abs(expected) > 1e-9
        assert big[2] and (layout == "gantry") != big[1]  # the wafer stage's arm drifts in y too
        np.testing.assert_allclose(moved[big], expected[big], rtol=1e-2)
        np.testing.assert_allclose(metric[big], expected[big], rtol=1e-2)
        assert np.all(np.abs(moved[~big]) < 1e-9) and np.all(np.abs(metric[~big]) < 1e-12)
        if dT == 1.0:
            one = metric
        else:  # linear: -2 K drifts -2 times as far as 1 K
            np.testing.assert_allclose(metric[big], -2.0 * one[big], rtol=1e-4)


def test_zero_delta_t_is_zero_drift_and_nothing_built():
    plain = _held("wafer_stage", 0.0)  # [thermal] present, dT = 0: nothing is built or reported
    assert plain.thermal_stats() is None and "thermal_tool" not in [plain.model.body(b).name for b in
                                                                     range(plain.model.nbody)]
    s = scenario.from_raw(_raw("wafer_stage", 0.0), "<test>")
    forced = model.build(s.layout, s.dt_s, thermal_drift=True)  # the thermal joints there, held at 0
    sim = _held("wafer_stage", 0.0, built=forced)
    stats = sim.thermal_stats()
    assert all(abs(stats[f"tip_wafer_drift_{a}_m"]) < 1e-11 for a in "xyz")  # the equalities' sag only
    # ... and the stages hold where the plain model's do, to well under a nanometre
    for a in sim.built.axes:
        assert abs(sim.position(a.name) - plain.position(a.name)) < 1e-10


def test_per_member_history_moves_only_that_member():
    """Only the posts (column) warm, by a ramp: the drift is alpha_posts * dT(t) * L_posts alone, with the
    column's height read from its compiled geom, the alpha from the layout's thermal section and dT(t)
    the first-order ramp response solved in this file (_first_order). The ramp ends 2 tau before the
    run does: dT is then 2.3 % short of the step's (a step, or a ramp without the lag, would fail)."""
    sim = _held("wafer_stage", 0.0, members={"posts": {"delta_t_k": 2.0, "ramp_s": 0.3, "time_constant_s": TAU}})
    (side, L), = _loop_from_geometry("wafer_stage")[2]["posts"]
    assert side == 1 and L > 0  # the column stands up from the base's top
    dT = _first_order(sim.time_s, 2.0, 0.0, 0.3, TAU)
    assert dT < 0.98 * 2.0
    stats = sim.thermal_stats()
    assert stats["tip_wafer_drift_z_m"] == pytest.approx(_alpha(sim.scenario.layout.thermal, "posts") * dT * L,
                                                         rel=1e-3)
    assert abs(stats["tip_wafer_drift_y_m"]) < 1e-12
    assert all(stats[f"drift_per_k_{a}_m_per_k"] is None for a in "xyz")  # a member has its own history


def test_member_temperature_is_the_first_order_response():
    """The closed form against a fine Euler integration of tau * y' = u(t) - y, for a ramp and a step."""
    for start, ramp, tau in ((0.1, 0.3, 0.2), (0.05, 0.0, 0.1), (0.0, 0.2, 0.0)):
        dt, y, t = 1e-5, 0.0, 0.0
        for k in range(60000):
            t = k * dt
            s = t - start
            u = 0.0 if s <= 0 else (1.5 if s >= ramp else 1.5 * s / ramp)
            if k % 10000 == 0:
                assert thermal.member_temperature(t, 1.5, start, ramp, tau) == pytest.approx(
                    u if tau == 0 else y, abs=2e-4)
                if ramp > 0 and tau > 0:  # this file's own closed form (the per-member test's reference)
                    assert _first_order(t, 1.5, start, ramp, tau) == pytest.approx(y, abs=2e-4)
            y += dt / tau * (u - y) if tau > 0 else 0.0


@pytest.mark.parametrize("override, key", [
    ({"thermal": {"time_constant_s": -1.0}}, "thermal.time_constant_s"),
    ({"thermal": {"members": {"posts": {"ramp_s": -0.1}}}}, "thermal.members.posts.ramp_s"),
    ({"thermal": {"members": {"roof": {"delta_t_k": 1.0}}}}, "thermal.members.roof"),
    ({"layout": {"file": "gantry", "thermal": {"posts": "wood"}}}, "layout.thermal.posts"),
    ({"layout": {"file": "gantry", "thermal": {"alpha_steel_per_k": -1e-6}}}, "layout.thermal.alpha_steel_per_k"),
    ({"layout": {"file": "single_stage"}, "thermal": {"delta_t_k": 1.0}}, "thermal.delta_t_k"),
])
def test_bad_values_are_one_line_errors_naming_the_key(override, key):
    raw = {"layout": {"file": "gantry"}, **override}
    with pytest.raises(ScenarioError) as e:
        scenario.from_raw(raw, "<test>")
    assert e.value.key == key and "\n" not in str(e.value)
