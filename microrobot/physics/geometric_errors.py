"""Geometric errors of a linear stage: straightness and angular errors as functions of its position.

A real carriage does not move along a perfect line: it also shifts across its travel
(straightness, in the two cross directions) and tilts (pitch, yaw and roll), each a smooth function
of where it is. What the tilt does at the tool grows with the Abbe arm, the distance from the
stage's guide to the tool tip, so the same stage gives a different tip error in another stacking:
that is what makes one layout more accurate than another.

Each error is a polynomial in the normalized position u = (q - home) / H, H = half the travel
(u = -1 .. +1 over the end stops), with up to five coefficients c0 .. c4 in the error's SI unit
(m for a straightness, rad for an angle):

    e(q) = c0 + c1 u + c2 u^2 + c3 u^3 + c4 u^4

Named by the world axis they act along or about: `straightness_<a>_m` for a cross axis a (not the
stage's own: a positioning error along the travel is what the encoder measures), `angle_<a>_rad`
about axis a (about its own axis it is the roll). The model (plant/model.py) builds them as MuJoCo joints
on a body between the stage and what it carries, each held to its polynomial of the stage's joint by
a joint equality (MuJoCo's polycoef is exactly this quartic; a periodic term would have to be
fitted by it). The rotations pivot at the carriage's guide, so the Abbe arm is the model's own
geometry. The controller sees only the stage's encoder, as a real one would.

Typical magnitudes for 100 mm precision linear motor stages (catalogue values): straightness and
flatness 1-2 um over the travel, pitch and yaw 10-25 urad (2-5 arcsec), roll 10-20 urad.
"""
from __future__ import annotations

import dataclasses

from microrobot.schema.params import param

MAX_COEFFICIENTS = 5  # MuJoCo's joint-equality polynomial is quartic


@dataclasses.dataclass(frozen=True)
class GeometricErrorParams:
    """A linear stage's geometric errors: polynomial coefficients c0..c4 in u = (q - home) / (half travel)."""

    straightness_x_m: list[float] = param([], "m", "shift along x as the stage moves: coefficients c0..c4 of "
                                          "u^0..u^4, u = (q - home)/(half travel) (not on an x stage)")
    straightness_y_m: list[float] = param([], "m", "shift along y: coefficients c0..c4 (not on a y stage)")
    straightness_z_m: list[float] = param([], "m", "shift along z: coefficients c0..c4 (not on a z stage)")
    angle_x_rad: list[float] = param([], "rad", "tilt about x through the carriage's guide: coefficients c0..c4 "
                                     "(pitch on a y or z stage, roll on an x stage)")
    angle_y_rad: list[float] = param([], "rad", "tilt about y: coefficients c0..c4")
    angle_z_rad: list[float] = param([], "rad", "tilt about z: coefficients c0..c4 (yaw on an x or y stage)")

    def terms(self) -> list[tuple[str, str, list[float]]]:
        """The errors that are on: (kind 'slide' or 'hinge', world axis, coefficients)."""
        out = []
        for axis in "xyz":
            for kind, field in (("slide", f"straightness_{axis}_m"), ("hinge", f"angle_{axis}_rad")):
                c = list(getattr(self, field))
                if any(v != 0.0 for v in c):
                    out.append((kind, axis, c))
        return out

    @property
    def on(self) -> bool:
        return bool(self.terms())


def polycoef(coefficients: list[float], half_travel: float) -> list[float]:
    """MuJoCo's joint-equality coefficients (in q - home) of e(u) = sum c_k u^k, u = (q - home)/H."""
    c = list(coefficients) + [0.0] * (MAX_COEFFICIENTS - len(coefficients))
    return [c[k] / half_travel ** k for k in range(MAX_COEFFICIENTS)]


def value(coefficients: list[float], u: float) -> float:
    """e(u) [m or rad]."""
    return sum(c * u ** k for k, c in enumerate(coefficients))
