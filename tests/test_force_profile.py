"""The desired-force profiles (control/force_profile.py) against their shapes written out here: the kernel's
profile_value (value, rate, second derivative) and the metrics' profile_values at chosen times, for each
kind, before, at and after its start, so a wrong ramp slope, step time or sine phase fails here rather
than being copied into the force-tracking tests' reference."""
import math

import numpy as np
import pytest

from microrobot.control import force_profile as fp
from microrobot.schema.records import array_of

F0 = 50e-6  # force.desired_n [N]


def _kernel(p, force_start_s=0.0):
    rec = fp.ForceProfileRecord()
    fp.fill(rec, p, F0, force_start_s, 1e3)
    r = array_of(fp.ForceProfileRecord, [rec])[0]
    return lambda t: fp.profile_value(r, float(t))


def test_a_ramp_from_50_to_10_uN_over_half_a_second_starting_at_1_s():
    p = fp.ForceProfileParams(kind="ramp", start_s=1.0, to_n=10e-6, duration_s=0.5)
    f = _kernel(p)
    slope = (10e-6 - 50e-6) / 0.5  # -80 uN/s
    for t, want, rate in ((0.5, 50e-6, 0.0), (1.0, 50e-6, slope), (1.25, 30e-6, slope), (1.6, 10e-6, 0.0)):
        got = f(t)
        assert got[0] == pytest.approx(want, abs=1e-15) and got[1] == pytest.approx(rate, abs=1e-12), (t, got)
        assert got[2] == 0.0
    ts = np.array([0.5, 1.0, 1.25, 1.6])
    assert fp.profile_values(p, F0, 0.0, ts) == pytest.approx([50e-6, 50e-6, 30e-6, 10e-6], abs=1e-15)


def test_steps_switch_at_their_times_after_the_start_and_hold():
    p = fp.ForceProfileParams(kind="steps", start_s=0.5, times_s=[0.2, 0.7], forces_n=[20e-6, 80e-6])
    f = _kernel(p)
    want = {0.6: 50e-6, 0.69: 50e-6, 0.71: 20e-6, 1.19: 20e-6, 1.21: 80e-6, 3.0: 80e-6}
    for t, v in want.items():
        assert f(t)[0] == pytest.approx(v, abs=1e-15) and f(t)[1] == 0.0, t
    ts = np.array(list(want))
    assert fp.profile_values(p, F0, 0.0, ts) == pytest.approx(list(want.values()), abs=1e-15)


def test_a_sine_starts_at_its_phase_zero_with_its_derivatives():
    p = fp.ForceProfileParams(kind="sine", start_s=0.3, amplitude_n=20e-6, frequency_hz=5.0)
    f = _kernel(p)
    w = 2 * math.pi * 5.0
    for t in (0.2, 0.3, 0.35, 0.42, 1.0):
        tau = t - 0.3
        if tau < 0:
            want = (F0, 0.0, 0.0)
        else:
            want = (F0 + 20e-6 * math.sin(w * tau), 20e-6 * w * math.cos(w * tau), -20e-6 * w * w * math.sin(w * tau))
        assert f(t) == pytest.approx(want, abs=1e-12), t
    ts = np.array([0.2, 0.3, 0.35, 0.42, 1.0])
    want = [F0 if t < 0.3 else F0 + 20e-6 * math.sin(w * (t - 0.3)) for t in ts]
    assert fp.profile_values(p, F0, 0.0, ts) == pytest.approx(want, abs=1e-15)


def test_a_profile_starts_no_earlier_than_force_control():
    """start_s = 0 under force control from 0.4 s: the ramp begins at 0.4 s, as the module says (t0 is the
    later of the two)."""
    p = fp.ForceProfileParams(kind="ramp", start_s=0.0, to_n=10e-6, duration_s=0.5)
    f = _kernel(p, force_start_s=0.4)
    assert f(0.39)[0] == F0 and f(0.65)[0] == pytest.approx(30e-6, abs=1e-15)
    assert fp.profile_values(p, F0, 0.4, np.array([0.65]))[0] == pytest.approx(30e-6, abs=1e-15)
