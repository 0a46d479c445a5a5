"""Scenario parameters of the closed-loop controllers (`[control]`, `[force]`, `[uncertainty]`)."""
from __future__ import annotations

import dataclasses

from microrobot.control.estimator import EstimatorParams
from microrobot.params import param, section

MODES = ("open_loop", "motion", "force")


@dataclasses.dataclass(frozen=True)
class ControlGains:
    """Sliding-mode, observer and force gains (the paper's values by default)."""

    phi: float = param(128.3, "1/s", "sliding-mode gain phi", "positive")
    lambda_: float = param(311.7, "1/s", "sliding-surface slope lambda", "positive", key="lambda")
    eps: float = param(0.2, "m/s", "boundary-layer width epsilon of the smooth switching law", "positive")
    eta: float = param(1.4, "-", "switching-gain factor eta (> 1)", "positive")
    k: float = param(5.0, "1/s", "friction-observer gain k", "nonnegative")
    K_p: float = param(2000.0, "-", "proportional force gain", "nonnegative")
    K_i: float = param(5000.0, "1/s", "integral force gain", "nonnegative")


@dataclasses.dataclass(frozen=True)
class ControlParams:
    """Which controller runs, how often, and with which gains."""

    mode: str = param("open_loop", "-", "open_loop: the [drive] sine; motion: track [trajectory]; "
                      "force: PI force control of [force]", choices=MODES)
    sample_period_s: float = param(1e-5, "s", "controller sample period, a multiple of dt_s "
                                   "(zero-order hold between samples; = dt_s is the continuous case)",
                                   "positive")
    parameter_bound: float = param(0.05, "-", "relative bound on the plant's friction/ripple parameters "
                                   "assumed by the switching gain (max = nominal*(1+bound))", "nonnegative")
    gravity_feedforward: bool = param(True, "-", "feed the nominal gravity load of each axis (z) forward; the "
                                      "robot has no counterbalance")
    gains: ControlGains = section(ControlGains, "controller gains")
    estimator: EstimatorParams = section(EstimatorParams, "high-gain trajectory estimator")


@dataclasses.dataclass(frozen=True)
class ForceParams:
    """The force-control task."""

    desired_n: float = param(50e-6, "N", "desired contact force f_cd", "nonnegative")
    axis: str = param("x", "-", "the force-controlled axis (x on the bench, z on the robot)")
    start_s: float = param(0.0, "s", "the axis tracks its trajectory (moves) until then, then switches to "
                           "force control", "nonnegative")


@dataclasses.dataclass(frozen=True)
class UncertaintyParams:
    """Plant-model mismatch: the plant's friction and ripple are the nominal ones times `scale`."""

    scale: float = param(1.0, "-", "plant friction (all six LuGre parameters) and ripple amplitudes = "
                         "nominal * scale; omega (the magnet pitch) is not scaled", "positive")
