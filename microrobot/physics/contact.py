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
m_v is a virtual mass that is not part of the physical spring: with d = 1e-4
it is 0.01 % of the moving mass (A_hat = 1/m for a slide-only leaf body), and
at rest (a = 0) f/pen is exactly K. To the plant m_v is only extra inertia
while in contact; but MuJoCo's reported force, K*pen + m_v*xddot, then depends
on the applied force within the same step. A force sensor that fed this back
would close an artificial algebraic loop (a controller that reacts to the
force changes the acceleration, which changes the reported force, which
chatters at the step rate), so the force sensor reads what a real strain-gauge
sensor reads, the spring force K*pen + B*pen_dot from MuJoCo's contact
penetration and velocity (`spring_force`). A sphere tip gives one contact point and
condim 1 a pure normal row, so the whole force is carried by that one row.
"""
from __future__ import annotations

import dataclasses

import numba
import numpy as np

from microrobot.schema.params import param

# Constant solver impedance d, at MuJoCo's lower bound (mjMINIMP), so that the
# virtual mass m_v = d/((1-d)*A_hat) is 0.01 % of the moving mass.
IMPEDANCE = 1e-4


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """The tip-wafer contact (the paper's Eq. 9): layout keys `layout.contact.*`."""

    k_e: float = param(1e5, "N/m", "stiffness of gripper + micro-part", "positive")
    k_s: float = param(1e7, "N/m", "stiffness of the wafer surface", "positive")
    damping: float = param(0.0, "N*s/m", "contact damping (the paper's Eq. 9 has none)", "nonnegative")

    @property
    def stiffness_n_per_m(self) -> float:
        """Series stiffness k_e*k_s/(k_e+k_s) [N/m]."""
        return self.k_e * self.k_s / (self.k_e + self.k_s)


# Offsets in one slot of a contact sensor (data="found force dist linvel"; see monitors.py).
SENSOR_FOUND, SENSOR_NORMAL_FORCE, SENSOR_DIST, SENSOR_NORMAL_VEL = 0, 1, 4, 5


@numba.njit(cache=True, inline="always")
def spring_force(sensordata: np.ndarray, adr: int, stiffness: float, damping: float) -> float:
    """K*pen + B*pen_dot [N] of the sensed contact (0 when there is none; never pulling)."""
    if sensordata[adr + SENSOR_FOUND] <= 0.0:
        return 0.0
    f = -stiffness * sensordata[adr + SENSOR_DIST] - damping * sensordata[adr + SENSOR_NORMAL_VEL]
    return f if f > 0.0 else 0.0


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
