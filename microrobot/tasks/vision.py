"""Locating a square part's top face in a top-view image (robot/camera.py): numpy only.

The method (locate):
  1. brightness L = Rec. 709 luma of the RGB image;
  2. the background level is the image's median (the tray, most of the image), the part's level the
     median of the pixels above halfway from it to the brightest; each pixel's weight is its
     brightness between the two, clipped to [0, 1]: 1 inside the lit top face, 0 on the tray and on
     the dark side faces, fractional on the anti-aliased edge (this is what makes it sub-pixel);
  2a. only the part's neighbourhood counts: the bounding box of the pixels above half weight, grown by
     MARGIN_PX (an image's noise gives every background pixel above the median a small weight, and
     hundreds of thousands of them would pull the centroid towards the image's centre);
  3. position: the weighted centroid (first moments / zeroth), pixel centres at i + 0.5;
  4. orientation: a square's second moments are the same in every direction (no principal axis), so
     the angle comes from the fourth-order complex moment c4 = sum w (du - i dv)^4 about the centroid,
     whose argument is 4 theta + pi for a square turned by theta (v points down; theta counter-clockwise
     as seen): theta = arg(-c4) / 4, in (-pi/4, pi/4] (a square looks the same every quarter turn).
The figure it reaches on the demo's images is in tests/test_camera.py.
"""
from __future__ import annotations

import math

import numpy as np

LUMA = np.array([0.2126, 0.7152, 0.0722])
MARGIN_PX = 2  # the part's neighbourhood: its half-weight bounding box grown by this (the edge's blur is < 1 px)


def weights(image: np.ndarray) -> np.ndarray:
    """Each pixel's part coverage in [0, 1] (module doc, steps 1-2)."""
    L = image[..., :3].astype(np.float64) @ LUMA
    bg = float(np.median(L))
    top = float(L.max())
    if top - bg < 10.0:  # nothing brighter than the tray (8-bit levels)
        return np.zeros_like(L)
    fg = float(np.median(L[L > 0.5 * (bg + top)]))
    w = np.clip((L - bg) / max(fg - bg, 1e-9), 0.0, 1.0)
    rows = np.nonzero((w > 0.5).any(axis=1))[0]
    cols = np.nonzero((w > 0.5).any(axis=0))[0]
    keep = np.zeros_like(w, dtype=bool)
    keep[max(rows[0] - MARGIN_PX, 0):rows[-1] + MARGIN_PX + 1, max(cols[0] - MARGIN_PX, 0):cols[-1] + MARGIN_PX + 1] = True
    return np.where(keep, w, 0.0)


def locate(image: np.ndarray) -> tuple[float, float, float, float] | None:
    """(u, v, theta, area): the top face's centre in pixels (u right, v down, from the image's top-left
    corner), its angle [rad] counter-clockwise as seen, and its area [px^2]; None if there is no part."""
    w = weights(image)
    m00 = float(w.sum())
    if m00 < 10.0:
        return None
    h, wd = w.shape
    v_c = np.arange(h) + 0.5
    u_c = np.arange(wd) + 0.5
    u = float((w.sum(axis=0) @ u_c) / m00)
    v = float((w.sum(axis=1) @ v_c) / m00)
    rows = np.nonzero(w.any(axis=1))[0]
    cols = np.nonzero(w.any(axis=0))[0]
    sub = w[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]  # the part's bounding box: the sums stay small
    du = (u_c[cols[0]:cols[-1] + 1] - u)[None, :]
    dv = (v_c[rows[0]:rows[-1] + 1] - v)[:, None]
    c4 = complex(np.sum(sub * (du - 1j * dv) ** 4))
    theta = math.atan2(-c4.imag, -c4.real) / 4.0
    return u, v, theta, m00
