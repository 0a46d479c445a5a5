"""The motion controller: the axis's reference trajectory (control/trajectory.py) tracked by the
sliding-mode servo with its friction observer (control/sliding_mode.py).

The servo and the reference are also what the other closed-loop modes build on
(force replaces the reference by the PI force law's; admittance adds its
virtual offset to it), so this kind owns their records and the servo's gains.
"""
from __future__ import annotations

import dataclasses

from microrobot.control.kind import AxisSetup, ControllerKind
from microrobot.control.sliding_mode import SlidingModeRecord, switching_bounds
from microrobot.control.trajectory import ReferenceRecord
from microrobot.schema.params import param


@dataclasses.dataclass(frozen=True)
class MotionGains:
    """Sliding-mode and observer gains (the paper's values by default), in the axis's units."""

    phi: float = param(128.3, "1/s", "sliding-mode gain phi", "positive")
    lambda_: float = param(311.7, "1/s", "sliding-surface slope lambda", "positive", key="lambda")
    eps: float = param(0.2, "m/s (rad/s)", "boundary-layer width epsilon of the smooth switching law", "positive")
    eta: float = param(1.4, "-", "switching-gain factor eta (> 1)", "positive")
    k: float = param(5.0, "1/s", "friction-observer gain k", "nonnegative")


def fill(c, setup: AxisSetup) -> None:
    """The servo (gains, the controller's nominal plant) and a reference holding home."""
    s, st, a, g = setup.scenario, setup.stage, setup.axis, setup.gains
    nominal_ripple = st.ripple.record()
    sv = c.servo
    sv.phi, sv.lam, sv.eps, sv.eta, sv.k_obs = g.phi, g.lambda_, g.eps, g.eta, g.k
    sv.delta0, sv.delta1 = switching_bounds(st.friction, nominal_ripple, a.moving_mass, s.control.parameter_bound)
    sv.mass, sv.K_f, sv.current_limit_a, sv.load = a.moving_mass, st.motor.K_f, st.motor.current_limit_a, setup.load
    sv.period_s, sv.friction, sv.ripple = s.control.sample_period_s, st.friction, nominal_ripple
    c.reference.start = st.home


KIND = ControllerKind("motion", records=(("servo", SlidingModeRecord), ("reference", ReferenceRecord)), fill=fill,
                      gains=MotionGains, tunable=("servo",),
                      auto_gains=("phi", "lambda_", "eps", "eta", "k"), run_doc="every axis tracks its [[moves]]")
