"""MuJoCo's contact, calibrated from k_e and k_s, is the paper's series spring (Eq. 9)."""
import mujoco
import numpy as np
import pytest

from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.physics import contact


def _static_contact(load_n: float, damping: float, steps: int) -> tuple[float, float]:
    """Press the stage into the wafer with a constant load; return (force, penetration)."""
    gap = 1e-3
    s = scenario.from_raw({"layout": {"tool": {"clearance_m": gap}, "contact": {"damping": damping}}})
    built = model.build(s.layout, s.dt_s)
    m = built.model
    d = mujoco.MjData(m)
    k = s.layout.contact.stiffness_n_per_m
    d.qpos[0] = gap + load_n / k  # start near the equilibrium penetration
    d.qfrc_applied[0] = load_n
    mujoco.mj_step(m, d, nstep=steps)
    mujoco.mj_forward(m, d)
    adr = built.tip_contact_adr
    force = float(d.sensordata[adr + contact.SENSOR_NORMAL_FORCE])  # normal contact force
    penetration = float(d.qpos[0] - gap)  # tip beyond the wafer face, from the joint position
    assert d.ncon == 1, "a sphere tip must make a single contact point"
    return force, penetration


@pytest.mark.parametrize("load_n", [50e-6, 5e-3])
def test_force_over_penetration_equals_series_stiffness(load_n):
    k_expected = 1e5 * 1e7 / (1e5 + 1e7)  # k_e*k_s/(k_e+k_s) = 9.90e4 N/m
    # Critically damped so the static state is reached: 2*sqrt(K*m) ~ 890 N*s/m.
    force, pen = _static_contact(load_n, damping=890.0, steps=20_000)
    assert force == pytest.approx(load_n, rel=1e-3)  # settled: contact carries the load
    assert force / pen == pytest.approx(k_expected, rel=0.01)


def test_fifty_micronewton_is_half_a_nanometre():
    force, pen = _static_contact(50e-6, damping=890.0, steps=20_000)
    assert pen == pytest.approx(0.505e-9, rel=0.01)


def test_undamped_contact_is_the_paper_spring():
    # Default damping 0 (Eq. 9): started at the exact equilibrium it stays there.
    k = 1e5 * 1e7 / (1e5 + 1e7)
    force, pen = _static_contact(5e-3, damping=0.0, steps=1000)
    assert force / pen == pytest.approx(k, rel=0.01)


def test_solref_mapping_round_trips():
    ref = contact.solref_for(9.9e4, 12.0, inv_weight=0.5)
    assert contact.effective_stiffness(ref[0], 0.5) == pytest.approx(9.9e4)
    assert ref[1] == pytest.approx(-12.0 * (1 - contact.IMPEDANCE) * 0.5)


def test_no_contact_before_the_gap_closes():
    s = scenario.from_raw({"layout": {"tool": {"clearance_m": 1e-6}}})
    built = model.build(s.layout, s.dt_s)
    d = mujoco.MjData(built.model)
    d.qpos[0] = 0.999e-6
    mujoco.mj_forward(built.model, d)
    assert d.ncon == 0 or float(d.sensordata[built.tip_contact_adr + contact.SENSOR_NORMAL_FORCE]) == 0.0
