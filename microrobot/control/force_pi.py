"""PI direct force control producing the position command, the paper's Eq. 28,
followed by the high-gain trajectory estimator (Eq. 29) that gives the servo
its xdot_d and xddot_d.

    x_d = x_0 + direction * (K_p * ft + K_i * integral(ft dt)) / (phi * lambda),
    ft  = f_cd - f_measured

Dividing by phi*lambda decouples the force gains from the motion gains
(Siciliano-Villani). x_0 is the encoder reading when force control takes over,
direction is +1 when pressing moves the axis towards + (-1 towards -). Sampled:
the integral is accumulated by the rectangle rule including the current
sample's error; the estimator is advanced after its estimates are read (they
carry inputs up to the previous sample).
"""
from __future__ import annotations

import dataclasses

import numba
import numpy as np

from microrobot.control import force_profile
from microrobot.control.estimator import discretize, estimator_update
from microrobot.control.force_profile import ForceProfileRecord, profile_value
from microrobot.control.kind import AxisSetup, ControllerKind
from microrobot.schema.params import param
from microrobot.schema.records import array_field


@dataclasses.dataclass(frozen=True)
class ForceGains:
    """The PI force law's gains."""

    K_p: float = param(2000.0, "-", "proportional force gain", "nonnegative")
    K_i: float = param(5000.0, "1/s", "integral force gain", "nonnegative")


@dataclasses.dataclass
class ForceLawRecord:
    """The force law of one axis and its estimator (kernel record)."""

    sensor: int = 0  # index of the force sensor it regulates
    direction: float = 1.0  # +1: pressing moves the axis towards +
    desired_n: float = 0.0  # f_cd [N]: the reference in use (the profile's value at the latest sample)
    K_p: float = 0.0
    K_i: float = 0.0  # 1/s
    feedforward: int = 1  # use the estimates xdot_d, xddot_d
    Ad: np.ndarray = array_field((3, 3), "estimator: y[k+1] = Ad y[k] + Bd x_d[k]")
    Bd: np.ndarray = array_field((3,))
    started: int = 0  # force control has taken over (x_0 and the estimator are set)
    x0: float = 0.0  # encoder reading at the take-over
    integral: float = 0.0  # of the force error [N*s]
    y: np.ndarray = array_field((3,), "estimator state: x_d, xdot_d, xddot_d estimates")
    profile: ForceProfileRecord = dataclasses.field(default_factory=ForceProfileRecord)  # [force.profile]


@numba.njit(cache=True, inline="always")
def force_pi(f_desired: float, f_measured: float, integral: float, period_s: float, K_p: float, K_i: float,
             phi: float, lam: float) -> tuple[float, float]:
    """(x_d displacement [m], integral of the force error one sample later [N*s])."""
    ft = f_desired - f_measured
    integral = integral + ft * period_s
    return (K_p * ft + K_i * integral) / (phi * lam), integral


@numba.njit(cache=True, inline="always")
def force_reference(fl, t: float, x_m: float, f_measured: float, period_s: float, phi: float,
                    lam: float) -> tuple[float, float, float]:
    """(x_d, xdot_d, xddot_d) from the force law at the sample at time t; updates fl's state. A profile
    (control/force_profile.py; not constant) sets desired_n to its value at t first."""
    p = fl.profile
    f_ff, df_ff, ddf_ff = 0.0, 0.0, 0.0
    if p.kind != force_profile.CONSTANT:
        f_d, df_d, ddf_d = profile_value(p, t)
        fl.desired_n = f_d
        if p.feedforward != 0:
            f_ff, df_ff, ddf_ff = (f_d - p.base_n) * p.inv_k, df_d * p.inv_k, ddf_d * p.inv_k
    if fl.started == 0:
        # Take-over: x_d is a displacement from here; the estimator starts at rest at the first command.
        fl.started = 1
        fl.x0 = x_m
        fl.integral = 0.0
        fl.y[0] = x_m + fl.direction * (fl.K_p * (fl.desired_n - f_measured)) / (phi * lam)
        fl.y[1] = 0.0
        fl.y[2] = 0.0
    dx_d, fl.integral = force_pi(fl.desired_n, f_measured, fl.integral, period_s, fl.K_p, fl.K_i, phi, lam)
    x_d = fl.x0 + fl.direction * dx_d
    if fl.feedforward != 0:
        xd_dot, xd_ddot = fl.y[1], fl.y[2]
    else:
        xd_dot, xd_ddot = 0.0, 0.0
    estimator_update(fl.y, x_d, fl.Ad, fl.Bd)
    if p.feedforward != 0:  # the reference through the force path's compliance (not through the estimator)
        x_d += fl.direction * f_ff
        xd_dot += fl.direction * df_ff
        xd_ddot += fl.direction * ddf_ff
    return x_d, xd_dot, xd_ddot


def fill(c, setup: AxisSetup) -> None:
    """The force law: the tool's sensor, pressing direction, gains and the estimator's matrices."""
    s, g = setup.scenario, setup.gains
    f = c.force
    # desired_n stays 0 until force control starts (the task sets it): f_desired is what was asked.
    f.sensor, f.direction, f.desired_n = setup.tool_sensor, s.layout.pressing_direction(setup.axis.name), 0.0
    f.K_p, f.K_i, f.feedforward = g.K_p, g.K_i, int(s.control.estimator.feedforward)
    f.Ad, f.Bd = discretize(s.control.estimator, s.control.sample_period_s)
    if s.control.mode == "force" and setup.axis.name == s.force_axis:  # the force run's reference
        force_profile.fill(f.profile, s.force.profile, s.force.desired_n, s.force.start_s, s.layout.force_path()[0])


def on_enter(c, entering: bool) -> None:
    """Force control takes over from where the axis is (x_0, the estimator: force_reference)."""
    if entering:
        c["force"]["started"] = 0


def on_idle(c) -> None:
    """No desired force outside force control (the f_desired column)."""
    c["force"]["desired_n"] = 0.0


KIND = ControllerKind("force", records=(("force", ForceLawRecord),), fill=fill, gains=ForceGains,
                      on_enter=on_enter, on_idle=on_idle, tunable=("force",), auto_gains=("K_p", "K_i"),
                      run_doc="the force axis runs PI force control of [force], the others track their moves",
                      run_starts="motion")
