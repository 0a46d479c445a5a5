"""The full adhesion cycle on the compliant gripper (issues 18 and 29): the quasi-static approach (snap-in,
read from the motion), hold, and a force ramp down into a pull until the contact snaps off. Short variants
of the shipped adhesion_cycle_* scenarios (the hold and the ramp shortened). The measured snap-in gap and
pull-off (the flexure's largest tension in contact) against the textbook formulas written here ((A*R/(3*k))^(1/3),
A*R/(6*D0^2) and 4*pi*gamma*R*cos(theta)), the release (the tip leaves the wafer) and the loop's
boundedness: after the release the force law's integral retracts Z at the rate K_i*|f_d|/(phi*lambda) the
law itself gives, far from any current limit."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from microrobot.results.output import read_timeseries
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError

R_TIP = 50e-6
A, D0 = 1e-19, 0.4e-9
VDW_PULL_OFF = A * R_TIP / (6 * D0 ** 2)
CAPILLARY_PULL_OFF = 4 * math.pi * 0.073 * R_TIP * math.cos(0.3)
SNAP_IN = (A * R_TIP / (3 * 50.0)) ** (1 / 3)  # the layout's 50 N/m flexure (SPEC sec. 8)
T0 = 7.2  # the shipped cycles' times are 7.2 s later than before issue 29: the 3 nm/s approach
SHORT = {"force.profile.start_s": T0 + 0.9, "force.profile.duration_s": 0.6, "duration_s": T0 + 1.7}
CASES = {"vdw": ("adhesion_cycle_vdw_compliant", VDW_PULL_OFF, -10e-6),
         "capillary": ("adhesion_cycle_capillary_compliant", VDW_PULL_OFF + CAPILLARY_PULL_OFF, -70e-6)}


@pytest.mark.parametrize("law", sorted(CASES))
def test_the_cycle_snaps_in_holds_and_snaps_off_at_the_law_s_pull_off(run_scenario, law):
    name, pull_off, to_n = CASES[law]
    r = run_scenario(name, **SHORT)
    assert r.status == "ok", r.message
    m = json.loads((Path(r.out_dir) / "metrics.json").read_text())
    tw = m["contacts"]["tip_wafer"]
    s = scenario.load(name, SHORT)
    assert s.force.profile.to_n == to_n and s.layout.adhesion.tip_wafer.on
    # snap-in on the approach, seen in the motion, at the vdW formula (the meniscus condenses inside that gap:
    # 2 nm at 60 % RH)
    assert abs(tw["snap_in_gap_m"] / SNAP_IN - 1) < 0.05
    # the largest tension the flexure carried in contact before it let go: the laws' pull-off
    assert abs(tw["pull_off_force_n"] / pull_off - 1) < 0.02 and tw["releases"] == 1
    cols, rows = read_timeseries(r.out_dir)
    col = {c: rows[:, i] for i, c in enumerate(cols)}
    t, fc, gap = col["t"], col["f_contact"], col["tip_gap"]
    hold = (t > T0 + 0.85) & (t < T0 + 0.9)
    assert np.all(np.abs(col["f_measured"][hold] - 50e-6) < 0.5e-6)  # the hold at 50 uN after the snap-in
    last = np.nonzero(fc > 0)[0][-1]
    # released during the pull: the sensor read the law's tension then (the contact let go at f_d = -pull-off)
    assert T0 + 0.9 < t[last] < T0 + 1.5
    assert abs(-col["f_desired"][last] / pull_off - 1) < 0.05
    assert abs(-col["f_measured"][last] / pull_off - 1) < 0.05
    assert np.all(fc[last + 1:] == 0) and gap[-1] > 1e-6  # the tip left: a micrometre off the wafer
    # bounded: a steady retraction at the law's own rate, the current far from its limit
    g = s.control.gains
    rate = s.control.gains.K_i * abs(to_n) / (g.phi * g.lambda_)
    end = t > T0 + 1.6
    assert np.all(np.abs(col["z.vel"][end] / rate - 1) < 0.05)
    limit = s.layout.axes["z"].motor.current_limit_a
    assert np.abs(col["z.current"][t > T0 + 0.9]).max() < 0.5 * limit
    assert m["metrics"]["max_current_a"] < 0.5 * limit


def test_a_pull_needs_adhesion_on_the_tool_s_contact():
    """A negative desired force is a pull on an adhered tip: accepted with layout.adhesion.tip_wafer on,
    one line naming the key without it (tests/test_force_tracking.py BAD: to_n, forces_n)."""
    ramp = {"force.profile.kind": "ramp", "force.profile.to_n": -1e-6}
    steps = {"force.profile.kind": "steps", "force.profile.times_s": [0.1], "force.profile.forces_n": [-1e-6]}
    for over, key in ((ramp, "force.profile.to_n"), (steps, "force.profile.forces_n[0]")):
        assert scenario.load("adhesion_snapin_vdw_compliant", over).force.profile.kind == over["force.profile.kind"]
        with pytest.raises(ScenarioError) as e:
            scenario.load("robot_touchdown_compliant_gantry", over)
        assert f": {key}: " in str(e.value) and "layout.adhesion.tip_wafer" in str(e.value)
    # the sine keeps its rule (an amplitude above force.desired_n), adhesion or not
    with pytest.raises(ScenarioError):
        scenario.load("adhesion_snapin_vdw_compliant", {"force.profile.kind": "sine",
                                                        "force.profile.amplitude_n": 60e-6})
