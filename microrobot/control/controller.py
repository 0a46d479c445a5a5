"""One control sample of one axis: sensors -> force law -> estimator -> observer -> sliding mode.

This composes the per-idea modules (force_pi, estimator, observer,
sliding_mode, trajectory) into the sampled controller the step loop calls
every sample period. Parameters and states are packed float rows (column
indices below) so the compiled loop handles all axes without Python objects.
"""
from __future__ import annotations

import numba
import numpy as np

from microrobot.control.config import MODES, ControlParams, ForceParams
from microrobot.control.estimator import discretize, estimator_update
from microrobot.control.force_pi import force_pi
from microrobot.control.observer import observer_update
from microrobot.control.sliding_mode import sliding_mode_current
from microrobot.control.trajectory import reference
from microrobot.physics.lugre import F_S, SIGMA_2
from microrobot.physics.ripple import A_R1, A_R2, ripple_force
from microrobot.physics.sensors import quantize

MODE_OPEN_LOOP, MODE_MOTION, MODE_FORCE = range(3)

# Packed controller parameters, one row per axis.
(CP_MODE, CP_PHI, CP_LAMBDA, CP_EPS, CP_ETA, CP_K_OBS, CP_KP, CP_KI, CP_DELTA0, CP_DELTA1, CP_MASS, CP_KF,
 CP_ILIM, CP_FD, CP_ENC_Q, CP_FF, CP_T, CP_LOAD, CP_FDIR, CP_FSTART) = range(20)
N_CP = 20

# Controller state, one row per axis.
(CS_ZHAT, CS_INT, CS_Y1, CS_Y2, CS_Y3, CS_XM_PREV, CS_U, CS_XD, CS_VD, CS_AD, CS_S, CS_FHAT, CS_FM,
 CS_STARTED, CS_X0, CS_FORCE_ON) = range(16)
N_CS = 16


def pack(control: ControlParams, force: ForceParams, mass_kg: float, K_f: float, current_limit_a: float,
         lugre_nominal: np.ndarray, ripple_nominal: np.ndarray, encoder_resolution_m: float,
         load_n: float = 0.0, force_controlled: bool = True, force_direction: float = 1.0,
         force_start_s: float = 0.0) -> np.ndarray:
    """The packed parameter row of one axis (nominal = the controller's model).

    load_n: the static load the motor must hold (gravity on a vertical axis), fed
    forward like the friction estimate. force_controlled: in force mode, whether
    this axis runs the force law (the others keep tracking their trajectory);
    it tracks its trajectory until force_start_s, then switches to the force law.
    force_direction: +1 if pressing moves the axis towards +, -1 towards -.
    """
    g = control.gains
    b = 1.0 + control.parameter_bound
    # Delta = delta0 + delta1*|v| (Eq. 25): bounds are nominal*(1 + parameter_bound).
    delta0 = (b * lugre_nominal[F_S] + 2 * b * abs(ripple_nominal[A_R1]) + 2 * b * abs(ripple_nominal[A_R2])) / mass_kg
    delta1 = (b - 1.0) * lugre_nominal[SIGMA_2] / mass_kg
    row = np.zeros(N_CP)
    mode = MODES.index(control.mode)
    if mode == MODE_FORCE and not force_controlled:
        mode = MODE_MOTION
    row[CP_MODE] = mode
    row[CP_PHI], row[CP_LAMBDA], row[CP_EPS], row[CP_ETA] = g.phi, g.lambda_, g.eps, g.eta
    row[CP_K_OBS], row[CP_KP], row[CP_KI] = g.k, g.K_p, g.K_i
    row[CP_DELTA0], row[CP_DELTA1] = delta0, delta1
    row[CP_MASS], row[CP_KF], row[CP_ILIM] = mass_kg, K_f, current_limit_a
    row[CP_FD] = force.desired_n
    row[CP_ENC_Q] = encoder_resolution_m
    row[CP_FF] = 1.0 if control.estimator.feedforward else 0.0
    row[CP_T] = control.sample_period_s
    row[CP_LOAD] = load_n
    row[CP_FDIR] = force_direction
    row[CP_FSTART] = force_start_s
    return row


def estimator_matrices(control: ControlParams) -> tuple[np.ndarray, np.ndarray]:
    return discretize(control.estimator, control.sample_period_s)


@numba.njit(cache=True)
def control_sample(t: float, x: float, f_sensor: float, p: np.ndarray, st: np.ndarray, lugre_nom: np.ndarray,
                   ripple_nom: np.ndarray, traj: np.ndarray, segs: np.ndarray, Ad: np.ndarray,
                   Bd: np.ndarray) -> float:
    """Compute the motor current [A] held until the next sample; updates the state row st.

    x: true position (the encoder quantizes it); f_sensor: the force-sensor reading [N].
    """
    T = p[CP_T]
    lam, phi = p[CP_LAMBDA], p[CP_PHI]
    x_m = quantize(x, p[CP_ENC_Q])
    if st[CS_STARTED] == 0.0:
        st[CS_XM_PREV] = x_m
        st[CS_STARTED] = 1.0
    v_m = (x_m - st[CS_XM_PREV]) / T
    st[CS_XM_PREV] = x_m
    st[CS_FM] = f_sensor

    if p[CP_MODE] == MODE_FORCE and t >= p[CP_FSTART]:
        if st[CS_FORCE_ON] == 0.0:
            # Switch to force control: x_d of Eq. 28 is a displacement from here;
            # the estimator starts at rest at the first command.
            st[CS_FORCE_ON] = 1.0
            st[CS_X0] = x_m
            st[CS_INT] = 0.0
            st[CS_Y1] = x_m + p[CP_FDIR] * (p[CP_KP] * (p[CP_FD] - f_sensor)) / (phi * lam)
            st[CS_Y2] = 0.0
            st[CS_Y3] = 0.0
        dx_d, st[CS_INT] = force_pi(p[CP_FD], f_sensor, st[CS_INT], T, p[CP_KP], p[CP_KI], phi, lam)
        x_d = st[CS_X0] + p[CP_FDIR] * dx_d
        if p[CP_FF] != 0.0:
            xd_dot, xd_ddot = st[CS_Y2], st[CS_Y3]
        else:
            xd_dot, xd_ddot = 0.0, 0.0
        estimator_update(st[CS_Y1:CS_Y3 + 1], x_d, Ad, Bd)
    else:
        x_d, xd_dot, xd_ddot = reference(t, traj, segs)

    e1 = x_m - x_d
    e2 = v_m - xd_dot
    f_hat_friction, st[CS_ZHAT] = observer_update(st[CS_ZHAT], v_m, e1, p[CP_K_OBS], T, lugre_nom)
    f_hat = f_hat_friction + ripple_force(x_m, ripple_nom) + p[CP_LOAD]
    rho = p[CP_ETA] * (p[CP_DELTA0] + p[CP_DELTA1] * abs(v_m))
    u, s = sliding_mode_current(e1, e2, xd_ddot, f_hat, lam, phi, rho, p[CP_EPS], p[CP_MASS], p[CP_KF])
    u = min(max(u, -p[CP_ILIM]), p[CP_ILIM])
    st[CS_U], st[CS_XD], st[CS_VD], st[CS_AD], st[CS_S], st[CS_FHAT] = u, x_d, xd_dot, xd_ddot, s, f_hat_friction
    return u
