"""Scenario parameters of the controllers (`[control]`, `[force]`, `[uncertainty]`)."""
from __future__ import annotations

import dataclasses

from microrobot.control.estimator import EstimatorParams
from microrobot.control.registry import MODES
from microrobot.params import param, section


@dataclasses.dataclass(frozen=True)
class ControlGains:
    """Sliding-mode, observer and force gains (the paper's values by default), in the axis's units."""

    phi: float = param(128.3, "1/s", "sliding-mode gain phi", "positive")
    lambda_: float = param(311.7, "1/s", "sliding-surface slope lambda", "positive", key="lambda")
    eps: float = param(0.2, "m/s (rad/s)", "boundary-layer width epsilon of the smooth switching law", "positive")
    eta: float = param(1.4, "-", "switching-gain factor eta (> 1)", "positive")
    k: float = param(5.0, "1/s", "friction-observer gain k", "nonnegative")
    K_p: float = param(2000.0, "-", "proportional force gain", "nonnegative")
    K_i: float = param(5000.0, "1/s", "integral force gain", "nonnegative")


@dataclasses.dataclass(frozen=True)
class AxisControlParams:
    """Per-axis overrides (`[control.axes.A]`): unset gains take [control.gains]."""

    gains: ControlGains = section(ControlGains, "this axis's gains (keys not given here come from [control.gains])")


@dataclasses.dataclass(frozen=True)
class ControlParams:
    """Which controller runs, how often, and with which gains."""

    mode: str = param("open_loop", "-", "open_loop: the [drive]; motion: every axis tracks its [[moves]]; "
                      "force: the force axis runs PI force control of [force], the others track their moves",
                      choices=MODES)
    sample_period_s: float = param(1e-5, "s", "controller sample period, a multiple of dt_s "
                                   "(zero-order hold between samples; = dt_s is the continuous case)",
                                   "positive")
    parameter_bound: float = param(0.05, "-", "relative bound on the plant's friction/ripple parameters "
                                   "assumed by the switching gain (max = nominal*(1+bound))", "nonnegative")
    gravity_feedforward: bool = param(True, "-", "feed the nominal gravity load of each axis forward (a vertical "
                                      "stage has no counterbalance)")
    gains: ControlGains = section(ControlGains, "controller gains of every axis")
    axes: dict[str, AxisControlParams] = param({}, "-", "per-axis overrides [control.axes.A]")
    estimator: EstimatorParams = section(EstimatorParams, "high-gain trajectory estimator")

    def gains_of(self, axis: str) -> ControlGains:
        return self.axes[axis].gains if axis in self.axes else self.gains


@dataclasses.dataclass(frozen=True)
class ForceParams:
    """The force-control task."""

    desired_n: float = param(50e-6, "N", "desired contact force f_cd", "nonnegative")
    axis: str = param("", "-", "the force-controlled axis (empty: the linear stage of the tool chain that moves "
                      "along the tool's approach)")
    start_s: float = param(0.0, "s", "the axis tracks its moves until then, then switches to force control",
                           "nonnegative")


@dataclasses.dataclass(frozen=True)
class UncertaintyParams:
    """Plant-model mismatch: the plant's friction and ripple are the nominal ones times `scale`."""

    scale: float = param(1.0, "-", "plant friction (all six LuGre parameters) and ripple amplitudes = "
                         "nominal * scale; omega (the magnet pitch) is not scaled", "positive")
