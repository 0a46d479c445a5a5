"""The robot's nominal model: the layout's kinematics as a controller knows it, evaluated at encoder readings.

A real controller knows its layout's nominal geometry and its encoders, nothing else. So this model is the
compiled MuJoCo model on a scratch MjData whose every joint that is not a stage (the geometric error
joints, the thermal slides, a compliant gripper's flexures, the free bodies) sits at its compiled
reference (qpos0: zero error, zero drift, zero deflection), and whose stages sit where the encoders say.
The chuck frame (the wafer's centre at the origin), the tip's height above the chuck, the tool's yaw, the
camera's pose and the lateral IK all come from it: what the stages' geometric errors, a thermal drift or
a flexure's deflection do to the tip is exactly what the robot does not know.

The IK is Newton on (tip x, tip y, tool yaw) in the chuck frame with MuJoCo's analytic Jacobians
(mj_jacSite for the tip, mj_jacBody for the chuck and the tool), to IK_RESIDUAL.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

IK_RESIDUAL = 1e-12  # Newton stops below this residual (m in x and y, rad in yaw)
IK_ITERATIONS = 20


class NominalKinematics:
    """The layout's kinematics at given stage positions (module doc). Positions `q` are {axis: value}; axes
    not named keep the value of the latest evaluation (at first: home)."""

    def __init__(self, model: mujoco.MjModel, built, chuck: str = "chuck", tip_site: str = "tip",
                 tool_body: str = "gripper", homes: dict | None = None):
        self.model, self.built = model, built
        self.chuck = model.body(chuck).id
        self.tip_site = model.site(tip_site).id
        self.tool_body = model.body(tool_body).id
        self._adr = {n: built.axis(n).qpos_adr for n in built.axis_names}
        self._dof = {n: built.axis(n).dof_adr for n in built.axis_names}
        self._d = mujoco.MjData(model)
        self._d.qpos[:] = model.qpos0  # every non-stage joint at its compiled reference: no error, no drift
        self._q = dict(homes or {n: float(model.qpos0[a]) for n, a in self._adr.items()})
        self._evaluated: tuple | None = None
        self._jacp = np.zeros((3, model.nv))
        self._jacp_c = np.zeros((3, model.nv))
        self._jacr_c = np.zeros((3, model.nv))
        self._jacr_t = np.zeros((3, model.nv))

    # --- evaluating ----------------------------------------------------------------------

    def at(self, q: dict) -> "NominalKinematics":
        """Evaluate at stage positions q (the others as before); returns self for chaining."""
        self._q.update(q)
        key = tuple(self._q[n] for n in self._adr)
        if key != self._evaluated:
            d = self._d
            for n, a in self._adr.items():
                d.qpos[a] = self._q[n]
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)  # cdof and subtree_com: what the Jacobians need
            mujoco.mj_camlight(self.model, d)  # the cameras' poses
            self._evaluated = key
        return self

    # --- the chuck frame (at the latest evaluation) -----------------------------------------

    def rotation(self) -> np.ndarray:
        """The chuck's orientation (world from chuck)."""
        return self._d.xmat[self.chuck].reshape(3, 3)

    def to_chuck(self, p_world) -> np.ndarray:
        return self.rotation().T @ (np.asarray(p_world, float) - self._d.xpos[self.chuck])

    def to_world(self, p_chuck) -> np.ndarray:
        return self._d.xpos[self.chuck] + self.rotation() @ np.asarray(p_chuck, float)

    def tip(self) -> np.ndarray:
        """The tip site (x, y, z) in the chuck frame [m]."""
        return self.to_chuck(self._d.site_xpos[self.tip_site])

    def tip_height(self) -> float:
        """The tip's height above the chuck origin, chuck frame [m]."""
        return float(self.tip()[2])

    def tool_yaw(self) -> float:
        """The tool's yaw about the chuck's vertical, relative to the chuck [rad]."""
        R = self.rotation().T @ self._d.xmat[self.tool_body].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def camera_pose(self, camera: int) -> tuple[np.ndarray, np.ndarray]:
        """Camera `camera`'s nominal position and orientation (world frame)."""
        return self._d.cam_xpos[camera].copy(), self._d.cam_xmat[camera].reshape(3, 3).copy()

    # --- the lateral IK ----------------------------------------------------------------------

    def solve(self, q_now: dict, names: list[str], xy, yaw: float | None, fixed: dict) -> dict:
        """Targets of axes `names` putting the tip above chuck point xy with tool yaw `yaw` (None: keep the
        yaw at q_now), the axes in `fixed` at the given values and the rest at q_now (module doc)."""
        m, d = self.model, self._d
        q = dict(q_now)
        q.update(fixed)
        want_yaw = self.at(q_now).tool_yaw() if yaw is None else yaw
        dofs = [self._dof[n] for n in names]
        x = np.array([q[n] for n in names])
        for _ in range(IK_ITERATIONS):
            self.at(dict(q, **dict(zip(names, x))))
            R = self.rotation()
            v = d.site_xpos[self.tip_site] - d.xpos[self.chuck]
            p = R.T @ v
            Rr = R.T @ d.xmat[self.tool_body].reshape(3, 3)
            res = np.array([p[0] - xy[0], p[1] - xy[1],
                            math.remainder(math.atan2(Rr[1, 0], Rr[0, 0]) - want_yaw, 2 * math.pi)])
            if np.max(np.abs(res)) < IK_RESIDUAL:
                break
            mujoco.mj_jacSite(m, d, self._jacp, None, self.tip_site)
            mujoco.mj_jacBody(m, d, self._jacp_c, self._jacr_c, self.chuck)
            mujoco.mj_jacBody(m, d, None, self._jacr_t, self.tool_body)
            Jp, Jc, Wc, Wt = (a[:, dofs] for a in (self._jacp, self._jacp_c, self._jacr_c, self._jacr_t))
            # The tip's velocity relative to a chuck-fixed point where it is, in the chuck frame.
            dp = R.T @ (Jp - Jc - np.cross(Wc.T, v).T)
            # The relative rotation Rr = R^T R_tool turns at w (chuck frame): dRr = [w]x Rr, and
            # yaw = atan2(Rr[1, 0], Rr[0, 0]).
            w = R.T @ (Wt - Wc)
            c = Rr[:, 0]
            d10, d00 = w[2] * c[0] - w[0] * c[2], w[1] * c[2] - w[2] * c[1]
            dyaw = (c[0] * d10 - c[1] * d00) / (c[0] ** 2 + c[1] ** 2)
            J = np.vstack([dp[0], dp[1], dyaw])
            x = x - np.linalg.lstsq(J, res, rcond=None)[0]
        return dict(zip(names, (float(v) for v in x)))
