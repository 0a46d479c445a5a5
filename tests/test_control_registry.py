"""The controller-kind registry (control/registry.py): what is generated from KINDS agrees with what the
kinds declare, and switching modes / changing gains does what the kinds' hooks say."""
import dataclasses

import numpy as np
import pytest

from microrobot.schema import records
from microrobot.schema import scenario as scenario_mod
from microrobot.control import registry
from microrobot.control.config import ControlGains
from microrobot.control.kind import ControllerKind
from microrobot.schema.params import iter_keys
from microrobot.kernel.sim import Simulation


def test_modes_and_their_constants_come_from_the_kinds_by_name():
    assert registry.MODES == tuple(k.name for k in registry.KINDS)
    assert registry.MODES[registry.OPEN_LOOP] == "open_loop"
    assert registry.MODES[registry.MOTION] == "motion"
    assert registry.MODES[registry.FORCE] == "force"
    assert set(registry.RUN_MODES) == {"open_loop", "motion", "force"}  # what control.mode offers


def test_the_control_record_has_every_kinds_records_under_their_names():
    names = [f.name for f in dataclasses.fields(registry.AxisControlRecord)]
    declared = [name for k in registry.KINDS for name, _ in k.records]
    assert names == ["mode", *declared, "out"]
    # the names tasks and columns read
    assert {"servo", "reference", "force", "drive", "out"} <= set(names)
    dt = records.dtype_of(registry.AxisControlRecord)
    for k in registry.KINDS:
        for name, cls in k.records:
            assert dt[name] == records.dtype_of(cls)


def test_the_gains_keep_their_keys_defaults_and_docs():
    keys = {key: (unit, default, doc) for key, _, unit, default, doc in iter_keys(ControlGains)}
    expected = {"phi": ("1/s", 128.3, "sliding-mode gain phi"), "lambda": ("1/s", 311.7, "sliding-surface slope lambda"),
                "eps": ("m/s (rad/s)", 0.2, "boundary-layer width epsilon of the smooth switching law"),
                "eta": ("-", 1.4, "switching-gain factor eta (> 1)"), "k": ("1/s", 5.0, "friction-observer gain k"),
                "K_p": ("-", 2000.0, "proportional force gain"), "K_i": ("1/s", 5000.0, "integral force gain")}
    for key, value in expected.items():
        assert keys[key] == value
    assert ControlGains().lambda_ == 311.7
    # every kind's gains and nothing else
    declared = [f.name for k in registry.KINDS if k.gains for f in dataclasses.fields(k.gains)]
    assert [f.name for f in dataclasses.fields(ControlGains)] == declared


def test_a_gain_declared_by_two_kinds_is_refused(monkeypatch):
    @dataclasses.dataclass(frozen=True)
    class Clash:
        phi: float = 1.0

    clash = ControllerKind("clash", records=(), fill=lambda c, setup: None, gains=Clash)
    monkeypatch.setattr(registry, "KINDS", registry.KINDS + (clash,))
    with pytest.raises(TypeError, match="phi"):
        registry.gains_dataclass(__name__)


def _sim(name="force_servo_10khz", **over):
    s = scenario_mod.load(name, {"duration_s": 0.01, **over})
    return s, Simulation(s)


def test_a_force_run_starts_its_axes_in_motion_and_an_open_loop_run_in_open_loop():
    _, sim = _sim()
    assert int(sim.axis("x")["control"]["mode"]) == registry.MOTION
    _, sim = _sim("openloop_stickslip")
    assert int(sim.axis("x")["control"]["mode"]) == registry.OPEN_LOOP


def test_set_mode_runs_the_kinds_hooks():
    _, sim = _sim()
    c = sim.axis("x")["control"]
    c["force"]["started"], c["force"]["desired_n"] = 1, 5e-5
    sim.set_mode("x", "force")  # entering force: the law takes over afresh
    assert int(c["mode"]) == registry.FORCE and int(c["force"]["started"]) == 0
    assert float(c["force"]["desired_n"]) == 5e-5  # asked for before entering: kept
    c["force"]["started"] = 1
    sim.set_mode("x", "force")  # already in force: not restarted
    assert int(c["force"]["started"]) == 1
    sim.set_mode("x", "motion")  # outside force control no desired force (the f_desired column)
    assert int(c["mode"]) == registry.MOTION and float(c["force"]["desired_n"]) == 0.0
    with pytest.raises(ValueError, match="not a controller mode"):
        sim.set_mode("x", "impedance")
    assert int(c["mode"]) == registry.MOTION


def test_set_gains_reaches_the_servo_and_the_force_law_and_refuses_others():
    _, sim = _sim()
    sim.set_gains("x", phi=99.0, K_p=7.0)
    c = sim.axis("x")["control"]
    assert float(c["servo"]["phi"]) == 99.0 and float(c["force"]["K_p"]) == 7.0
    with pytest.raises(KeyError, match="nope"):
        sim.set_gains("x", nope=1.0)


def test_each_kind_fills_its_records_from_the_scenario():
    s, sim = _sim(**{"control.gains.phi": 111.0, "control.gains.K_i": 4321.0})
    c = sim.axis("x")["control"]
    assert float(c["servo"]["phi"]) == 111.0 and float(c["servo"]["lam"]) == s.control.gains.lambda_
    assert float(c["servo"]["period_s"]) == s.control.sample_period_s
    assert float(c["force"]["K_i"]) == 4321.0 and float(c["force"]["desired_n"]) == 0.0
    assert float(c["force"]["direction"]) == s.layout.pressing_direction("x")
    assert float(c["reference"]["start"]) == s.layout.axes["x"].home
    assert np.any(c["force"]["Ad"] != 0.0)
    assert float(c["drive"]["K_f"]) == s.layout.axes["x"].motor.K_f
