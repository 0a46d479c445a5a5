"""Automatic gains (`control.tuning = "auto"`): every servo and the force law from what the model says.

A gain the scenario leaves to the tuner (schema/scenario.py marks it NaN) is computed here from the
compiled model (each axis's nominal moved mass or inertia and static load: plant/model.py), the
stage's friction, ripple and motor, the servo period T, the force path's stiffness (the stiff contact,
or the compliant flexure in series with it: design/analysis.py force_path) and one target,
`control.bandwidth_hz`. A gain the scenario gives keeps its value.

Motion (every axis, in its own units). The sliding-mode law cancels the nominal mass, so inside the
boundary layer the error obeys  s' = -(phi + rho/eps) s,  e1' = -lambda e1 + s  whatever the mass:

  lambda = phi = w_m = 2 pi bandwidth_hz    two poles at -w_m (no overshoot, the paper's lambda ~ 2 pi 50 Hz);
  eps   = rho / (SWITCH_SHARE * phi)        the switching term, linearized rho/eps, is a tenth of the
                                            linear gain: the analysis's linearization holds, chattering none;
  eta   = 1.4                               the paper's (the bound |e1| <= eps/(lambda sqrt(eta^2 - 1)));
  k     = OBSERVER_SHARE * m w_m^3/sigma_0  the observer's zhat' = v - k e1 is an integral action of gain
                                            sigma_0 k/m; s^3 + 2 w s^2 + w^2 s + sigma_0 k/m is stable
                                            below 2 w^3 (Routh): 1/20 of w^3 puts its pole near -w/20.
  The sampled loop needs w_m T small: above w_m T = MAX_SERVO_WT the zero-order hold's delay (w T/2
  rad of phase) eats the margin, and auto stops with the bandwidth the period supports.
  Stages that move along one another (a fine Z on a coarse Z) are coupled by the joint-space inertia
  M_ij; under auto each servo feeds the other stages' reference accelerations forward through it
  (control/sliding_mode.py coupled_*), so the coarse stage's acceleration does not drag the fine one.

Force (the force axis). With the servo stiffness k_s = m phi lambda in series with the force path K,
the axis turns x_d into force through K_eff = K k_s/(K + k_s); the PI law x_d = (K_p ft + K_i
int ft)/(phi lambda) then closes a loop of bandwidth w_f = K_eff K_i/(phi lambda) with the feed-through
K_eff K_p/(phi lambda) (the first of FORCE_P_SHARES that meets the margins: the proportional term damps
the loop on a soft path and excites the contact resonance on a light stage). w_f is searched from FORCE_START_RATIO * w_m (on a compliant
tool at most K_eff/sqrt(K_c m_tip): the approach's impact, below) downwards (a
factor FORCE_STEP each try) for the largest at which the linearized sampled loop (design/analysis.py)
is stable with a gain margin of GAIN_MARGIN (stable with both force gains doubled: the contact twice
as stiff as modelled, or the sensor's gain off by 2, still settles) and every pole damped by at least
MIN_DAMPING (the in-contact force rings at most ~40 %). The fastest such w_f also gives the fastest
approach (x_d advances at K_i f_d/(phi lambda) = w_f f_d/K_eff before contact).

Where no gains meet the targets (a current limit below the stage's weight, a period too long for the
servo bandwidth or for any force loop on this path) `tuned` raises TuningError, one line naming the
axis and the reason, before anything runs.
"""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from microrobot.control.registry import AUTO_GAINS  # the gains auto chooses: each controller kind declares its own
from microrobot.schema.params import ScenarioError

if TYPE_CHECKING:
    from microrobot.schema.scenario import Scenario

MAX_SERVO_WT = 0.35  # w_m*T at most
SWITCH_SHARE = 0.1  # (rho/eps)/phi
ETA = 1.4
OBSERVER_SHARE = 0.2  # sigma_0*k/m in units of w_m^3
FORCE_P_SHARES = (0.25, 0.1, 0.03, 0.0)  # K_eff*K_p/(phi*lambda), tried in this order at each w_f
FORCE_START_RATIO = 4.0  # the first w_f tried, in units of w_m
FORCE_STEP = 0.8
FORCE_MIN_RATIO = 1e-4  # give up below w_f = 1e-4 w_m
GAIN_MARGIN = 2.0
IMPACT_SHARE = 1.0  # the approach's impact peak on a compliant tool, in units of f_d
MIN_DAMPING = 0.3


class TuningError(ScenarioError):
    """No gains meet the tuning targets (one line: the axis and why)."""


@dataclasses.dataclass(frozen=True)
class TunedGains:
    """What `tuned` chose, for the reports of `microrobot analyze` and `model`."""

    sources: dict  # axis -> {gain field: "auto" | "scenario"}
    force_bandwidth_rad_s: float | None  # w_f of the force loop (None: no force axis tuned)
    servo_bandwidth_rad_s: dict  # axis -> w_m


def needs_tuning(s: Scenario) -> bool:
    """Some gain is left to the tuner (NaN)."""
    return any(math.isnan(getattr(s.control.gains_of(a), f)) for a in s.layout.axes for f in AUTO_GAINS)


def servo_gains(mass: float, friction, ripple, bound: float, omega: float) -> dict[str, float]:
    """phi, lambda, eps, eta, k of one axis for servo bandwidth omega [rad/s] (module doc)."""
    from microrobot.control.sliding_mode import switching_bounds

    delta0, _ = switching_bounds(friction, ripple.record(), mass, bound)
    rho = ETA * delta0
    return {"phi": omega, "lambda_": omega, "eps": max(rho / (SWITCH_SHARE * omega), 1e-12), "eta": ETA,
            "k": OBSERVER_SHARE * mass * omega ** 3 / friction.sigma_0 if friction.sigma_0 > 0 else 0.0}


def _with_gains(s: Scenario, gains: dict[str, dict[str, float]]) -> Scenario:
    from microrobot.control.config import AxisControlParams

    axes = dict(s.control.axes)
    for axis, g in gains.items():
        current = s.control.gains_of(axis)
        tuning = axes[axis].tuning if axis in axes else ""
        axes[axis] = AxisControlParams(gains=dataclasses.replace(current, **g), tuning=tuning)
    return dataclasses.replace(s, control=dataclasses.replace(s.control, axes=axes))


def _margins_ok(s: Scenario, plant) -> bool:
    from microrobot.design.analysis import analyze

    a = analyze(s, plant_axis=plant)
    if not a.stable:
        return False
    T = a.sample_period_s
    for z in a.poles_z:
        if a.memory_pole is not None and z == a.memory_pole:
            continue
        if abs(z) < 1e-12:
            continue
        sp = np.log(complex(z)) / T
        if abs(sp) > 0 and -sp.real / abs(sp) < MIN_DAMPING - 1e-12:
            return False
    axis = s.force_axis
    g = s.control.gains_of(axis)
    doubled = _with_gains(s, {axis: {"K_p": g.K_p * GAIN_MARGIN, "K_i": g.K_i * GAIN_MARGIN}})
    return analyze(doubled, plant_axis=plant).stable


def _tuning_key(s: Scenario, axis: str) -> str:
    """The key that asked for auto on this axis (for an error message)."""
    return f"control.axes.{axis}.tuning" if axis in s.control.axes and s.control.axes[axis].tuning else \
        "control.tuning"


def _force_candidate(s: Scenario, axis: str, auto: set[str], scale: float, w_f: float, plant) -> Scenario | None:
    """The scenario with force gains for bandwidth w_f and the first proportional share that meets the
    margins (None: none does at this w_f)."""
    for share in FORCE_P_SHARES:
        trial = {"K_p": share * scale, "K_i": w_f * scale}
        candidate = _with_gains(s, {axis: {f: trial[f] for f in auto}})
        if _margins_ok(candidate, plant):
            return candidate
    return None


def tuned(s: Scenario, built) -> tuple[Scenario, TunedGains]:
    """The scenario with every NaN gain chosen (module doc), and where each gain came from."""
    sources, omegas, fill = {}, {}, {}
    T = s.control.sample_period_s
    omega = 2 * math.pi * s.control.bandwidth_hz
    for info in built.axes:
        name = info.name
        g = s.control.gains_of(name)
        auto = {f for f in AUTO_GAINS if math.isnan(getattr(g, f))}
        sources[name] = {f: ("auto" if f in auto else "scenario") for f in AUTO_GAINS}
        if not auto:
            continue
        key = _tuning_key(s, name)
        st = s.layout.axes[name]
        held = st.motor.K_f * st.motor.current_limit_a
        if abs(info.load) >= held:
            raise TuningError(s.name, key, f"a stage that can hold its load: axis {name}'s motor gives at most "
                              f"{held:.4g} {info.kind.force_unit} (K_f*current_limit_a) against a static load of "
                              f"{abs(info.load):.4g} {info.kind.force_unit}")
        if omega * T > MAX_SERVO_WT:
            raise TuningError(s.name, key, f"a servo bandwidth the sample period supports: axis {name} at "
                              f"control.bandwidth_hz = {s.control.bandwidth_hz:g} Hz and sample_period_s = {T:g} s "
                              f"has w*T = {omega * T:.3g} > {MAX_SERVO_WT} (at most "
                              f"{MAX_SERVO_WT / (2 * math.pi * T):.4g} Hz at this period)")
        servo = servo_gains(info.moving_mass, st.friction, st.ripple, s.control.parameter_bound, omega)
        fill[name] = {f: v for f, v in servo.items() if f in auto}
        omegas[name] = omega
        # The force law's gains of a non-force axis are never used.
        fill[name].update({f: 0.0 for f in ("K_p", "K_i") if f in auto})
    s = _with_gains(s, fill)
    axis = s.force_axis
    w_f = None
    if axis is not None and "auto" in (sources[axis]["K_p"], sources[axis]["K_i"]):
        info = built.axis(axis)
        g = s.control.gains_of(axis)
        K, _ = s.layout.force_path()
        k_servo = info.moving_mass * g.phi * g.lambda_
        K_eff = K * k_servo / (K + k_servo)
        scale = g.phi * g.lambda_ / K_eff
        plant = (info.moving_mass, 0.0 if s.layout.force_path_is_flexure() else built.force_sensor_mass_kg)
        w_m = g.lambda_
        w_f = FORCE_START_RATIO * w_m
        if s.layout.force_path_is_flexure():
            # Before contact x_d advances at w_f*f_d/K_eff; the tip's mass beyond the flexure m_t then meets
            # the stiff contact K_c at that speed and peaks at v*sqrt(K_c*m_t) before any loop can act.
            # Keeping that peak below f_d bounds w_f by K_eff/sqrt(K_c*m_t), whatever f_d.
            m_tip = float(built.model.body_subtreemass[built.tool.tip_body])
            K_c = s.layout.contact.stiffness_n_per_m
            w_f = min(w_f, IMPACT_SHARE * K_eff / math.sqrt(K_c * m_tip))
        auto = {f for f in ("K_p", "K_i") if sources[axis][f] == "auto"}
        found = None
        while found is None and w_f >= FORCE_MIN_RATIO * w_m:
            found = _force_candidate(s, axis, auto, scale, w_f, plant)
            if found is None:
                w_f *= FORCE_STEP
        if found is None:
            raise TuningError(s.name, _tuning_key(s, axis), f"a force loop the sample period can hold: on axis "
                              f"{axis} with the force path {K:.4g} N/m at sample_period_s = {T:g} s no force gains "
                              f"down to {FORCE_MIN_RATIO * w_m:.3g} rad/s are stable with gain margin "
                              f"{GAIN_MARGIN:g} and damping >= {MIN_DAMPING:g} (microrobot analyze shows the poles)")
        s = found
    return s, TunedGains(sources=sources, force_bandwidth_rad_s=w_f, servo_bandwidth_rad_s=omegas)


def resolve(s: Scenario, built=None) -> tuple[Scenario, TunedGains | None]:
    """`tuned` if the scenario leaves gains to the tuner (building the model if not given), else (s, None)."""
    if not needs_tuning(s):
        return s, None
    if built is None:
        from microrobot.plant.model import build

        built = build(s.layout, s.dt_s)
    return tuned(s, built)


def source_of(report: TunedGains | None, axis: str, key: str) -> str:
    """Where axis's gains came from: "auto", the scenario's table `key`, or "auto except NAMES (key)"."""
    src = report.sources.get(axis, {}) if report is not None else {}
    autos = [f for f in AUTO_GAINS if src.get(f) == "auto"]
    if not autos:
        return key
    if len(autos) == len(AUTO_GAINS):
        return "auto"
    return "auto except " + ", ".join(f.rstrip("_") for f in AUTO_GAINS if f not in autos) + f" ({key})"


def bandwidth_line(report: TunedGains | None) -> str | None:
    """The tuned force loop's bandwidth and margins, one line (None: no force loop was tuned)."""
    if report is None or report.force_bandwidth_rad_s is None:
        return None
    w = report.force_bandwidth_rad_s
    return (f"auto force loop: w_f = {w:.4g} rad/s ({w / (2 * math.pi):.4g} Hz), stable with the force gains "
            f"x{GAIN_MARGIN:g}, every pole damped >= {MIN_DAMPING:g} (design/tuning.py)")
