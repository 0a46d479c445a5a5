"""What the controller sees (physics/sensors.py) on its own: encoder quantization and backward-difference
velocity, the force sensor's tare, noise and resolution, and what each source reads; against plain
arithmetic and the statistics the noise must have, not against the module's own formulas."""
import math

import numba
import numpy as np
import pytest

from microrobot.schema import records
from microrobot.physics import sensors
from microrobot.physics.sensors import CONTACT, FLEXURE, SITE, EncoderRecord, ForceSensorRecord


@numba.njit
def _encoder(recs, xs, period):
    out = np.empty((len(xs), 2))
    for i in range(len(xs)):
        sensors.encoder_sample(recs[0], xs[i], period)
        out[i, 0], out[i, 1] = recs[0].x_m, recs[0].v_m
    return out


@numba.njit
def _samples(recs, readings, tare_at):
    """One reading and one control sample per step; a tare asked for before step tare_at."""
    out = np.empty(len(readings))
    for i in range(len(readings)):
        if i == tare_at:
            recs[0].tare_pending = 1
        recs[0].reading = readings[i]
        sensors.sample_force(recs[0])
        out[i] = recs[0].measured
    return out


@numba.njit
def _read(recs, sensordata, monitors):
    sensors.read_force(recs[0], sensordata, monitors)
    return recs[0].reading


def _force_sensor(**kw):
    return records.array_of(ForceSensorRecord, [ForceSensorRecord(**kw)])


@pytest.mark.parametrize("value, step, expected", [(0.0, 20e-9, 0.0), (29e-9, 20e-9, 20e-9), (31e-9, 20e-9, 40e-9),
                                                   (-31e-9, 20e-9, -40e-9), (1.234e-3, 0.0, 1.234e-3)])
def test_quantize_rounds_to_the_nearest_multiple(value, step, expected):
    assert sensors.quantize(value, step) == pytest.approx(expected, rel=1e-12, abs=1e-18)


def test_the_encoder_reads_multiples_of_its_resolution_and_differences_them_over_the_period():
    res, period = 20e-9, 1e-4
    t = np.arange(200) * period
    x = 3e-6 * np.sin(2 * np.pi * 7 * t) + 1e-9  # micrometres: many counts, not on the grid
    out = _encoder(records.array_of(EncoderRecord, [EncoderRecord(resolution=res)]), x, period)
    counts = out[:, 0] / res
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)  # on the grid
    assert np.max(np.abs(out[:, 0] - x)) <= res / 2 * (1 + 1e-9)  # the nearest count
    assert out[0, 1] == 0.0  # the first sample has no predecessor
    np.testing.assert_allclose(out[1:, 1], np.diff(out[:, 0]) / period, rtol=1e-12, atol=1e-12)
    ideal = _encoder(records.array_of(EncoderRecord, [EncoderRecord(resolution=0.0)]), x, period)
    np.testing.assert_array_equal(ideal[:, 0], x)


def test_a_tare_takes_the_reading_at_the_next_sample_and_is_subtracted_from_then_on():
    readings = np.array([0.51, 0.51, 0.51, 0.51 + 30e-6, 0.51 + 50e-6])  # the gripper's weight, then contact
    out = _samples(_force_sensor(), readings, 2)
    np.testing.assert_allclose(out[:2], readings[:2], rtol=1e-15)  # untared
    assert out[2] == 0.0
    np.testing.assert_allclose(out[3:], [30e-6, 50e-6], rtol=1e-9)


def test_the_noise_is_gaussian_with_the_set_deviation_and_the_reading_quantized():
    std, res, n = 2e-6, 0.5e-6, 40_000
    noisy = _force_sensor(noise_std_n=std, rng=sensors.seed_state(7, 0))
    out = _samples(noisy, np.full(n, 50e-6), -1)
    err = out - 50e-6
    assert abs(err.mean()) < 4 * std / math.sqrt(n)
    assert err.std() == pytest.approx(std, rel=0.02)  # ~0.35 % standard error at 40 000 samples
    assert abs(np.mean(((err / std) ** 4)) - 3.0) < 0.15  # a normal's kurtosis (uniform: 1.8)
    assert abs(np.corrcoef(err[1:], err[:-1])[0, 1]) < 0.02  # white
    again = _samples(_force_sensor(noise_std_n=std, rng=sensors.seed_state(7, 0)), np.full(n, 50e-6), -1)
    np.testing.assert_array_equal(out, again)  # the same seed, the same noise
    other = _samples(_force_sensor(noise_std_n=std, rng=sensors.seed_state(7, 1)), np.full(n, 50e-6), -1)
    assert abs(np.corrcoef(out, other)[0, 1]) < 0.02  # each sensor its own stream
    q = _samples(_force_sensor(noise_std_n=std, resolution_n=res, rng=sensors.seed_state(7, 0)), np.full(n, 50e-6), -1)
    np.testing.assert_allclose(q / res, np.round(q / res), rtol=0, atol=1e-9)
    assert np.max(np.abs(q - out)) <= res / 2 * (1 + 1e-9)  # the same noise, rounded


def test_each_source_reads_its_own_quantity():
    from microrobot.physics.monitors import ContactMonitorRecord

    mons = records.array_of(ContactMonitorRecord, [ContactMonitorRecord(), ContactMonitorRecord(force_n=7e-5)])
    data = np.zeros(12)
    data[3:6] = [1e-4, -2e-4, 0.5]  # a site force sensor's 3 components
    site = _force_sensor(source=SITE, adr=3, axis=np.array([0.0, 0.6, 0.8]))
    assert _read(site, data, mons) == pytest.approx(0.6 * -2e-4 + 0.8 * 0.5, rel=1e-12)
    data[8] = -2e-6  # a flexure's deflection: 2 um back against the approach
    flex = _force_sensor(source=FLEXURE, adr=8, stiffness_n_per_m=50.0)
    assert _read(flex, data, mons) == pytest.approx(100e-6, rel=1e-12)
    grip = _force_sensor(source=CONTACT, monitor=1)
    assert _read(grip, data, mons) == 7e-5
