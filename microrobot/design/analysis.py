"""Linearized, sampled-data stability of a force-controlled axis in contact.

`microrobot analyze` asks, before simulating: with these gains, this contact
stiffness, time step and sample period, does the in-contact loop settle?

The model is the loop as implemented, linearized about a resting contact:

- plant (the force-controlled axis: x on the bench, z on the robot with its
  moving mass from the model; gravity is constant and drops out), per physics
  step dt (MuJoCo's semi-implicit Euler):
      a = (K_f u - sigma0 z - (sigma1 + sigma2) v - k_r x - K x - B v) / m
      v+ = v + dt a,  x+ = x + dt v+,  z+ = z + dt v
  with presliding friction (zdot = v: the bristles taken unloaded, z = 0, at
  the contact; with loaded bristles - after a sliding approach, or carrying part
  of the weight on z - the true zdot is (1 -+ z/g) v and the friction damping
  differs: the verdicts of the shipped scenarios are checked against simulation),
  ripple slope k_r = d f_r/dx at the contact point, contact stiffness
  K and damping B (the calibrated MuJoCo contact; with a compliant gripper
  whose flexure is the sensor, the flexure in series with it, quasi-static:
  force_path), and the force sensor
  register f = K x + B v of the step just taken (its one-step latency; the
  flexure sensor reads K x, its deflection times its stiffness); the
  robot's site sensor also feels the mass below it, f = K x + B v + m_sub a;
- controller, every sample period T = N dt, exactly the sampled update of
  control/controller.py: backward-difference velocity, PI force law, estimator
  (exact ZOH discretization, estimates from the previous sample), observer
  (zhat+ = zhat + T (v - k e1), the exact update at v = 0) and sliding mode with
  the smooth switching term linearized to (rho/eps) s; the current is held
  for N steps.

The closed-loop map over one sample, M = P^N C, is built numerically from
these linear pieces; its eigenvalues are the poles (z-plane). The force
reference enters at the samples (state+ = M state + Bin (f_d, its rate, its
second derivative), f_d a deviation from force.desired_n): through the PI
law's error and, with force.profile.feedforward, through the force path's
compliance into x_d, xdot_d and xddot_d (control/force_profile.py); the
output is the contact force, the force path K x + B v. frequency_response is
c (zI - M)^-1 Bin at z = exp(j w T), the closed-loop gain and phase from
desired to contact force that the sine profile's metrics measure. One eigenvalue
is 1 up to rounding: the friction memory z - x, which no input moves (a
resting stage keeps whatever bristle deflection it has). It is reported but
not counted against stability. The loop is stable when every other pole has
|z| < 1. Equivalent continuous poles are s = ln(z)/T.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from microrobot.control.estimator import discretize
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the analysis reads a whole scenario (its layer sits above schema/scenario.py)
    from microrobot.schema.scenario import Scenario

# State of the sampled closed loop.
STATE = ("x", "v", "z", "f_sensor", "zhat", "integral", "y1", "y2", "y3", "x_prev", "u")
X, V, Z, FS, ZH, INT, Y1, Y2, Y3, XP, U = range(len(STATE))
N = len(STATE)
MEMORY_TOL = 1e-6  # |z - 1| below this is the friction-memory mode


@dataclasses.dataclass
class Analysis:
    sample_period_s: float
    poles_z: np.ndarray  # all eigenvalues of M, sorted by decreasing |z|
    memory_pole: complex | None  # the friction-memory eigenvalue (~1), excluded from the verdict
    stable: bool
    spectral_radius: float  # max |z| over the counted poles


INPUTS = ("f_d", "f_d_rate", "f_d_acc")  # the force reference (a deviation from force.desired_n) and its rates
FD, FD1, FD2 = range(N, N + len(INPUTS))


def _unit(i: int) -> np.ndarray:
    """Row vector over (state, inputs) with a 1 at i."""
    e = np.zeros(N + len(INPUTS))
    e[i] = 1.0
    return e


def closed_loop_map(s: Scenario, sample_period_s: float | None = None, plant_axis=None) -> np.ndarray:
    """M: the linearized closed loop over one controller sample (see module doc).

    plant_axis: (the force axis's moving mass [kg], the mass below the force sensor [kg]), from the
    built model when not given."""
    return _sampled_loop(s, sample_period_s, plant_axis)[0]


def _sampled_loop(s: Scenario, sample_period_s: float | None = None, plant_axis=None,
                  feedforward: bool | None = None):
    """(M, Bin, c): state[k+1] = M state[k] + Bin (f_d, f_d rate, f_d acceleration)[k] over one sample, and
    the contact force (the force path K x + B v) = c state. feedforward: the profile's feed-forward of the
    reference through the force path's stiffness (default: force.profile.feedforward)."""
    T = s.control.sample_period_s if sample_period_s is None else sample_period_s
    dt = s.dt_s
    steps = int(round(T / dt))
    m, sensor_mass = plant_axis if plant_axis is not None else _force_axis_plant(s)
    axis = s.force_axis
    st = s.layout.axes[axis]
    scale = s.uncertainty.scale
    K_f = st.motor.K_f
    nominal = st.friction
    plant = st.friction.scaled(scale)
    rp = st.ripple
    on = 1.0 if rp.enabled else 0.0
    # The contact point: the force axis at the clearance, towards the wafer.
    x0 = s.layout.pressing_direction(axis) * s.layout.tool.clearance_m
    slope = on * rp.omega * (rp.A_r1 * math.cos(rp.omega * x0) - rp.A_r2 * math.sin(rp.omega * x0))
    k_r_plant, k_r_nominal = scale * slope, slope
    K, B = s.layout.force_path()
    if s.layout.force_path_is_flexure():
        sensor_mass = 0.0  # the flexure's deflection reads the force below it, not the mass above
    g = s.control.gains_of(axis)
    lam, phi, eps, eta = g.lambda_, g.phi, g.eps, g.eta
    bound = 1.0 + s.control.parameter_bound
    rho = eta * (bound * nominal.F_s + 2 * bound * on * abs(rp.A_r1) + 2 * bound * on * abs(rp.A_r2)) / m
    ff = 1.0 if s.control.estimator.feedforward else 0.0
    ref_ff = (s.force.profile.feedforward if feedforward is None else feedforward) / K
    Ad, Bd = discretize(s.control.estimator, T)

    # Controller sample: every row expresses a new value as a linear function of the old state and the
    # reference at the sample (the force reference's constant part drops out of the linearization).
    C = np.eye(N, N + len(INPUTS))
    v_m = (_unit(X) - _unit(XP)) / T
    f_m = _unit(FS)
    ft = _unit(FD) - f_m
    integral = _unit(INT) + T * ft
    x_pi = (g.K_p * ft + g.K_i * integral) / (phi * lam)
    y = np.array([_unit(Y1), _unit(Y2), _unit(Y3)])
    # The profile's feed-forward through the compliance adds to the servo's reference, not the estimator's.
    x_d = x_pi + ref_ff * _unit(FD)
    xd_dot, xd_ddot = ff * _unit(Y2) + ref_ff * _unit(FD1), ff * _unit(Y3) + ref_ff * _unit(FD2)
    e1 = _unit(X) - x_d
    lag = 0.5 * T if s.control.tuning_of(axis) == "auto" else 0.0  # sliding_mode.py velocity_lag_s
    e2 = v_m - xd_dot + lag * xd_ddot
    drive = v_m - g.k * e1
    f_hat = (nominal.sigma_0 * _unit(ZH) + nominal.sigma_1 * drive + nominal.sigma_2 * v_m
             + k_r_nominal * _unit(X))
    sl = e2 + lam * e1
    u = (m / K_f) * (f_hat / m + xd_ddot - lam * e2 - phi * sl - (rho / eps) * sl)
    C[ZH] = _unit(ZH) + T * drive
    C[INT] = integral
    C[Y1:Y3 + 1] = Ad @ y + np.outer(Bd, x_pi)
    C[XP] = _unit(X)
    C[U] = u

    # One physics step with the current held.
    P = np.eye(N)
    acc = ((K_f * _unit(U) - plant.sigma_0 * _unit(Z) - (plant.sigma_1 + plant.sigma_2) * _unit(V)
            - k_r_plant * _unit(X) - K * _unit(X) - B * _unit(V)) / m)[:N]
    P[V] = _unit(V)[:N] + dt * acc
    P[X] = _unit(X)[:N] + dt * P[V]
    P[Z] = (_unit(Z) + dt * _unit(V))[:N]
    # The sensor register: force of the step just taken. The robot's site sensor also feels
    # the inertia of the mass below it (f_c + m_sub*a along the pressing direction); a flexure
    # sensor reads its deflection times its stiffness, not its damping force (which the contact
    # force, the output, includes).
    B_sensor = 0.0 if s.layout.force_path_is_flexure() else B
    P[FS] = (K * _unit(X) + B_sensor * _unit(V))[:N] + sensor_mass * acc
    full = np.linalg.matrix_power(P, steps) @ C
    out = (K * _unit(X) + B * _unit(V))[:N]
    return full[:, :N], full[:, N:], out


def frequency_response(s: Scenario, f_hz: float, sample_period_s: float | None = None, plant_axis=None,
                       feedforward: bool | None = None) -> tuple[float, float]:
    """(gain, phase [rad]) of the linearized sampled loop from the desired force to the contact force
    (the force path K x + B v) at f_hz: H = c (zI - M)^-1 Bin(w), z = exp(j w T), the reference sampled
    at the control samples with its rate and acceleration j w, -w^2 (the feed-forward's). Phase
    negative: the contact force lags. The friction-memory pole at z = 1 is uncontrollable from the
    reference (no input moves z - x), so it does not appear in H for f_hz > 0."""
    T = s.control.sample_period_s if sample_period_s is None else sample_period_s
    M, Bin, c = _sampled_loop(s, T, plant_axis, feedforward)
    w = 2.0 * math.pi * f_hz
    z = np.exp(1j * w * T)
    b = Bin @ np.array([1.0, 1j * w, -w * w])
    H = complex(c @ np.linalg.solve(z * np.eye(N) - M, b))
    return abs(H), math.atan2(H.imag, H.real)


def reference_response(s: Scenario, u: np.ndarray, plant_axis=None, feedforward: bool | None = None) -> np.ndarray:
    """The linear loop's contact force (a deviation from the resting contact [N]) at successive control
    samples k = 0, 1, ..., starting at rest, for the reference u[k] = (f_d - force.desired_n, its rate,
    its second derivative) at those samples (u: shape (n, 3)): y[k] = c state[k], state[k+1] = M state[k]
    + Bin u[k]."""
    M, Bin, c = _sampled_loop(s, None, plant_axis, feedforward)
    x = np.zeros(N)
    y = np.empty(len(u))
    for k in range(len(u)):
        y[k] = c @ x
        x = M @ x + Bin @ u[k]
    return y


def bandwidth_hz(s: Scenario, plant_axis=None, f_max_hz: float | None = None) -> float | None:
    """The lowest frequency [Hz] at which the closed-loop gain from desired to contact force falls below
    1/sqrt(2) (-3 dB), on a log grid refined by bisection; None if it stays above up to f_max_hz
    (default: a tenth of the sample rate)."""
    T = s.control.sample_period_s
    plant = plant_axis if plant_axis is not None else _force_axis_plant(s)
    f_max = f_max_hz or 0.1 / T
    grid = np.geomspace(1e-2, f_max, 200)
    below = [f for f in grid if frequency_response(s, f, plant_axis=plant)[0] < 1.0 / math.sqrt(2.0)]
    if not below:
        return None
    hi = below[0]
    i = int(np.searchsorted(grid, hi))
    lo = grid[i - 1] if i > 0 else 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if frequency_response(s, mid, plant_axis=plant)[0] < 1.0 / math.sqrt(2.0):
            hi = mid
        else:
            lo = mid
    return hi


def _force_axis_plant(s: Scenario):
    """(The force-controlled axis's moving mass as the controller sees it, the mass its force sensor
    carries: none for the bench's spring sensor)."""
    from microrobot.plant.model import build

    built = build(s.layout, s.dt_s)
    return built.axis(s.force_axis).moving_mass, built.force_sensor_mass_kg


def analyze(s: Scenario, sample_period_s: float | None = None, plant_axis=None) -> Analysis:
    T = s.control.sample_period_s if sample_period_s is None else sample_period_s
    poles = np.linalg.eigvals(closed_loop_map(s, T, plant_axis))
    poles = poles[np.argsort(-np.abs(poles))]
    memory = None
    near_one = np.abs(poles - 1.0)
    if near_one.min() < MEMORY_TOL:
        memory = poles[int(np.argmin(near_one))]
    counted = [p for i, p in enumerate(poles) if memory is None or i != int(np.argmin(near_one))]
    radius = float(max(abs(p) for p in counted))
    # Sort the counted poles slowest-decaying first, the memory pole kept aside.
    poles = np.array(sorted(counted, key=lambda p: -abs(p)) + ([memory] if memory is not None else []))
    return Analysis(sample_period_s=T, poles_z=poles, memory_pole=memory, stable=radius < 1.0,
                    spectral_radius=radius)


def largest_stable_sample_period(s: Scenario, max_period_s: float = 2e-3, plant_axis=None) -> float | None:
    """The largest T = N*dt <= max_period_s such that every sample period dt..T is stable
    (None if T = dt is not). Scans N = 1, 2, ... (geometrically beyond 64)."""
    best = None
    steps_max = max(1, int(round(max_period_s / s.dt_s)))
    plant = plant_axis if plant_axis is not None else _force_axis_plant(s)
    n = 1
    while n <= steps_max:
        if not analyze(s, n * s.dt_s, plant).stable:
            break
        best = n * s.dt_s
        n = n + 1 if n < 64 else int(n * 1.05) + 1
    return best


def summary(s: Scenario, max_period_s: float = 2e-3, frequencies_hz=(), plant_axis=None) -> dict:
    """Every number `report` prints, as one JSON-ready dict (`microrobot analyze --json`):
    stable, spectral_radius, max_stable_period_s (None: unstable at T = dt), sample_period_s, dt_s,
    force_path_stiffness_n_per_m, force_path ("flexure" or "contact"), force_loop_gain, estimator_tau_s,
    estimator_feedforward, gains (the force axis's, by scenario key), poles (counted ones, slowest-decaying
    first: z_abs, z_re, z_im, s_re, s_im [rad/s], zeta), memory_pole (its z, or None); with frequencies:
    reference_feedforward (force.profile.feedforward), frequency_hz, closed_loop_gain and
    closed_loop_phase_rad (lists aligned with frequency_hz, one entry per --frequency, in the order
    given) and bandwidth_hz (the -3 dB frequency, None if above a tenth of the sample rate)."""
    from microrobot.schema.params import toml_key

    plant = plant_axis if plant_axis is not None else _force_axis_plant(s)
    a = analyze(s, plant_axis=plant)
    g = s.control.gains_of(s.force_axis)
    K, _ = s.layout.force_path()
    poles = []
    for z in (p for p in a.poles_z if a.memory_pole is None or p != a.memory_pole):
        sp = np.log(complex(z)) / a.sample_period_s if z != 0 else complex(-np.inf)
        wn = abs(sp)
        zeta = -sp.real / wn if np.isfinite(wn) and wn > 0 else float("nan")
        poles.append({"z_abs": float(abs(z)), "z_re": float(complex(z).real), "z_im": float(complex(z).imag),
                      "s_re": _finite(sp.real), "s_im": _finite(sp.imag), "zeta": _finite(zeta)})
    out = {
        "scenario": s.name, "stable": bool(a.stable), "spectral_radius": float(a.spectral_radius),
        "max_stable_period_s": largest_stable_sample_period(s, max_period_s, plant),
        "max_period_searched_s": max_period_s, "sample_period_s": a.sample_period_s, "dt_s": s.dt_s,
        "force_path": "flexure" if s.layout.force_path_is_flexure() else "contact", "force_path_stiffness_n_per_m": K,
        "force_loop_gain": g.K_p * K / (g.phi * g.lambda_), "estimator_tau_s": s.control.estimator.tau,
        "estimator_feedforward": bool(s.control.estimator.feedforward),
        "gains": {toml_key(f): getattr(g, f.name) for f in dataclasses.fields(g)},
        "poles": poles,
        "memory_pole": None if a.memory_pole is None else float(complex(a.memory_pole).real),
    }
    if frequencies_hz:
        resp = [frequency_response(s, f, plant_axis=plant) for f in frequencies_hz]
        out.update({"reference_feedforward": bool(s.force.profile.feedforward),
                    "frequency_hz": [float(f) for f in frequencies_hz],
                    "closed_loop_gain": [r[0] for r in resp], "closed_loop_phase_rad": [r[1] for r in resp],
                    "bandwidth_hz": bandwidth_hz(s, plant)})
    return out


def _finite(x: float) -> float | None:
    """x, or None where JSON has no number (an infinite s of a pole at z = 0)."""
    return float(x) if math.isfinite(x) else None


def frequency_lines(d: dict) -> list[str]:
    """The text report's lines of the closed-loop frequency response (summary with frequencies)."""
    ff = "on" if d["reference_feedforward"] else "off"
    lines = [f"  closed-loop force response, desired -> contact force (feed-forward of the reference "
             f"through the force path: {ff}):"]
    for f, gain, phase in zip(d["frequency_hz"], d["closed_loop_gain"], d["closed_loop_phase_rad"]):
        lines.append(f"    f = {f:g} Hz: gain {gain:.6f}, phase {phase:+.6f} rad")
    bw = d["bandwidth_hz"]
    lines.append(f"  closed-loop bandwidth (-3 dB): {bw:.4g} Hz" if bw is not None else
                 f"  closed-loop bandwidth (-3 dB): above {0.1 / d['sample_period_s']:g} Hz (a tenth of the "
                 "sample rate)")
    return lines


def report(s: Scenario, max_period_s: float = 2e-3, frequencies_hz=()) -> str:
    """Human-readable analysis: poles, verdict, and the largest stable sample period; with frequencies,
    the closed-loop gain and phase from desired to contact force at each and the bandwidth."""
    plant = _force_axis_plant(s)
    a = analyze(s, plant_axis=plant)
    g = s.control.gains_of(s.force_axis)
    K, _ = s.layout.force_path()
    what = "flexure in series with the contact" if s.layout.force_path_is_flexure() else "contact stiffness"
    lines = [
        f"scenario {s.name}: in-contact force loop, linearized (see microrobot/design/analysis.py)",
        f"  dt = {s.dt_s:g} s, sample period = {a.sample_period_s:g} s, {what} = {K:.4g} N/m",
        f"  force loop gain K_p*K/(phi*lambda) = {g.K_p * K / (g.phi * g.lambda_):.4g}",
        f"  estimator tau = {s.control.estimator.tau:g} s, feedforward = {str(s.control.estimator.feedforward).lower()}",
        "  poles (z-plane |z|, and s = ln(z)/T: rad/s, damping ratio), slowest-decaying first:",
    ]
    counted = [p for p in a.poles_z if a.memory_pole is None or p != a.memory_pole]
    for z in counted:
        sp = np.log(complex(z)) / a.sample_period_s if z != 0 else complex(-np.inf)
        wn = abs(sp)
        zeta = -sp.real / wn if np.isfinite(wn) and wn > 0 else float("nan")
        mark = "  UNSTABLE" if abs(z) >= 1.0 else ""
        lines.append(f"    |z| = {abs(z):.9f}   s = {sp.real:12.5g} {sp.imag:+12.5g}j   zeta = {zeta:7.4f}{mark}")
    if a.memory_pole is not None:
        lines.append(f"    (friction memory z - x: z = {a.memory_pole.real:.12f}, not counted)")
    lines.append(f"  verdict: {'STABLE' if a.stable else 'UNSTABLE'} (spectral radius {a.spectral_radius:.9f})")
    largest = largest_stable_sample_period(s, max_period_s, plant)
    if largest is None:
        lines.append(f"  largest stable sample period: none (unstable already at T = dt = {s.dt_s:g} s)")
    else:
        at_limit = " (the search limit)" if largest >= max_period_s * 0.999 else ""
        lines.append(f"  largest stable sample period: {largest:.4g} s{at_limit}")
    if frequencies_hz:
        lines += frequency_lines(summary(s, max_period_s, frequencies_hz, plant))
    return "\n".join(lines + adhesion_lines(s))


def adhesion_lines(s: Scenario) -> list[str]:
    """The adhesion laws (layout.adhesion; physics/adhesion.py) as a negative stiffness -dF/dd in parallel with
    each pair's force path: in contact (gap <= D0) it is 0, so the in-contact loop above holds as it is; on the
    approach the path's stiffness minus it vanishes at the snap-in gap, below which no controller holds the
    tip (the jump takes place inside the path, faster than the stage moves)."""
    from microrobot.physics import adhesion

    pairs = s.layout.adhesion.pairs()
    if not pairs:
        return []
    from microrobot.plant.model import build

    model = build(s.layout, s.dt_s).model
    lines = ["  adhesion (layout.adhesion), its gradient -dF/dd as a negative stiffness in parallel with the force path:"]
    for name, p in pairs.items():
        k = p.path_stiffness_n_per_m or adhesion.pair_stiffness(name, s.layout)
        rec = adhesion.pair_record(name, p, s.layout.adhesion, model, [], s.layout.tool.tip_radius_m, -1, -1, k)
        n = 1.0 if rec.mode == adhesion.SPHERE else float(adhesion.grid_side(s.layout.parts.size_m,
                                                                            p.asperity_density_per_m2) ** 2)
        gap, why = adhesion.snap_in(rec, k, n)
        top = adhesion.approach_gradient(rec.cutoff_m * (1 + 1e-9), rec, n)
        if gap is None:
            lines.append(f"    {name}: path {k:.4g} N/m stiffer than the largest gradient ({top:.4g} N/m at D0): "
                         "the approach is stable down to contact")
        else:
            lines.append(f"    {name}: path {k:.4g} N/m; the approach turns unstable at a gap of {gap:.4g} m ({why}; "
                         f"gradient {top:.4g} N/m at D0 = {rec.cutoff_m:g} m): it snaps in; at the operating "
                         "point, in contact, the gradient is 0 N/m (the in-contact loop above is unchanged)")
    return lines
