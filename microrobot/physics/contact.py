"""A stiff physical contact from MuJoCo's soft-contact solver.

The paper's contact (Eq. 9) is two springs in series: the gripper with its part
(k_e) and the wafer (k_s), f_c = k_e*k_s/(k_e+k_s) * penetration. Here the
force comes from MuJoCo's own contact between real geoms, with solver
parameters computed so that its force/penetration equals that stiffness.

Derivation (MuJoCo's constraint model, one frictionless contact row). The row
satisfies R*f = a_ref - a with

    a_ref = -b*v - k*d*r,   k = -solref[0]/d^2,  b = -solref[1]/d   (direct form)
    R     = (1 - d)/d * A_hat,   A_hat = sum of the two bodies' body_invweight0[:, 0]

where r < 0 is the penetration, v its rate, a the constraint acceleration and
d the impedance (solimp with d0 = d_width = d, so it is the same at any depth).
Solving for f:

    f = K*pen + B*pen_dot - m_v*a,   K = -solref[0] / ((1-d)*A_hat),
                                     B = -solref[1] / ((1-d)*A_hat),
                                     m_v = d / ((1-d)*A_hat).

So solref = (-K*(1-d)*A_hat, -B*(1-d)*A_hat) gives stiffness K and damping B.
m_v is a virtual mass that is not part of the physical spring: with d = 1e-3
it is 0.1 % of the moving mass (A_hat = 1/m for a slide-only leaf body), and
at rest (a = 0) f/pen is exactly K. A sphere tip gives one contact point and
condim 1 a pure normal row, so the whole force is carried by that one row.
"""
from __future__ import annotations

import dataclasses

from microrobot.params import param

# Constant solver impedance d. Small, so the virtual mass m_v = d/((1-d)*A_hat)
# stays negligible against the moving mass; MuJoCo's lower bound is 1e-4.
IMPEDANCE = 1e-3


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """The gripper-wafer contact (the paper's Eq. 9) and where the wafer is."""

    k_e: float = param(1e5, "N/m", "stiffness of gripper + micro-part", "positive")
    k_s: float = param(1e7, "N/m", "stiffness of the wafer surface", "positive")
    damping: float = param(0.0, "N*s/m", "contact damping (the paper's Eq. 9 has none)", "nonnegative")
    initial_gap_m: float = param(0.02, "m", "distance from the gripper tip to the wafer at t = 0", "nonnegative")

    @property
    def stiffness_n_per_m(self) -> float:
        """Series stiffness k_e*k_s/(k_e+k_s) [N/m]."""
        return self.k_e * self.k_s / (self.k_e + self.k_s)


def solref_for(stiffness_n_per_m: float, damping_ns_per_m: float, inv_weight: float,
               impedance: float = IMPEDANCE) -> tuple[float, float]:
    """Direct-form solref giving force = stiffness*pen + damping*pen_dot (see module doc).

    inv_weight is A_hat, the sum of body_invweight0[:, 0] of the two contacting bodies [1/kg].
    """
    scale = (1.0 - impedance) * inv_weight
    return (-stiffness_n_per_m * scale, -damping_ns_per_m * scale)


def solimp_for(impedance: float = IMPEDANCE) -> tuple[float, float, float, float, float]:
    """solimp with the same impedance at every depth (d0 = d_width = impedance)."""
    return (impedance, impedance, 1e-3, 0.5, 2.0)


def effective_stiffness(solref0: float, inv_weight: float, impedance: float = IMPEDANCE) -> float:
    """Inverse of solref_for for the stiffness: K = -solref0 / ((1-d)*A_hat) [N/m]."""
    return -solref0 / ((1.0 - impedance) * inv_weight)
