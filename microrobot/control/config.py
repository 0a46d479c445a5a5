"""Scenario parameters of the controllers (`[control]`, `[force]`, `[uncertainty]`)."""
from __future__ import annotations

import dataclasses

from microrobot.control import registry
from microrobot.control.estimator import EstimatorParams
from microrobot.control.force_profile import ForceProfileParams
from microrobot.schema.params import param, section


# The flat gains of every controller kind ([control.gains], [control.axes.A.gains]): control/registry.py KINDS.
ControlGains = registry.gains_dataclass(__name__)


@dataclasses.dataclass(frozen=True)
class AxisControlParams:
    """Per-axis overrides (`[control.axes.A]`): unset gains take [control.gains]."""

    gains: ControlGains = section(ControlGains, "this axis's gains (keys not given here come from [control.gains])")
    tuning: str = param("", "-", "this axis's tuning (empty: control.tuning)", choices=("", "manual", "auto"))


@dataclasses.dataclass(frozen=True)
class ControlParams:
    """Which controller runs, how often, and with which gains."""

    mode: str = param("open_loop", "-", registry.run_mode_doc(), choices=registry.RUN_MODES)
    sample_period_s: float = param(1e-5, "s", "controller sample period, a multiple of dt_s "
                                   "(zero-order hold between samples; = dt_s is the continuous case)",
                                   "positive")
    parameter_bound: float = param(0.05, "-", "relative bound on the plant's friction/ripple parameters "
                                   "assumed by the switching gain (max = nominal*(1+bound))", "nonnegative")
    gravity_feedforward: bool = param(True, "-", "feed the nominal gravity load of each axis forward (a vertical "
                                      "stage has no counterbalance)")
    tuning: str = param("manual", "-", "manual: the gains are [control.gains] and [control.axes.A.gains] (their "
                        "defaults: the paper's); auto: the servo, observer and force gains a scenario does not "
                        "give are computed from the compiled model, the sample period and the force path for "
                        "control.bandwidth_hz (design/tuning.py; README 'Automatic tuning')",
                        choices=("manual", "auto"))
    bandwidth_hz: float = param(50.0, "Hz", "tuning = auto: the servo bandwidth (lambda = phi = 2*pi*bandwidth_hz); "
                                "the force loop is the fastest the analysis finds stable with margin below it",
                                "positive")
    gains: ControlGains = section(ControlGains, "controller gains of every axis")
    axes: dict[str, AxisControlParams] = param({}, "-", "per-axis overrides [control.axes.A]")
    estimator: EstimatorParams = section(EstimatorParams, "high-gain trajectory estimator")

    def tuning_of(self, axis: str) -> str:
        """"manual" or "auto" for this axis."""
        return (self.axes[axis].tuning if axis in self.axes else "") or self.tuning

    def gains_of(self, axis: str) -> ControlGains:
        return self.axes[axis].gains if axis in self.axes else self.gains


@dataclasses.dataclass(frozen=True)
class ForceParams:
    """The force-control task."""

    desired_n: float = param(50e-6, "N", "desired contact force f_cd (at most what the force path can produce: "
                             "the motor's K_f x current limit + the load it carries, and through a compliant "
                             "gripper its flexure's stiffness x travel; checked before the run)", "nonnegative")
    axis: str = param("", "-", "the force-controlled axis (empty: the linear stage of the tool chain that moves "
                      "along the tool's approach)")
    start_s: float = param(0.0, "s", "the axis tracks its moves until then, then switches to force control",
                           "nonnegative")
    profile: ForceProfileParams = section(ForceProfileParams, "the desired force over time (constant: desired_n)")


@dataclasses.dataclass(frozen=True)
class UncertaintyParams:
    """Plant-model mismatch: the plant's friction and ripple are the nominal ones times `scale`."""

    scale: float = param(1.0, "-", "plant friction (all six LuGre parameters) and ripple amplitudes = "
                         "nominal * scale; omega (the magnet pitch) is not scaled", "positive")
