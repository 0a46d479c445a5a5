"""A time-varying force reference for force control (`[force.profile]`): the desired force f_d(t).

Kinds (t: the run's time [s]; t0 = max(profile.start_s, force.start_s), the profile's start;
f0 = force.desired_n, the force before it):

  constant  f_d = f0 throughout (the default; the force law then runs exactly as without a profile)
  ramp      linear from f0 at t0 to `to_n` at t0 + `duration_s`, then holds `to_n`
  steps     f0, then forces_n[i] from t0 + times_s[i] on (times after t0, increasing)
  sine      f0 + amplitude_n * sin(2 pi frequency_hz (t - t0)) from t0 on

Sign: the desired force is what the force sensor reads, positive when the tool presses on the
work (physics/sensors.py: the flexure's reading -K*deflection is positive pushed back against the
approach; a site sensor's projection on the pressing direction likewise). A tension (the work
holding the tool back as it retracts) reads negative, and the PI law (control/force_pi.py,
ft = f_d - f_measured) retracts the axis while the measured force is above f_d. A contact alone
cannot pull, so a negative force (ramp to_n, steps forces_n) is an error unless the tool's contact
has adhesion laws (layout.adhesion.tip_wafer on: physics/adhesion.py): then it is a pull on the
adhered tip, and a pull beyond the contact's pull-off force releases it (the cycle scenarios
adhesion_cycle_*: after the release nothing holds the tip, the measured force is ~0 above f_d
and the integral retracts the axis at K_i*|f_d|/(phi*lambda) until the run ends). The sine stays
nonnegative (amplitude_n <= force.desired_n).

The force law (control/force_pi.py force_reference) evaluates the profile at each control sample
(`profile_value`, njit: no allocation) and regulates to it; the `f_desired` column shows that
reference. With `feedforward`, the reference is also fed forward through the force path's
stiffness K (design/analysis.py force_path): x_d += dir (f_d - f0)/K, xdot_d += dir fdot_d/K,
xddot_d += dir fddot_d/K, so the PI law only corrects what the static compliance model misses.
The metrics (kernel/metrics.py ForceMetrics) evaluate the same profile (`profile_values`, numpy)
at every metrics row: the tracking error over [t0 + settle_s, end] and, for a sine, the gain and
phase of the true contact force at the reference frequency.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.schema.params import ScenarioError, param
from microrobot.schema.records import array_field

KINDS = ("constant", "ramp", "steps", "sine")
CONSTANT, RAMP, STEPS, SINE = range(len(KINDS))
MAX_STEPS = 32  # entries of a steps profile (the kernel record holds a fixed-size array)
MIN_SAMPLES_PER_PERIOD = 20.0  # a sine's period spans at least this many control samples
# The keys each kind reads; kind, start_s, settle_s and feedforward are every kind's.
KIND_KEYS = {"constant": (), "ramp": ("to_n", "duration_s"), "steps": ("times_s", "forces_n"),
             "sine": ("amplitude_n", "frequency_hz")}


@dataclasses.dataclass(frozen=True)
class ForceProfileParams:
    """The desired force over time (`[force.profile]`, module doc)."""

    kind: str = param("constant", "-", "the desired force's shape: constant: force.desired_n throughout; ramp: "
                      "linear from force.desired_n to to_n over duration_s, then holds; steps: forces_n[i] from "
                      "start_s + times_s[i] on; sine: force.desired_n + amplitude_n*sin(2 pi frequency_hz (t - "
                      "start_s))", choices=KINDS)
    start_s: float = param(0.0, "s", "run time at which the profile begins (force.desired_n before it; earlier "
                           "than force.start_s: it begins with force control)", "nonnegative")
    to_n: float = param(0.0, "N", "ramp: the force it ends at (>= 0; negative, a pull, only with adhesion laws on "
                        "the tool's contact, layout.adhesion.tip_wafer)", "any")
    duration_s: float = param(1.0, "s", "ramp: its duration", "any")
    times_s: list[float] = param([], "s", "steps: when each force begins, after start_s (increasing)", "any")
    forces_n: list[float] = param([], "N", "steps: the forces, one per time (>= 0; negative, a pull, only with "
                                  "adhesion laws on the tool's contact, layout.adhesion.tip_wafer)", "any")
    amplitude_n: float = param(0.0, "N", "sine: amplitude about force.desired_n", "any")
    frequency_hz: float = param(1.0, "Hz", "sine: frequency (at most 1/20 of the control sample rate)", "any")
    settle_s: float = param(0.5, "s", "time after start_s left out of the tracking metrics (the transient of "
                            "the switch into the profile; 0.5 s is ten time constants of the compliant "
                            "gantry's slowest force pole, 52 ms)", "nonnegative")
    feedforward: bool = param(True, "-", "feed the reference forward through the force path's stiffness K: "
                              "x_d += dir (f_d - force.desired_n)/K, with its rate and acceleration")


@dataclasses.dataclass
class ForceProfileRecord:
    """The profile as the kernel evaluates it (part of control/force_pi.py ForceLawRecord)."""

    kind: int = CONSTANT
    t0: float = 0.0  # the profile's start [s]
    base_n: float = 0.0  # force.desired_n [N]
    to_n: float = 0.0
    duration_s: float = 1.0
    n: int = 0  # steps in use
    times: np.ndarray = array_field((MAX_STEPS,), "steps: absolute start times [s]")
    forces: np.ndarray = array_field((MAX_STEPS,), "steps: forces [N]")
    amplitude_n: float = 0.0
    omega: float = 0.0  # sine: 2 pi frequency_hz [rad/s]
    feedforward: int = 0
    inv_k: float = 0.0  # 1 / the force path's stiffness [m/N]


def fill(rec: ForceProfileRecord, p: ForceProfileParams, base_n: float, force_start_s: float,
         stiffness_n_per_m: float) -> None:
    """The record of profile `p` starting no earlier than force control (force_start_s)."""
    rec.kind = KINDS.index(p.kind)
    rec.t0 = max(p.start_s, force_start_s)
    rec.base_n = base_n
    rec.to_n, rec.duration_s = p.to_n, p.duration_s
    rec.n = len(p.times_s)
    rec.times[:rec.n] = rec.t0 + np.asarray(p.times_s, dtype=float)
    rec.forces[:rec.n] = p.forces_n
    rec.amplitude_n, rec.omega = p.amplitude_n, 2.0 * math.pi * p.frequency_hz
    rec.feedforward = int(p.feedforward and rec.kind != CONSTANT)
    rec.inv_k = 1.0 / stiffness_n_per_m if stiffness_n_per_m > 0 else 0.0


@numba.njit(cache=True, inline="always")
def profile_value(p, t: float) -> tuple[float, float, float]:
    """(f_d [N], its rate [N/s], its second derivative [N/s^2]) of profile record p at time t."""
    f, df, ddf = p.base_n, 0.0, 0.0
    if t < p.t0:
        return f, df, ddf
    if p.kind == RAMP:
        tau = t - p.t0
        if tau < p.duration_s:
            df = (p.to_n - p.base_n) / p.duration_s
            f = p.base_n + df * tau
        else:
            f = p.to_n
    elif p.kind == STEPS:
        for i in range(p.n):
            if t >= p.times[i]:
                f = p.forces[i]
    elif p.kind == SINE:
        ph = p.omega * (t - p.t0)
        sn, cs = math.sin(ph), math.cos(ph)
        f = p.base_n + p.amplitude_n * sn
        df = p.amplitude_n * p.omega * cs
        ddf = -p.amplitude_n * p.omega * p.omega * sn
    return f, df, ddf


def start_time(p: ForceProfileParams, force_start_s: float) -> float:
    """t0: when the profile begins (module doc)."""
    return max(p.start_s, force_start_s)


def profile_values(p: ForceProfileParams, base_n: float, force_start_s: float, t: np.ndarray) -> np.ndarray:
    """f_d at times t (numpy; the same function as profile_value)."""
    t0 = start_time(p, force_start_s)
    f = np.full(t.shape, base_n, dtype=float)
    on = t >= t0
    tau = t - t0
    if p.kind == "ramp":
        ramp = base_n + (p.to_n - base_n) / p.duration_s * tau
        f = np.where(on, np.where(tau < p.duration_s, ramp, p.to_n), f)
    elif p.kind == "steps":
        for ti, fi in zip(p.times_s, p.forces_n):
            f = np.where(t >= t0 + ti, fi, f)
    elif p.kind == "sine":
        f = np.where(on, base_n + p.amplitude_n * np.sin(2.0 * math.pi * p.frequency_hz * tau), f)
    return f


NO_PULL = "a contact force cannot pull; a pull (< 0) needs adhesion laws on the tool's contact, layout.adhesion.tip_wafer"


def check(p: ForceProfileParams, written: set[str], base_n: float, mode: str, sample_period_s: float,
          origin, pull_allowed: bool = False) -> None:
    """One-line ScenarioErrors for [force.profile] (written: the keys the scenario gives). pull_allowed:
    the tool's contact has adhesion laws, so a negative desired force (a pull) is meaningful (module doc)."""
    def err(key: str, expected: str, got=dataclasses.MISSING):
        full = f"force.profile.{key}"
        raise ScenarioError(origin(full), full, expected, got)

    own = ("kind", "start_s", "settle_s", "feedforward") + KIND_KEYS[p.kind]
    for key in sorted(written):
        if key not in own:
            owner = next(k for k, keys in KIND_KEYS.items() if key in keys)
            err(key, f"a key of force.profile.kind = {p.kind!r} ({', '.join(own)}); {key} belongs to "
                     f"force.profile.kind = {owner!r}")
    if p.kind != "constant" and mode != "force":
        err("kind", f"\"constant\" unless control.mode = \"force\" (the profile is the force run's reference; "
                    f"control.mode is {mode!r})", p.kind)
    if p.kind == "ramp":
        if not p.duration_s > 0:
            err("duration_s", "a ramp duration > 0", p.duration_s)
        if p.to_n < 0 and not pull_allowed:
            err("to_n", f"a force >= 0 ({NO_PULL})", p.to_n)
    elif p.kind == "steps":
        if len(p.times_s) != len(p.forces_n):
            err("forces_n", f"one force per time in times_s ({len(p.times_s)} times), got {len(p.forces_n)} forces")
        if not p.times_s:
            err("times_s", "at least one time")
        if len(p.times_s) > MAX_STEPS:
            err("times_s", f"at most {MAX_STEPS} steps", len(p.times_s))
        for i, ti in enumerate(p.times_s):
            if ti < 0:
                err(f"times_s[{i}]", "a time >= 0 after start_s", ti)
            if i and not ti > p.times_s[i - 1]:
                err(f"times_s[{i}]", f"increasing times (> times_s[{i - 1}] = {p.times_s[i - 1]:g} s)", ti)
        for i, fi in enumerate(p.forces_n):
            if fi < 0 and not pull_allowed:
                err(f"forces_n[{i}]", f"a force >= 0 ({NO_PULL})", fi)
    elif p.kind == "sine":
        if not p.amplitude_n > 0:
            err("amplitude_n", "an amplitude > 0", p.amplitude_n)
        if p.amplitude_n > base_n:
            err("amplitude_n", f"an amplitude <= force.desired_n = {base_n:g} N (the force would go negative: a "
                               "contact force cannot pull)", p.amplitude_n)
        limit = 1.0 / (MIN_SAMPLES_PER_PERIOD * sample_period_s)
        if not 0 < p.frequency_hz <= limit:
            err("frequency_hz", f"a frequency in (0, {limit:g}] Hz (at least {MIN_SAMPLES_PER_PERIOD:g} control "
                                f"samples of {sample_period_s:g} s per period)", p.frequency_hz)
