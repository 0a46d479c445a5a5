"""Admittance control: the axis's position reference yields to the measured force of its direction
through a virtual mass-spring-damper, then the sliding-mode servo tracks it (mode "admittance").

    M x_a'' + B x_a' + K x_a = f_ext,    x_d = x_ref(t) + x_a  (v_d, a_d likewise)

x_ref is the axis's motion reference (its ReferenceRecord, as in motion mode),
so a trajectory and the admittance compose: the axis follows its moves and
gives way to what pushes the tool. f_ext is the tool force sensor's measured
force vector (ForceSensorRecord.vector: the force on the tool from what it
touches, world frame) along the stage's direction, signed so that the tool
yields away from what pushes it: f_ext = +u . F for a stage of the tool chain
moving the tool along +u, f_ext = -u . F for a stage of the work chain (it
moves the wafer: the tool, relative to the wafer, moves along -u). The unit
vector times that sign is computed once, when the record is filled (`fill`);
a rotary stage or the gripper has no force of its direction (f_ext = 0: it
tracks its reference). The steady offset under a constant force is F/K.

Discretization: f_ext is sampled and held over the control sample period T
(zero-order hold, as the servo holds its current), and the linear system
q' = A q + b f, q = (x_a, v_a), A = [[0, 1], [-K/M, -B/M]], b = (0, 1/M), is
advanced exactly over T: q[k+1] = Ad q[k] + Bd f[k], Ad = e^{AT},
Bd = int_0^T e^{As} ds b (computed once per axis, `discretize`). Exact, it is
stable whenever the continuous system is: for every M > 0, B >= 0, K > 0 and
every T, |eig(Ad)| = e^{Re(lambda) T} <= 1 (= 1 only for B = 0: the undamped
oscillation, bounded). At sample k the servo gets the state at t_k,
x_a[k], v_a[k], and a_a[k] = (f[k] - B v_a[k] - K x_a[k]) / M (the
acceleration with the held force); the state is then advanced, so f[k] first
moves x_a at the next sample (the sensor's one-sample latency aside).
Entering the mode resets x_a = v_a = 0 (on_enter), so x_d starts at x_ref.
Leaving it, x_d jumps back to x_ref: a task that wants the axis to stay where
the admittance took it sets its reference (set_hold) there first.

Default gains, for a lateral stage that must let a 200 um pin slide into a 30 um
chamfer under ~50-100 uN of axial force, which the chamfer turns into ~30-60 uN
of lateral force (tan(gamma - atan mu) ~ 0.54 at 45 deg and mu = 0.3) for
offsets up to 30 um:
  K = 0.5 N/m: the spring's pull at the largest offset, K * 30 um = 15 uN, is half
    the smallest lateral push, so the pin slides the full offset (the offset
    F/K = 60-120 um it would reach is twice the chamfer's); once in the hole the
    spring presses it on the wall with <= 15 uN (<= 4.5 uN of friction at
    mu = 0.3 against a 50-100 uN insertion force);
  M = 0.125 kg, B = 0.5 N*s/m: critically damped (B = 2 sqrt(K M), zeta = 1) at
    omega_n = sqrt(K/M) = 2 rad/s; under 30-60 uN the virtual system's speed
    peaks at (F/K) omega_n / e = 44-88 um/s, and it covers 30 um in 0.5-0.85 s;
    no overshoot, so the pin does not swing past the hole.
Against a stiff contact of stiffness k_env in its direction the sample delay
(~1.5-2 T: the hold and the sensor's latency) acts as a negative damping of
~k_env * 2T, so B should exceed it: 0.5 N*s/m covers k_env up to ~2.5 kN/m at
T = 1e-4 s, far above the compliant gripper's 50-100 N/m flexures; a rigid tool
pressed on a stiff wall laterally needs more damping (or a softer tool).
Units are the axis's: kg, N*s/m, N/m on a linear stage (kg*m^2, N*m*s/rad,
N*m/rad on a rotary one, where f_ext is 0).
"""
from __future__ import annotations

import dataclasses

import numba
import numpy as np

from microrobot.control.estimator import expm
from microrobot.control.kind import AxisSetup, ControllerKind
from microrobot.control.trajectory import reference
from microrobot.schema.params import param
from microrobot.schema.records import array_field


@dataclasses.dataclass(frozen=True)
class AdmittanceGains:
    """The virtual mass-spring-damper of admittance control (module doc: why these defaults)."""

    admittance_mass_kg: float = param(0.125, "kg (kg*m^2)", "admittance control (a mode tasks set per "
                                      "axis): virtual mass M of M x_a'' + B x_a' + K x_a = f_ext, x_d = x_ref + x_a; "
                                      "the defaults let a lateral stage guide a pin into a chamfer "
                                      "(control/admittance.py)", "positive")
    admittance_damping_ns_per_m: float = param(0.5, "N*s/m (N*m*s/rad)", "admittance control: virtual damping B "
                                               "(0.5 with the default M, K: critically damped)", "nonnegative")
    admittance_stiffness_n_per_m: float = param(0.5, "N/m (N*m/rad)", "admittance control: virtual stiffness K "
                                                "(a constant force F offsets the axis by F/K)", "positive")


@dataclasses.dataclass
class AdmittanceRecord:
    """The virtual mass-spring-damper of one axis (kernel record)."""

    sensor: int = 0  # index of the force sensor whose vector it reads
    u: np.ndarray = array_field((3,), "f_ext = u . vector: the stage's direction times its chain's sign")
    mass: float = 0.0  # M [kg or kg*m^2]
    damping: float = 0.0  # B [N*s/m]
    stiffness: float = 0.0  # K [N/m]
    Ad: np.ndarray = array_field((2, 2), "q[k+1] = Ad q[k] + Bd f[k], q = (x_a, v_a)")
    Bd: np.ndarray = array_field((2,))
    x: float = 0.0  # x_a [m or rad]
    v: float = 0.0  # v_a
    f_ext: float = 0.0  # the force read at the latest sample [N]


def discretize(mass: float, damping: float, stiffness: float, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold (Ad, Bd) of M x'' + B x' + K x = f over one sample period (module doc).

    Computed in the scaled state w = (omega x, v), omega = sqrt(K/M), with the input f/(M omega),
    whose matrix has entries omega*T and B/M*T only, so the exponential stays accurate however
    stiff or soft the virtual system is against T. Raises ValueError if the result is not finite.
    """
    omega = float(np.sqrt(stiffness / mass))
    aug = np.zeros((3, 3))
    aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2] = omega, -omega, -damping / mass, omega
    E = expm(aug * period_s)
    D, D_inv = np.diag([omega, 1.0]), np.diag([1.0 / omega, 1.0])
    Ad = D_inv @ E[:2, :2] @ D
    Bd = D_inv @ E[:2, 2] / (mass * omega)
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise ValueError(f"admittance discretization not finite for M = {mass:g}, B = {damping:g}, K = {stiffness:g}, "
                         f"T = {period_s:g} s")
    return Ad, Bd


@numba.njit(cache=True, inline="always")
def admittance_update(ad, f_ext: float) -> tuple[float, float, float]:
    """(x_a, v_a, a_a) at this sample for the held force f_ext; advances ad's state one sample."""
    x, v = ad.x, ad.v
    a = (f_ext - ad.damping * v - ad.stiffness * x) / ad.mass
    ad.x = ad.Ad[0, 0] * x + ad.Ad[0, 1] * v + ad.Bd[0] * f_ext
    ad.v = ad.Ad[1, 0] * x + ad.Ad[1, 1] * v + ad.Bd[1] * f_ext
    ad.f_ext = f_ext
    return x, v, a


@numba.njit(cache=True, inline="always")
def admittance_reference(t: float, c, sensors) -> tuple[float, float, float]:
    """(x_d, xdot_d, xddot_d) of control record c: its motion reference plus the admittance offset."""
    ad = c.admittance
    f = sensors[ad.sensor].vector
    x_a, v_a, a_a = admittance_update(ad, ad.u[0] * f[0] + ad.u[1] * f[1] + ad.u[2] * f[2])
    x_r, v_r, a_r = reference(t, c.reference)
    return x_r + x_a, v_r + v_a, a_r + a_a


def direction_of(axis, in_tool_chain: bool) -> np.ndarray:
    """u of f_ext = u . F_on_tool for a built axis (model.AxisInfo): its direction, minus it on the work
    chain; zero for a rotary stage or the gripper (module doc)."""
    if not axis.kind.linear:
        return np.zeros(3)
    return (1.0 if in_tool_chain else -1.0) * np.asarray(axis.direction, dtype=np.float64)


def set_virtual(ad, mass: float, damping: float, stiffness: float, period_s: float) -> None:
    """Give admittance record ad (a numpy record: sim.axis(A)["control"]["admittance"]) the virtual system
    M, B, K at sample period T (the servo's period_s), e.g. per phase; its state is kept."""
    Ad, Bd = discretize(mass, damping, stiffness, period_s)
    ad["mass"], ad["damping"], ad["stiffness"], ad["Ad"], ad["Bd"] = mass, damping, stiffness, Ad, Bd


def fill(c, setup: AxisSetup) -> None:
    """The tool's sensor, the signed direction and the virtual system of the axis's gains."""
    g, ad = setup.gains, c.admittance
    chain = setup.scenario.layout.stack
    ad.sensor = setup.tool_sensor
    ad.u = direction_of(setup.axis, setup.axis.name in chain.tool)
    ad.mass, ad.damping, ad.stiffness = g.admittance_mass_kg, g.admittance_damping_ns_per_m, \
        g.admittance_stiffness_n_per_m
    ad.Ad, ad.Bd = discretize(ad.mass, ad.damping, ad.stiffness, setup.scenario.control.sample_period_s)


def on_enter(c, entering: bool) -> None:
    """Entering admittance control: the virtual system starts at rest, x_d at the reference."""
    if entering:
        c["admittance"]["x"], c["admittance"]["v"], c["admittance"]["f_ext"] = 0.0, 0.0, 0.0


KIND = ControllerKind("admittance", records=(("admittance", AdmittanceRecord),), fill=fill, gains=AdmittanceGains,
                      on_enter=on_enter)

