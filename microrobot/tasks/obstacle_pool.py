"""How many obstacle bodies a part-handling task's model gets (world/obstacles.py: the resting parts near
the tool become those bodies): its model hook sizes the pool with pool_size."""
from __future__ import annotations

import math

import numpy as np

from microrobot.tasks.params import FINGER_HALF_WIDTH_M, FINGER_THICKNESS_M


def pool_size(layout, sites_xy, tolerance_m: float = 0.0) -> int:
    """How many obstacle bodies a task gets: the most resting places one disc of radius reach + half
    diagonal + layout.parts.wake_distance_m (+ tolerance_m: pocket offsets) can hold, at least 1. Reach: the fingers open to
    the gripper's home. The places: a tray of this pitch as large as the disc can see (whatever the tray's
    own size, so that a tray of 100 costs what a tray of 1 does), and the actual slots and sites together.
    A disc holding the most points has two on its rim (or one at its centre), so the candidate centres
    are the points and, for every pair closer than its diameter, the two centres through both."""
    p = layout.parts
    home = layout.axes[layout.gripper_axis].home
    rho = math.hypot(home + FINGER_THICKNESS_M, FINGER_HALF_WIDTH_M) + p.size_m / math.sqrt(2) + p.wake_distance_m + tolerance_m
    n = int(math.ceil(2 * rho / p.pitch_m)) + 2
    grid = [((j - (n - 1) / 2) * p.pitch_m, (i - (n - 1) / 2) * p.pitch_m) for i in range(n) for j in range(n)]
    slots = [((j - (p.cols - 1) / 2) * p.pitch_m, p.tray_y_m + (i - (p.rows - 1) / 2) * p.pitch_m)
             for i in range(p.rows) for j in range(p.cols)]
    return max(1, _most_in_disc(grid, rho), _most_in_disc(slots + [tuple(xy) for xy in sites_xy], rho))


def _most_in_disc(points, rho: float) -> int:
    from scipy.spatial import cKDTree

    pts = np.array(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return 0
    tree = cKDTree(pts)
    centres = [pts]
    pairs = np.array(sorted(tree.query_pairs(2 * rho)), dtype=np.int64).reshape(-1, 2)
    if len(pairs):
        a, b = pts[pairs[:, 0]], pts[pairs[:, 1]]
        mid, half = (a + b) / 2, (b - a) / 2
        length = np.hypot(half[:, 0], half[:, 1])
        h = np.sqrt(np.maximum(rho ** 2 - length ** 2, 0.0)) / np.maximum(length, 1e-300)
        normal = np.stack([-half[:, 1], half[:, 0]], 1) * h[:, None]
        centres += [mid + normal, mid - normal]
    return max(len(v) for v in tree.query_ball_point(np.vstack(centres), rho * (1 + 1e-9)))
