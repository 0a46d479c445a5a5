"""The contact monitor on its own (monitors.update): fed made-up contact-sensor frames, its full-rate
statistics against a plain loop over the same frames that states the module doc's rules."""
import numba
import numpy as np
import pytest

from microrobot.schema import records
from microrobot.physics.monitors import SLOT_SIZE, ContactMonitorRecord, summary, update
from microrobot.physics.contact import SENSOR_DIST, SENSOR_FOUND, SENSOR_NORMAL_FORCE

NUM = 2  # slots of the contact sensor
GAP = NUM * SLOT_SIZE + 3  # the geom-distance sensor's address, after a few other sensors' values


@numba.njit
def _feed(monitors, frames, times):
    """update() on monitor 0, one frame (the sensordata after one physics step) at a time."""
    out = np.empty(len(times))
    for i in range(len(times)):
        out[i] = update(monitors[0], frames[i], times[i])
    return out


def _frames(contacts, gaps):
    """sensordata per step: contacts[i] = [(normal force, dist) of each found slot]."""
    frames = np.zeros((len(contacts), GAP + 1))
    for i, slots in enumerate(contacts):
        for k, (f, dist) in enumerate(slots):
            a = k * SLOT_SIZE
            frames[i, a + SENSOR_FOUND] = 1.0
            frames[i, a + SENSOR_NORMAL_FORCE] = f
            frames[i, a + SENSOR_DIST] = dist
        frames[i, GAP] = gaps[i]
    return frames


def _reference(contacts, times, window):
    """The rules of monitors.py's doc, written out step by step."""
    first, peak, losses, fmax, pmax, touching = None, 0.0, 0, 0.0, 0.0, False
    forces = []
    for slots, t in zip(contacts, times):
        f = sum(fs for fs, _ in slots)
        pen = max([0.0] + [-d for _, d in slots])
        forces.append(f)
        pmax = max(pmax, pen)
        if f > 0:
            first = t if first is None else first
            if t - first <= window:
                peak = max(peak, f)
            fmax = max(fmax, f)
            touching = True
        elif touching:
            losses += 1
            touching = False
    return forces, {"first_contact_s": first, "peak_force_n": peak if first is not None else None,
                    "contact_losses": float(losses), "max_force_n": fmax, "max_penetration_m": pmax}


def _monitor(window=0.05):
    return records.array_of(ContactMonitorRecord, [ContactMonitorRecord(adr=0, num=NUM, gap_adr=GAP,
                                                                        peak_window_s=window)])


def test_first_contact_peak_window_losses_and_maxima_follow_the_rules():
    rng = np.random.default_rng(3)
    dt, n = 1e-3, 400
    times = np.arange(n) * dt
    contacts = []
    for i in range(n):
        if 50 <= i < 120 or 200 <= i < 230 or 300 <= i < 310:  # three touches and losses, then the last
            slots = [(float(rng.uniform(1e-6, 9e-5)), -float(rng.uniform(0, 1e-9)))]
            if i % 3 == 0:  # a second contact point now and then: forces add, the deepest counts
                slots.append((float(rng.uniform(1e-6, 9e-5)), -float(rng.uniform(0, 2e-9))))
            contacts.append(slots)
        elif i >= 390:
            contacts.append([(2e-4, -3e-9)])  # the largest force, after the peak window
        else:
            contacts.append([])
    gaps = rng.uniform(-1e-9, 1e-4, n)
    mon = _monitor(window=0.05)
    forces = _feed(mon, _frames(contacts, gaps), times)
    want_forces, want = _reference(contacts, times, 0.05)
    np.testing.assert_allclose(forces, want_forces, rtol=1e-15, atol=0)
    got = summary(mon[0])
    assert got["first_contact_s"] == pytest.approx(50 * dt, abs=1e-15)
    assert got["contact_losses"] == 3.0 == want["contact_losses"]
    assert got["peak_force_n"] == pytest.approx(want["peak_force_n"], rel=1e-15)
    assert got["peak_force_n"] <= 1.8e-4 < got["max_force_n"]  # the late 200 uN is outside the window
    assert got["max_force_n"] == pytest.approx(want["max_force_n"], rel=1e-15) and want["max_force_n"] == 2e-4
    assert got["max_penetration_m"] == pytest.approx(want["max_penetration_m"], rel=1e-15)
    assert mon[0]["gap_m"] == gaps[-1]  # the latest reading of the pair's distance sensor
    assert mon[0]["in_contact"] == 1.0 and mon[0]["force_n"] == pytest.approx(2e-4)


def test_no_contact_leaves_no_first_contact_and_no_peak():
    n = 20
    mon = _monitor()
    forces = _feed(mon, _frames([[]] * n, np.full(n, 5e-6)), np.arange(n) * 1e-5)
    assert not forces.any()
    assert summary(mon[0]) == {"first_contact_s": None, "peak_force_n": None, "contact_losses": 0.0,
                               "max_force_n": 0.0, "max_penetration_m": 0.0}
    assert mon[0]["gap_m"] == 5e-6


def test_simulation_configures_monitors_from_the_model_and_reset_keeps_the_configuration():
    """Simulation sets each monitor's slot layout from its contact sensor (the insertion kind's pin_hole
    reports the contact frame, the tip-wafer pair does not); reset_monitor zeroes the statistics only."""
    from microrobot.kernel.sim import Simulation
    from microrobot.physics.monitors import CONFIG_FIELDS, SLOT_SIZE_FRAME
    from microrobot.schema import scenario as scenario_mod

    sim = Simulation(scenario_mod.load("scenarios/insertion_gantry.toml"))
    m = sim.model
    for i, name in enumerate(sim.monitor_names):  # independent of configure(): the sensor's own data size
        sid = m.sensor(f"{name}_contact").id
        assert sim.contacts[i]["slot"] * sim.contacts[i]["num"] == m.sensor_dim[sid], name
    pin = sim.contacts[sim.monitor_names.index("pin_hole")]
    tip = sim.contacts[sim.monitor_names.index("tip_wafer")]
    assert (pin["slot"], pin["frame"], tip["slot"], tip["frame"]) == (SLOT_SIZE_FRAME, 1, SLOT_SIZE, 0)
    assert tip["gap_adr"] >= 0
    pin["ratio_on"] = 1
    for c in (pin, tip):  # made-up statistics
        c["force_n"], c["first_contact_s"], c["max_force_n"], c["losses"], c["max_axial_n"] = 1.0, 0.2, 2.0, 3.0, 4.0
        c["force_world"][:] = 5.0
        c["ratio_hist"][7] = 6.0
    before = {n: {k: sim.contacts[i][k].copy() for k in CONFIG_FIELDS} for i, n in enumerate(sim.monitor_names)}
    for name in ("pin_hole", "tip_wafer"):
        sim.reset_monitor(name)
    fresh = ContactMonitorRecord()
    for name in ("pin_hole", "tip_wafer"):
        c = sim.contacts[sim.monitor_names.index(name)]
        for k in CONFIG_FIELDS:
            assert c[k] == before[name][k], (name, k)
        assert (c["force_n"], c["first_contact_s"], c["max_force_n"], c["losses"], c["max_axial_n"]) == \
            (0.0, fresh.first_contact_s, 0.0, 0.0, 0.0)
        assert not c["force_world"].any() and not c["ratio_hist"].any()
    assert pin["ratio_on"] == 1 and pin["frame"] == 1
