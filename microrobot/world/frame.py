"""The chuck frame and the planner's lateral inverse kinematics (MuJoCo's analytic Jacobians).

Work-side positions are stated in the chuck frame (the wafer's centre at the origin), so that a
site on the wafer stays where it is while the work-side stages move it. The planner's kinematics is
the nominal one: it knows the layout, not the stages' geometric errors (a real controller sees its
encoders only), so the IK runs on a scratch MjData with the geometric error joints at 0.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

IK_RESIDUAL = 1e-12  # Newton stops below this residual (m in x and y, rad in yaw)
IK_ITERATIONS = 20


class ChuckKinematics:
    """Positions and yaw relative to the chuck; the axis targets that put the tip over a chuck point."""

    def __init__(self, sim, chuck: str = "chuck", tip_site: str = "tip", tool_body: str = "gripper"):
        m = sim.model
        self.model, self.built = m, sim.built
        self.chuck = m.body(chuck).id
        self.tip_site = m.site(tip_site).id
        self.tool_body = m.body(tool_body).id
        self._scratch = mujoco.MjData(m)
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._jacp_c = np.zeros((3, m.nv))
        self._jacr_c = np.zeros((3, m.nv))
        self._jacr_t = np.zeros((3, m.nv))

    # --- the chuck frame ---------------------------------------------------------------

    def rotation(self, d) -> np.ndarray:
        """The chuck's orientation (world from chuck)."""
        return d.xmat[self.chuck].reshape(3, 3)

    def to_chuck(self, d, p_world) -> np.ndarray:
        """A world point in the chuck frame."""
        return self.rotation(d).T @ (p_world - d.xpos[self.chuck])

    def to_world(self, d, p_chuck) -> np.ndarray:
        """A chuck-frame point in the world."""
        return d.xpos[self.chuck] + self.rotation(d) @ np.asarray(p_chuck)

    def tip_height(self, d) -> float:
        """Height of the tip's lowest point above the chuck origin, in the chuck frame [m]."""
        return float(self.to_chuck(d, d.site_xpos[self.tip_site])[2])

    def yaw_of(self, d, body: int) -> float:
        """A body's yaw about the chuck's vertical, relative to the chuck [rad]."""
        R = self.rotation(d).T @ d.xmat[body].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def tool_yaw(self, d) -> float:
        """The gripper's yaw about the vertical, relative to the chuck [rad]."""
        return self.yaw_of(d, self.tool_body)

    def body_pose(self, d, body: int) -> np.ndarray:
        """A body's centre (x, y, z) and yaw in the chuck frame."""
        p = self.to_chuck(d, d.xpos[body])
        return np.array([p[0], p[1], p[2], self.yaw_of(d, body)])

    # --- the lateral IK ----------------------------------------------------------------

    def _nominal(self, sim, q: dict) -> None:
        """The scratch data at axis positions q (others as the simulation has them), errors at 0."""
        d = self._scratch
        d.qpos[:] = sim.data.qpos
        d.qpos[self.built.error_qpos_adr] = 0.0
        for n, v in q.items():
            d.qpos[self.built.axis(n).qpos_adr] = v
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)  # cdof and subtree_com: what the Jacobians need

    def solve(self, sim, names: list[str], xy, yaw: float | None, fixed: dict) -> dict:
        """Targets of axes `names` putting the tip above chuck point xy with tool yaw `yaw` (None: keep
        the current yaw), the axes in `fixed` at the given values and the rest where they are. Newton
        on the nominal kinematics with the analytic Jacobian of (tip x, tip y, tool yaw) in the chuck
        frame (mj_jacSite for the tip, mj_jacBody for the chuck and the tool), to IK_RESIDUAL."""
        m, d = self.model, self._scratch
        q = {n: sim.position(n) for n in sim.axis_names}
        q.update(fixed)
        want_yaw = self.tool_yaw(sim.data) if yaw is None else yaw
        dofs = [self.built.axis(n).dof_adr for n in names]
        x = np.array([q[n] for n in names])
        for _ in range(IK_ITERATIONS):
            self._nominal(sim, dict(q, **dict(zip(names, x))))
            R = self.rotation(d)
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
        return dict(zip(names, x))
