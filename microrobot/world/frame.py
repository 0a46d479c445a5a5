"""The chuck frame as it truly is, from MuJoCo's state: for the physics of the world (where a part is
put in play, where a resting part lies), the scorers and the recorder, never for the robot.

Work-side positions are stated in the chuck frame (the wafer's centre at the origin), so that a site
on the wafer stays where it is while the work-side stages move it. The robot's own chuck frame is its
nominal model's, at its encoder readings (robot/nominal.py): the two differ by what the robot cannot
sense (geometric errors, thermal drift, deflections).
"""
from __future__ import annotations

import math

import numpy as np


class ChuckFrame:
    """True positions and yaw relative to the chuck, from an MjData (module doc)."""

    def __init__(self, model, chuck: str = "chuck", tip_site: str = "tip", tool_body: str = "gripper"):
        self.model = model
        self.chuck = model.body(chuck).id
        self.tip_site = model.site(tip_site).id
        self.tool_body = model.body(tool_body).id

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
