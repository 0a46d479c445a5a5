"""Adhesion laws that depend on the gap: van der Waals, capillary and electrostatic (issue 18).

These are an alternative to MuJoCo's pair adhesion (layout.parts.pull_off_n, adhesion_range_m: a
constant pull within a range, split over the contact points), which stays the shipped scenarios'
explicitly chosen model. A pair uses one of the two: the laws act on a pair whose constants here
are not all zero (layout.adhesion.<pair>), and such a pair must have no pull_off_n (plant/layout.py
checks it). With every constant at its default of 0 nothing here is built or run.

Pairs (named like the contact monitors) and their geometry:

  tip_wafer      sphere on plane: the probe tip (radius layout.tool.tip_radius_m, or radius_m) on the
                 wafer; gap and normal from MuJoCo's geom-distance and geom-normal sensors (the gap is
                 the sensor behind the tip_gap column)
  finger_left,   box face on box face: the handled part's face towards the finger pad, the
  finger_right,  wafer surface or the tray top; its roughness is a grid of asperities (below), each
  part_wafer,    at its own gap from the other box's face (exact for MuJoCo's boxes: a tilted part
  part_tray      touches with an edge's or a corner's asperities only, nothing is split by hand)

The laws, for a gap d [m] (negative: penetration) and an attracting force > 0 [N]:

- van der Waals, sphere (radius R) on plane: F = A*R / (6*d^2) for d >= D0 and its contact value
  A*R / (6*D0^2) for d < D0 (Hamaker constant A [J] of the material pair, cut-off D0 ~ 0.4 nm).
  Israelachvili, Intermolecular and Surface Forces, 3rd ed. (2011), ch. 13 (sphere-flat, Derjaguin)
  and the cut-off distance 0.165 nm..0.4 nm of its sec. 13.7; SPEC sec. 7.
- Roughness of a part's flat face: the face touches through asperities, hemispherical caps of
  radius r standing on a square grid of areal density n [1/m^2] that spans the face edge to edge
  (sqrt(n)*side + 1 per side, at most MAX_SIDE), all of the same height; each asperity is a
  sphere-plane contact of its own gap (the Greenwood-Williamson picture of a rough contact with
  equal summits: Greenwood & Williamson, Proc. R. Soc. A 295 (1966) 300; asperity-controlled vdW
  adhesion: Rabinovich et al., J. Colloid Interface Sci. 232 (2000) 10). A face on a face pulls
  N_face * A*r/(6*D0^2), an edge N_side times the single asperity, a corner once. With r = 1 um,
  n = 1e9 /m^2 and A = 1e-19 J a 300 um cube's face holds 100 asperities: ~10 uN, inside the
  micronewtons-to-a-millinewton measured for 100-500 um parts (Fearing, "Survey of sticking effects
  for micro parts handling", IROS 1995).
- Capillary: at relative humidity RH the Kelvin radius r_K = gamma*V_m / (R_gas*T*ln(1/RH))
  (water: ~0.5 nm at 40 %); a meniscus condenses when the gap falls below D_c = 2*r_K*cos(theta)
  (Israelachvili ch. 17.8). Formed, it keeps the volume it has at contact in equilibrium with the
  vapour, V = pi*R*D_c^2 (the Kelvin meniscus around a sphere on a plane, neck radius^2 =
  2*R*D_c), and between contact and rupture pulls F = 4*pi*gamma*R*cos(theta) / (1 + d/d_sp) with
  d_sp = -d/2 + sqrt(d^2/4 + V/(2*pi*R)) (constant-volume sphere-plate bridge: Rabinovich,
  Esayanur & Moudgil, Langmuir 21 (2005) 10992, its first term), so the pull-off at contact is
  4*pi*gamma*R*cos(theta); it breaks at the rupture distance d_rup = (1 + theta/2)*V^(1/3) (Lian,
  Thornton & Adams, J. Colloid Interface Sci. 161 (1993) 138). Below the threshold RH
  (capillary_min_relative_humidity) no meniscus forms. Each asperity of a face has its own meniscus.
- Electrostatic, sphere on plane at potential difference U: F = pi*eps0*U^2*R^2 / (d*(d + R)),
  which is pi*eps0*R*U^2/d for d << R and the image-charge force pi*eps0*R^2*U^2/d^2 of a sphere
  of charge 4*pi*eps0*R*U for d >> R (Hudlet, Saint Jean, Guthmann & Berger, Eur. Phys. J. B 2
  (1998) 5, their sphere model); d is held at D0 below D0. A face: each asperity's cell of area
  1/n is a parallel plate at the asperities' standoff r: eps0*U^2/(2*n*(max(d, 0) + r)^2).

Every force acts along the pair's normal on both bodies, equal and opposite, at the asperity's (the
tip's nearest) point: loop.py calls apply() before each physics step, which writes it into
xfrc_applied (force and torque about each body's centre of mass) from the geometry MuJoCo computed
for the step before (the same state the contact monitors read). No force acts beyond max_range_m.

Snap-in and pull-off (metrics contacts.<pair>.snap_in_gap_m, .pull_off_force_n) are read from the
simulated motion and from the force path's own spring, never from the laws (issue 29). The force path
(pair_record, force_path) is the sprung slide joint of the body that carries the tip, the one along the
approach (the compliant gripper's flexure; tests/test_adhesion.py's bench spring): MuJoCo's stiffness of
that joint, its position from a jointpos sensor on it, and the body it hangs from (the support: what the
drive moves). A pair whose first body has no such joint (a rigid tool, the handled part's faces, which
hang from no spring of their own) has no snap-in (null), and its pull-off falls back to the laws' side
(below).

- Snap-in. A tip on a path of stiffness k follows its support quasi-statically, its gap closing
  k/(k - G(d)) times as fast as the support's (G = -dF/dd, the adhesion's gradient): where G reaches k
  the equilibrium is lost and the tip jumps to contact ahead of its support (SPEC sec. 8). The kernel
  measures, every step, the gap's closing speed (the gap sensor's change) and the support's closing
  speed towards the other body (its position relative to the other body along the pair's normal, from
  MuJoCo's body positions), both over the same step. The jump starts where the tip closes more than
  SNAP_RATIO (10) times as fast as its support while the support closes (interpolated between the two
  steps' middle gaps); it counts when the tip then reaches contact (d <= D0) with the ratio above
  SNAP_RATIO all the way (it fell back: no jump, the candidate is dropped). snap_in_gap_m is the first
  such gap. Why 10: quasi-statically the ratio is k/(k - G), so 10 is where the path's net stiffness
  k - G has fallen to a tenth of k: for van der Waals (1 - 1/10)^(-1/3) = 1.036 times the gap where
  G = k, the criterion's own bias (5 would read 7.7 % early). A finite approach speed reads later: the
  tip lags its equilibrium near the fold, by an amount that grows with the speed (docs/adhesion.md
  gives the bench's gaps against the speed on the gantry's flexure, 50 N/m and 40 mg: +1.3 % at
  1 nm/s, -1.6 % at 3 nm/s, -8 % at 10 nm/s, -40 % at 0.1 um/s, and no jump at all from 1 um/s on,
  as at the 33 um/s of a force-controlled touch-down, whose tip closes only ~3 % faster than its
  support: there snap_in_gap_m is null). snap_in_support_speed_m_per_s is the support's speed where
  the jump began. A declared stiffness (path_stiffness_n_per_m) does not enter: it is the
  prediction's (snap_in, `microrobot analyze`).
- Pull-off. The path's tension pulling the tip away from the other body, stiffness x (position - its
  rest position with nothing touching: the springref plus the weight it carries over k), every step.
  A contact episode begins at d <= D0 and ends when the pair's adhesion fell below LET_GO_FRACTION of
  its largest (a release, counted in releases); its pull-off is the largest tension the path carried
  while the tip was in contact (d <= D0: within the cut-off, where MuJoCo's contact or the adhesion
  alone holds it), counted only if the path was in tension at the last such step (the contact opened
  under a pull; a bounce opens under the path's push and is no pull-off). Quasi-static it is the
  contact value of the laws, exceeded by the force that accelerates the tip out of the cut-off (0.2 %
  on the bench's 1000 N/m at 0.5 um/s); pulled fast the tip leaves with the momentum of the contact's
  spring-back before the path gets there (11 % below at 10 um/s). pull_off_force_n is the largest of
  the run. Without a force path
  the pull-off is the laws' side: the largest adhesion minus MuJoCo's contact force of the episode.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.schema.params import ScenarioError, param, section
from microrobot.schema.records import ColumnSpec, array_field

EPS0 = 8.8541878128e-12  # F/m
R_GAS = 8.314462618  # J/(mol*K)
MAX_SIDE = 32  # asperities per side of a face grid at most
MAX_ASPERITIES = MAX_SIDE * MAX_SIDE
SPHERE, FACE = 0, 1  # AdhesionPairRecord.mode
SNAP_RANGE_M = 1e-5  # a jump starting farther than this is no snap-in (a move)
SNAP_RATIO = 10.0  # snap-in: the tip closes more than this many times as fast as its support (module doc)
LET_GO_FRACTION = 0.05

# Pair name -> (mode, geom on the first body, geom on the second, contact monitor whose force is the
# contact's compression): the tip or the part is the first body.
PAIRS = {
    "tip_wafer": (SPHERE, "tip", "wafer", "tip_wafer"),
    "finger_left": (FACE, "part", "finger_left", "part_finger_left"),
    "finger_right": (FACE, "part", "finger_right", "part_finger_right"),
    "part_wafer": (FACE, "part", "wafer_surface", "part_wafer"),
    "part_tray": (FACE, "part", "parts_tray", "part_tray"),
}
# The MuJoCo pair adhesion (layout.parts.pull_off_n field) a pair of the laws replaces.
PULL_OFF_KEY = {"finger_left": "finger_left", "finger_right": "finger_right", "part_wafer": "wafer",
                "part_tray": "tray"}


# --- the laws (pure functions of the gap) ------------------------------------------------------


@numba.njit(cache=True)
def vdw_sphere_plane(d: float, hamaker_j: float, radius_m: float, cutoff_m: float) -> float:
    """van der Waals sphere-plane attraction [N]: A*R/(6*d^2) for d >= D0, A*R/(6*D0^2) below
    (Israelachvili 2011, ch. 13; module doc)."""
    dc = d if d > cutoff_m else cutoff_m
    return hamaker_j * radius_m / (6.0 * dc * dc)


@numba.njit(cache=True)
def vdw_gradient(d: float, hamaker_j: float, radius_m: float, cutoff_m: float) -> float:
    """-dF/dd of vdw_sphere_plane [N/m]: A*R/(3*d^3) beyond the cut-off, 0 within it."""
    if d <= cutoff_m:
        return 0.0
    return hamaker_j * radius_m / (3.0 * d * d * d)


def vdw_snap_in_gap(hamaker_j: float, radius_m: float, stiffness_n_per_m: float) -> float:
    """Where A*R/(3*d^3) equals the force path's stiffness k: d = (A*R/(3*k))^(1/3) [m] (SPEC sec. 8)."""
    return (hamaker_j * radius_m / (3.0 * stiffness_n_per_m)) ** (1.0 / 3.0)


def kelvin_radius(relative_humidity: float, surface_tension_n_per_m: float, molar_volume_m3_per_mol: float,
                  temperature_k: float) -> float:
    """Kelvin radius gamma*V_m/(R_gas*T*ln(1/RH)) [m] (Israelachvili ch. 17.8); 0 at RH = 0."""
    if relative_humidity <= 0.0:
        return 0.0
    return surface_tension_n_per_m * molar_volume_m3_per_mol / (R_GAS * temperature_k
                                                                 * math.log(1.0 / relative_humidity))


def condensation_distance(r_kelvin_m: float, contact_angle_rad: float) -> float:
    """Gap below which a meniscus condenses: 2*r_K*cos(theta) [m]."""
    return 2.0 * r_kelvin_m * math.cos(contact_angle_rad)


def meniscus_volume(radius_m: float, condensation_m: float) -> float:
    """The meniscus's volume at contact in equilibrium with the vapour, pi*R*D_c^2 [m^3] (module doc)."""
    return math.pi * radius_m * condensation_m * condensation_m


def rupture_distance(volume_m3: float, contact_angle_rad: float) -> float:
    """(1 + theta/2)*V^(1/3) [m] (Lian, Thornton & Adams 1993)."""
    return (1.0 + 0.5 * contact_angle_rad) * volume_m3 ** (1.0 / 3.0)


@numba.njit(cache=True)
def capillary_sphere_plane(d: float, surface_tension_n_per_m: float, cos_theta: float, radius_m: float,
                           volume_m3: float) -> float:
    """The constant-volume meniscus's pull [N]: 4*pi*gamma*R*cos(theta)/(1 + d/d_sp) (Rabinovich et al.
    2005; d < 0 counts as contact). The caller decides whether a meniscus exists (module doc)."""
    f0 = 4.0 * math.pi * surface_tension_n_per_m * radius_m * cos_theta
    if d <= 0.0:
        return f0
    b = volume_m3 / (2.0 * math.pi * radius_m)
    d_sp = b / (math.sqrt(0.25 * d * d + b) + 0.5 * d)
    return f0 / (1.0 + d / d_sp)


@numba.njit(cache=True)
def electrostatic_sphere_plane(d: float, radius_m: float, potential_v: float, cutoff_m: float) -> float:
    """pi*eps0*U^2*R^2/(d*(d + R)) [N] (Hudlet et al. 1998): pi*eps0*R*U^2/d for d << R, the image
    charge's pi*eps0*R^2*U^2/d^2 for d >> R; d held at D0 below D0."""
    dc = d if d > cutoff_m else cutoff_m
    return math.pi * EPS0 * potential_v * potential_v * radius_m * radius_m / (dc * (dc + radius_m))


@numba.njit(cache=True)
def electrostatic_cell(d: float, cell_area_m2: float, standoff_m: float, potential_v: float) -> float:
    """A face's cell as a parallel plate at the asperities' standoff: eps0*a*U^2/(2*(max(d,0) + s)^2) [N]."""
    g = (d if d > 0.0 else 0.0) + standoff_m
    return EPS0 * cell_area_m2 * potential_v * potential_v / (2.0 * g * g)


def grid_side(side_m: float, density_per_m2: float) -> int:
    """Asperities along a face side of length side_m: sqrt(n)*side + 1, at least 2, at most MAX_SIDE."""
    return int(min(MAX_SIDE, max(2, 1 + round(side_m * math.sqrt(density_per_m2)))))


def approach_gradient(d: float, rec: AdhesionPairRecord, asperities: float = 1.0) -> float:
    """The laws' gradient -dF/dd [N/m] at gap d on an approach (no meniscus yet): the negative stiffness
    the adhesion puts in parallel with the force path. rec: a pair record (pair_record); asperities: how
    many of them (a face's, all at the same gap; 1 for the tip)."""
    g = vdw_gradient(d, rec.hamaker_j, rec.radius_m, rec.cutoff_m) if rec.hamaker_j > 0 else 0.0
    if rec.potential_v != 0.0 and d > rec.cutoff_m:
        if rec.mode == SPHERE:
            r = rec.radius_m
            g += math.pi * EPS0 * rec.potential_v ** 2 * r * r * (2 * d + r) / (d * d * (d + r) ** 2)
        else:
            g += EPS0 * rec.cell_area_m2 * rec.potential_v ** 2 / (d + rec.radius_m) ** 3
    return g * asperities


def snap_in(rec: AdhesionPairRecord, stiffness_n_per_m: float, asperities: float = 1.0) -> tuple[float | None, str]:
    """Where an approach on a force path of stiffness k would jump to contact, predicted from the laws (pure;
    `microrobot analyze`; the metric snap_in_gap_m is measured from the motion instead, module doc): the largest gap
    at which approach_gradient reaches k, or the condensation distance if a meniscus forms first (its force
    appears at once: an infinite gradient). Returns (gap [m] or None: the path is stiffer than every
    gradient down to D0, what sets it)."""
    lo, hi = rec.cutoff_m, SNAP_RANGE_M
    best, why = None, ""
    if approach_gradient(lo * (1 + 1e-9), rec, asperities) >= stiffness_n_per_m:
        if approach_gradient(hi, rec, asperities) >= stiffness_n_per_m:
            best, why = hi, "gradient above the path's stiffness already at SNAP_RANGE_M"
        else:
            a, b = lo * (1 + 1e-9), hi
            for _ in range(200):  # the gradients fall monotonically with the gap: bisection
                m = math.sqrt(a * b)
                if approach_gradient(m, rec, asperities) >= stiffness_n_per_m:
                    a = m
                else:
                    b = m
            best, why = a, "gradient = path stiffness"
    if rec.condensation_m > 0 and (best is None or rec.condensation_m > best):
        best, why = rec.condensation_m, "meniscus condenses (2 r_K cos theta)"
    return best, why


# --- layout keys ----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class AdhesionPairParams:
    """The adhesion laws of one pair (module doc); all 0: the pair has none."""

    hamaker_j: float = param(0.0, "J", "Hamaker constant of the pair's materials (van der Waals; ~1e-19 for "
                             "silicon or oxides in air, Israelachvili ch. 13; 0: none)", "nonnegative")
    cutoff_m: float = param(0.4e-9, "m", "van der Waals cut-off distance D0: the force's contact value is its "
                            "value at D0 (0.165-0.4 nm, Israelachvili sec. 13.7)", "positive")
    radius_m: float = param(0.0, "m", "tip_wafer: the sphere's radius in the laws (0: layout.tool.tip_radius_m)",
                            "nonnegative")
    asperity_radius_m: float = param(1e-6, "m", "a face pair: radius of the roughness asperities (their "
                                     "standoff for the electrostatic cells)", "positive")
    asperity_density_per_m2: float = param(1e9, "1/m^2", "a face pair: asperities per area of the part's face "
                                           f"(a grid edge to edge; at most {MAX_SIDE} per side)", "positive")
    surface_tension_n_per_m: float = param(0.0, "N/m", "surface tension of the condensing liquid (water: "
                                           "0.073; 0: no capillary force)", "nonnegative")
    contact_angle_rad: float = param(0.0, "rad", "liquid contact angle on the surfaces (below pi/2: wetting)",
                                     "nonnegative")
    potential_v: float = param(0.0, "V", "potential difference between the two bodies (electrostatic; 0: none)")
    path_stiffness_n_per_m: float = param(0.0, "N/m", "the stiffness `microrobot analyze` predicts the snap-in "
                                          "with (0: from the layout: the gripper's flexure along the approach, a "
                                          "fingertip's flexure for a finger pair, else the tip contact's stiffness); "
                                          "the measured snap_in_gap_m does not use it", "nonnegative")

    @property
    def on(self) -> bool:
        return self.hamaker_j > 0 or self.surface_tension_n_per_m > 0 or self.potential_v != 0


@dataclasses.dataclass(frozen=True)
class AdhesionParams:
    """Gap-dependent adhesion laws (physics/adhesion.py), per pair; off by default (MuJoCo's pair
    adhesion, layout.parts.pull_off_n, is the model then)."""

    relative_humidity: float = param(0.0, "-", "relative humidity of the air, 0..1 (capillary condensation)",
                                     "nonnegative")
    capillary_min_relative_humidity: float = param(0.2, "-", "below this relative humidity no meniscus forms "
                                                   "(the onset of capillary adhesion on hydrophilic surfaces, "
                                                   "~0.1-0.4: Xiao & Qian, Langmuir 16 (2000) 8153)", "fraction")
    temperature_k: float = param(293.15, "K", "air temperature (Kelvin radius)", "positive")
    molar_volume_m3_per_mol: float = param(1.8e-5, "m^3/mol", "molar volume of the condensing liquid (water)",
                                           "positive")
    max_range_m: float = param(1e-3, "m", "no adhesion force acts beyond this gap", "positive")
    tip_wafer: AdhesionPairParams = section(AdhesionPairParams, "probe tip on the wafer (sphere on plane)")
    finger_left: AdhesionPairParams = section(AdhesionPairParams, "handled part on the left finger (faces)")
    finger_right: AdhesionPairParams = section(AdhesionPairParams, "handled part on the right finger (faces)")
    part_wafer: AdhesionPairParams = section(AdhesionPairParams, "handled part on the wafer surface (faces)")
    part_tray: AdhesionPairParams = section(AdhesionPairParams, "handled part on the parts tray (faces)")

    def pairs(self) -> dict[str, AdhesionPairParams]:
        """The pairs whose laws are on, by name (PAIRS order)."""
        return {n: getattr(self, n) for n in PAIRS if getattr(self, n).on}


def check(adhesion: AdhesionParams, pull_off, has_parts: bool, origin) -> None:
    """Checks across keys (plant/layout.py check): RH below 1, a wetting contact angle, one adhesion
    model per pair, face pairs only where there are parts."""
    k = "layout.adhesion.relative_humidity"
    if not 0.0 <= adhesion.relative_humidity < 1.0:
        raise ScenarioError(origin(k), k, "a relative humidity in [0, 1) (at 1 the Kelvin radius is infinite)",
                            adhesion.relative_humidity)
    for name, p in adhesion.pairs().items():
        key = f"layout.adhesion.{name}"
        if not p.contact_angle_rad < math.pi / 2:
            raise ScenarioError(origin(key + ".contact_angle_rad"), key + ".contact_angle_rad",
                                "a contact angle in [0, pi/2) (a wetting liquid: cos(theta) > 0)", p.contact_angle_rad)
        if PAIRS[name][0] == FACE and not has_parts:
            raise ScenarioError(origin(key), key, "a pair of the handled part only in a layout with parts "
                                "(layout.parts.rows * cols > 0)", name)
        if name in PULL_OFF_KEY and getattr(pull_off, PULL_OFF_KEY[name]) > 0:
            pk = f"layout.parts.pull_off_n.{PULL_OFF_KEY[name]}"
            raise ScenarioError(origin(pk), pk, f"0 when layout.adhesion.{name} sets adhesion laws (one adhesion "
                                "model per pair)", getattr(pull_off, PULL_OFF_KEY[name]))


# --- the kernel record ----------------------------------------------------------------------------


@dataclasses.dataclass
class AdhesionPairRecord:
    """Kernel record of one pair's adhesion laws (module doc). Forces attract when > 0 [N]."""

    mode: int = SPHERE
    geom1: int = 0  # the tip or the part
    geom2: int = 0  # the wafer, the wafer surface, the tray, a finger pad
    body1: int = 0
    body2: int = 0
    gap_adr: int = -1  # SPHERE: sensordata address of the geom-distance sensor
    normal_adr: int = -1  # SPHERE: of the geom-normal sensor (from geom1 towards geom2)
    monitor: int = -1  # the contact monitor of the pair (its force: the contact's compression)
    hamaker_j: float = 0.0
    cutoff_m: float = 0.4e-9
    radius_m: float = 0.0  # SPHERE: the sphere's; FACE: the asperities'
    cell_area_m2: float = 0.0  # FACE: 1 / asperity density
    sqrt_density: float = 0.0  # FACE: sqrt(asperity density) [1/m]
    gamma: float = 0.0  # surface tension [N/m]
    theta: float = 0.0
    cos_theta: float = 1.0
    condensation_m: float = 0.0  # D_c (0: no capillary)
    volume_m3: float = 0.0  # one meniscus's
    rupture_m: float = 0.0
    potential_v: float = 0.0
    max_range_m: float = 1e-3
    # outputs of the latest step
    gap_m: float = 0.0  # the pair's smallest gap [m]
    f_vdw_n: float = 0.0
    f_capillary_n: float = 0.0
    f_electrostatic_n: float = 0.0
    f_total_n: float = 0.0
    tension_n: float = 0.0  # the force path's tension (> 0: pulls the tip away; no path: adhesion - contact force)
    asperities: float = 0.0  # FACE: asperities facing the other surface
    menisci: float = 0.0
    # the force path (module doc; force_path): -1, none
    support_body: int = -1  # the body the path hangs from (what the drive moves)
    path_adr: int = -1  # sensordata address of the jointpos sensor of the path's joint
    path_k: float = 0.0  # MuJoCo's stiffness of that joint [N/m]
    path_sign: float = 1.0  # +1: the joint's positive direction points at the other body
    path_rest: float = 0.0  # the joint's position at rest with nothing touching
    # snap-in, measured from the motion
    gap_prev_m: float = -1.0  # the gap the step before (-1: none yet)
    h1_s: float = 0.0  # the step lengths of the last two calls (the state read spans the older one)
    h2_s: float = 0.0
    support_prev: np.ndarray = array_field((3,), "the support minus the other body's position, the step before [m]")
    v_tip_m_per_s: float = 0.0  # the gap's closing speed
    v_support_m_per_s: float = 0.0  # the support's closing speed towards the other body, along the normal
    ratio_prev: float = 0.0  # v_tip / v_support the step before (0: none), at the gap mid_prev_m
    mid_prev_m: float = -1.0
    snap_candidate_m: float = -1.0  # where the ratio passed SNAP_RATIO on this approach (-1: none)
    candidate_speed_m_per_s: float = 0.0  # the support's closing speed there
    snap_in_gap_m: float = -1.0  # the first snap-in's (-1: none)
    snap_in_support_speed_m_per_s: float = -1.0  # the support's closing speed where it began
    snaps: float = 0.0
    # pull-off, the path's tension
    in_episode: int = 0
    episode_tension_n: float = 0.0  # no path: the largest adhesion - contact force of the episode
    episode_force_n: float = 0.0  # the largest adhesion of the episode (the let-go test)
    held: int = 0  # the episode has a step in contact (d <= D0) with the path's tension read
    held_max_n: float = 0.0  # the largest path tension in contact
    held_last_n: float = 0.0  # the path tension at the latest step in contact
    pull_off_force_n: float = -1.0  # the largest of the run (-1: none)
    releases: float = 0.0
    meniscus: np.ndarray = array_field((MAX_ASPERITIES,), "1 where an asperity's (the sphere's: [0]) meniscus stands")


# Its columns (kernel/columns.py): per pair, per law, the force on the tip or the part [N], attracting > 0.
LAW_FIELDS = (("vdw", "f_vdw_n", "van der Waals"), ("capillary", "f_capillary_n", "capillary"),
              ("electrostatic", "f_electrostatic_n", "electrostatic"))
ADHESION_COLUMNS = tuple(
    ColumnSpec(f"f_adh_{pair}_{law}", "N", field, f"{pair.replace('_', '-')} {words} adhesion (attracting > 0; "
               "physics/adhesion.py)", "force", pair, "layout.adhesion laws on the pair")
    for pair in PAIRS for law, field, words in LAW_FIELDS)
ADHESION_GAP_COLUMNS = tuple(
    ColumnSpec(f"adh_gap_{pair}", "m", "gap_m", f"{pair.replace('_', '-')} smallest asperity gap (negative: "
               "penetration)", "gap", pair, "layout.adhesion laws on a face pair")
    for pair, (mode, *_) in PAIRS.items() if mode == FACE)


def pair_stiffness(name: str, layout) -> float:
    """The force path's stiffness of pair `name` from the layout [N/m] (AdhesionPairParams.path_stiffness_n_per_m)."""
    t = layout.tool
    if name.startswith("finger") and t.finger_stiffness_n_per_m > 0:
        return t.finger_stiffness_n_per_m
    if t.kind == "gripper" and t.stiffness_n_per_m > 0:
        return t.stiffness_n_per_m
    return layout.contact.stiffness_n_per_m


def force_path(model, geom1: int, geom2: int) -> tuple[int, int, float, float]:
    """The force path that carries geom1 towards geom2 (module doc): on the first body from geom1's up that has
    joints (a body without joints is welded to its parent), the sprung slide joint most nearly along the
    direction from geom1 to geom2 (within 25 degrees), and the body it hangs from. Returns (joint id, support
    body, sign: +1 where the joint's positive direction points at geom2, rest position: springref + the
    subtree's weight along the axis / k); joint -1 where there is none (that body's joints have no such slide,
    or it is free: the handled part)."""
    import mujoco  # here: validating a scenario reads this module's parameters without loading MuJoCo

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fromto = np.zeros(6)
    dist = mujoco.mj_geomDistance(model, data, geom1, geom2, 10.0, fromto)
    n = fromto[3:] - fromto[:3]
    if dist < 0:
        n = -n
    norm = float(np.linalg.norm(n))
    if norm == 0.0:
        return -1, -1, 1.0, 0.0
    n = n / norm
    b = int(model.geom_bodyid[geom1])
    while b > 0 and model.body_jntnum[b] == 0:
        b = int(model.body_parentid[b])
    if b <= 0:
        return -1, -1, 1.0, 0.0
    best, best_dot = -1, math.cos(math.radians(25.0))
    for j in range(int(model.body_jntadr[b]), int(model.body_jntadr[b] + model.body_jntnum[b])):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return -1, -1, 1.0, 0.0
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and model.jnt_stiffness[j] > 0:
            dot = float(np.dot(data.xaxis[j], n))
            if abs(dot) > best_dot:
                best, best_dot, sign = j, abs(dot), (1.0 if dot > 0 else -1.0)
    if best < 0:
        return -1, -1, 1.0, 0.0
    k = float(model.jnt_stiffness[best])
    rest = float(model.qpos_spring[model.jnt_qposadr[best]]) + float(model.body_subtreemass[b]) * float(
        np.dot(model.opt.gravity, data.xaxis[best])) / k
    return best, int(model.body_parentid[b]), sign, rest


def pair_record(name: str, p: AdhesionPairParams, a: AdhesionParams, model, monitor_names, tip_radius_m: float,
                gap_adr: int, normal_adr: int, path_stiffness_n_per_m: float = 0.0) -> AdhesionPairRecord:
    """Pair `name`'s kernel record in compiled `model` (geom and body ids, the capillary's constants, the force
    path of a sphere pair: force_path, read through a jointpos sensor on its joint). path_stiffness_n_per_m, a
    declared stiffness, is not used: the metrics are measured (module doc; callers pass it for the prediction,
    snap_in)."""
    import mujoco  # (as force_path)

    mode, g1, g2, monitor = PAIRS[name]
    r = (p.radius_m or tip_radius_m) if mode == SPHERE else p.asperity_radius_m
    rec = AdhesionPairRecord(
        mode=mode, geom1=model.geom(g1).id, geom2=model.geom(g2).id, gap_adr=gap_adr, normal_adr=normal_adr,
        monitor=monitor_names.index(monitor) if monitor in monitor_names else -1, hamaker_j=p.hamaker_j,
        cutoff_m=p.cutoff_m, radius_m=r, cell_area_m2=1.0 / p.asperity_density_per_m2,
        sqrt_density=math.sqrt(p.asperity_density_per_m2), gamma=p.surface_tension_n_per_m,
        theta=p.contact_angle_rad, cos_theta=math.cos(p.contact_angle_rad), potential_v=p.potential_v,
        max_range_m=a.max_range_m)
    rec.body1, rec.body2 = int(model.geom_bodyid[rec.geom1]), int(model.geom_bodyid[rec.geom2])
    if mode == SPHERE:
        joint, support, sign, rest = force_path(model, rec.geom1, rec.geom2)
        adr = [int(model.sensor_adr[i]) for i in range(model.nsensor)
               if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_JOINTPOS and model.sensor_objid[i] == joint]
        if joint >= 0 and adr:
            rec.support_body, rec.path_adr, rec.path_k = support, adr[0], float(model.jnt_stiffness[joint])
            rec.path_sign, rec.path_rest = sign, rest
    if p.surface_tension_n_per_m > 0 and a.relative_humidity >= a.capillary_min_relative_humidity \
            and a.relative_humidity > 0:
        rk = kelvin_radius(a.relative_humidity, p.surface_tension_n_per_m, a.molar_volume_m3_per_mol,
                           a.temperature_k)
        rec.condensation_m = condensation_distance(rk, p.contact_angle_rad)
        rec.volume_m3 = meniscus_volume(r, rec.condensation_m)
        rec.rupture_m = rupture_distance(rec.volume_m3, p.contact_angle_rad)
    return rec


# --- the per-step force -----------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _laws(c, i: int, d: float, sphere: bool):
    """The three laws at gap d for asperity (or sphere) i; updates its meniscus. (vdw, capillary, el) [N]."""
    if d > c.max_range_m:
        c.meniscus[i] = 0.0
        return 0.0, 0.0, 0.0
    fv = vdw_sphere_plane(d, c.hamaker_j, c.radius_m, c.cutoff_m) if c.hamaker_j > 0.0 else 0.0
    fc = 0.0
    if c.condensation_m > 0.0:
        if c.meniscus[i] == 0.0 and d < c.condensation_m:
            c.meniscus[i] = 1.0
        elif c.meniscus[i] != 0.0 and d > c.rupture_m:
            c.meniscus[i] = 0.0
        if c.meniscus[i] != 0.0:  # measured from contact, at the cut-off distance D0 as for the other laws
            fc = capillary_sphere_plane(d - c.cutoff_m, c.gamma, c.cos_theta, c.radius_m, c.volume_m3)
    fe = 0.0
    if c.potential_v != 0.0:
        if sphere:
            fe = electrostatic_sphere_plane(d, c.radius_m, c.potential_v, c.cutoff_m)
        else:
            fe = electrostatic_cell(d, c.cell_area_m2, c.radius_m, c.potential_v)
    return fv, fc, fe


@numba.njit(cache=True, inline="always")
def _push(xfrc, xipos, body1, body2, px, py, pz, fx, fy, fz):
    """Force (fx, fy, fz) on body1 at point p, its opposite on body2 (xfrc_applied: force and torque
    about each body's centre of mass, world frame)."""
    _push_one(xfrc, xipos, body1, px, py, pz, fx, fy, fz)
    _push_one(xfrc, xipos, body2, px, py, pz, -fx, -fy, -fz)


@numba.njit(cache=True, inline="always")
def _push_one(xfrc, xipos, b, px, py, pz, gx, gy, gz):
    if b == 0:  # the world takes what it is given
        return
    rx, ry, rz = px - xipos[b, 0], py - xipos[b, 1], pz - xipos[b, 2]
    xfrc[b, 0] += gx
    xfrc[b, 1] += gy
    xfrc[b, 2] += gz
    xfrc[b, 3] += ry * gz - rz * gy
    xfrc[b, 4] += rz * gx - rx * gz
    xfrc[b, 5] += rx * gy - ry * gx


@numba.njit(cache=True)
def _face(c, xfrc, geom_xpos, geom_xmat, geom_size, xipos):
    """A face pair's asperity grid (module doc): sums (vdw, capillary, el) and applies them."""
    g1, g2 = c.geom1, c.geom2
    # The other box's face towards the part: the local axis along which the part's centre lies
    # farthest out, relative to the half size.
    best, k2, s2 = -1.0, 0, 1.0
    for k in range(3):
        o = 0.0
        for r in range(3):
            o += geom_xmat[g2, 3 * r + k] * (geom_xpos[g1, r] - geom_xpos[g2, r])
        q = abs(o) / geom_size[g2, k]
        if q > best:
            best, k2, s2 = q, k, (1.0 if o >= 0.0 else -1.0)
    nx, ny, nz = s2 * geom_xmat[g2, k2], s2 * geom_xmat[g2, 3 + k2], s2 * geom_xmat[g2, 6 + k2]
    h2 = geom_size[g2, k2]
    ox, oy, oz = geom_xpos[g2, 0] + nx * h2, geom_xpos[g2, 1] + ny * h2, geom_xpos[g2, 2] + nz * h2
    # Farther than max_range_m everywhere (the part's centre above the plane minus its half extent along
    # n): nothing to sum, no meniscus stands.
    reach = 0.0
    for k in range(3):
        reach += abs(geom_xmat[g1, k] * nx + geom_xmat[g1, 3 + k] * ny + geom_xmat[g1, 6 + k] * nz) * geom_size[g1, k]
    bound = nx * (geom_xpos[g1, 0] - ox) + ny * (geom_xpos[g1, 1] - oy) + nz * (geom_xpos[g1, 2] - oz) - reach
    if bound > c.max_range_m:
        if c.menisci > 0.0:
            c.meniscus[:] = 0.0
        c.asperities, c.menisci, c.gap_m = 0.0, 0.0, bound
        return 0.0, 0.0, 0.0
    # The part's face towards it: the local axis most anti-parallel to n.
    best, k1, s1 = -1.0, 0, 1.0
    for k in range(3):
        dn = geom_xmat[g1, k] * nx + geom_xmat[g1, 3 + k] * ny + geom_xmat[g1, 6 + k] * nz
        if abs(dn) > best:
            best, k1, s1 = abs(dn), k, (-1.0 if dn >= 0.0 else 1.0)
    ku, kw = (k1 + 1) % 3, (k1 + 2) % 3
    hu, hw = geom_size[g1, ku], geom_size[g1, kw]
    nu = min(MAX_SIDE, max(2, 1 + int(round(2.0 * hu * c.sqrt_density))))
    nw = min(MAX_SIDE, max(2, 1 + int(round(2.0 * hw * c.sqrt_density))))
    # the other face's in-plane axes (an asperity counts only over that face)
    ka, kb = (k2 + 1) % 3, (k2 + 2) % 3
    fv_sum = fc_sum = fe_sum = 0.0
    gap = math.inf
    count = 0.0
    menisci = 0.0
    h1 = geom_size[g1, k1]
    cx = geom_xpos[g1, 0] + s1 * h1 * geom_xmat[g1, k1]
    cy = geom_xpos[g1, 1] + s1 * h1 * geom_xmat[g1, 3 + k1]
    cz = geom_xpos[g1, 2] + s1 * h1 * geom_xmat[g1, 6 + k1]
    for i in range(nu):
        u = -hu + 2.0 * hu * i / (nu - 1)
        for j in range(nw):
            w = -hw + 2.0 * hw * j / (nw - 1)
            px = cx + u * geom_xmat[g1, ku] + w * geom_xmat[g1, kw]
            py = cy + u * geom_xmat[g1, 3 + ku] + w * geom_xmat[g1, 3 + kw]
            pz = cz + u * geom_xmat[g1, 6 + ku] + w * geom_xmat[g1, 6 + kw]
            a = i * nw + j
            dx, dy, dz = px - geom_xpos[g2, 0], py - geom_xpos[g2, 1], pz - geom_xpos[g2, 2]
            ea = geom_xmat[g2, ka] * dx + geom_xmat[g2, 3 + ka] * dy + geom_xmat[g2, 6 + ka] * dz
            eb = geom_xmat[g2, kb] * dx + geom_xmat[g2, 3 + kb] * dy + geom_xmat[g2, 6 + kb] * dz
            if abs(ea) > geom_size[g2, ka] or abs(eb) > geom_size[g2, kb]:
                c.meniscus[a] = 0.0
                continue
            d = nx * (px - ox) + ny * (py - oy) + nz * (pz - oz)
            count += 1.0
            if d < gap:
                gap = d
            fv, fc, fe = _laws(c, a, d, False)
            if c.meniscus[a] != 0.0:
                menisci += 1.0
            f = fv + fc + fe
            if f != 0.0:  # towards the other face: -n on the part
                _push(xfrc, xipos, c.body1, c.body2, px, py, pz, -f * nx, -f * ny, -f * nz)
            fv_sum += fv
            fc_sum += fc
            fe_sum += fe
    c.asperities, c.menisci = count, menisci
    c.gap_m = gap if count > 0.0 else c.max_range_m
    return fv_sum, fc_sum, fe_sum


@numba.njit(cache=True)
def apply(pairs, sensordata, contacts, xfrc, geom_xpos, geom_xmat, geom_size, xipos, t: float, h: float) -> None:
    """Every pair's adhesion for the step from t of length h (module doc): xfrc_applied of the pairs'
    bodies is rewritten (zeroed, then the forces summed), the records' outputs and statistics updated."""
    n = pairs.shape[0]
    for p in range(n):
        for q in range(6):
            xfrc[pairs[p].body1, q] = 0.0
            xfrc[pairs[p].body2, q] = 0.0
    for p in range(n):
        c = pairs[p]
        nx, ny, nz = 0.0, 0.0, 0.0
        if c.mode == SPHERE:
            d = sensordata[c.gap_adr]
            nx, ny, nz = sensordata[c.normal_adr], sensordata[c.normal_adr + 1], sensordata[c.normal_adr + 2]
            if d < 0.0:  # MuJoCo's geom normal turns round in penetration: towards the wafer is then -normal
                nx, ny, nz = -nx, -ny, -nz
            fv, fc, fe = _laws(c, 0, d, True)
            c.gap_m, c.asperities, c.menisci = d, 1.0, c.meniscus[0]
            f = fv + fc + fe
            if f != 0.0:
                rg = geom_size[c.geom1, 0]
                g = c.geom1
                _push(xfrc, xipos, c.body1, c.body2, geom_xpos[g, 0] + rg * nx, geom_xpos[g, 1] + rg * ny,
                      geom_xpos[g, 2] + rg * nz, f * nx, f * ny, f * nz)
        else:
            fv, fc, fe = _face(c, xfrc, geom_xpos, geom_xmat, geom_size, xipos)
        c.f_vdw_n, c.f_capillary_n, c.f_electrostatic_n = fv, fc, fe
        f = fv + fc + fe
        c.f_total_n = f
        fcontact = contacts[c.monitor].force_n if c.monitor >= 0 else 0.0
        if c.path_adr >= 0:  # the path's spring: stiffness x deflection from its rest, pulling away > 0
            c.tension_n = c.path_sign * c.path_k * (sensordata[c.path_adr] - c.path_rest)
        else:
            c.tension_n = f - fcontact
        _snap_in(c, xipos, nx, ny, nz, h)
        _pull_off(c)


@numba.njit(cache=True, inline="always")
def _snap_in(c, xipos, nx: float, ny: float, nz: float, h: float) -> None:
    """The jump to contact, from the motion (module doc): the gap's closing speed against the support's."""
    d = c.gap_m
    if c.support_body < 0:
        return
    s, b = c.support_body, c.body2
    sx, sy, sz = xipos[s, 0] - xipos[b, 0], xipos[s, 1] - xipos[b, 1], xipos[s, 2] - xipos[b, 2]
    # The state read now and the one read before are one step apart: the step of two calls ago.
    dt = c.h2_s
    if c.gap_prev_m != -1.0 and dt > 0.0:
        v_tip = (c.gap_prev_m - d) / dt
        v_sup = ((sx - c.support_prev[0]) * nx + (sy - c.support_prev[1]) * ny + (sz - c.support_prev[2]) * nz) / dt
        c.v_tip_m_per_s, c.v_support_m_per_s = v_tip, v_sup
        if d > c.cutoff_m:
            if v_sup > 0.0 and c.gap_prev_m < SNAP_RANGE_M:
                r = v_tip / v_sup
                mid = 0.5 * (c.gap_prev_m + d)
                if r > SNAP_RATIO:
                    if c.snap_candidate_m < 0.0:
                        x = mid  # where the ratio passed SNAP_RATIO, between this step's middle and the one before
                        if c.mid_prev_m > mid and c.ratio_prev < SNAP_RATIO:
                            x = mid + (c.mid_prev_m - mid) * (r - SNAP_RATIO) / (r - c.ratio_prev)
                        c.snap_candidate_m, c.candidate_speed_m_per_s = x, v_sup
                else:
                    c.snap_candidate_m = -1.0  # the tip follows its support again: no jump
                c.ratio_prev, c.mid_prev_m = r, mid
            else:  # the support does not close: no jump judged against it
                c.snap_candidate_m, c.ratio_prev, c.mid_prev_m = -1.0, 0.0, -1.0
        else:
            if c.snap_candidate_m >= 0.0:  # the jump reached contact
                if c.snap_in_gap_m < 0.0:
                    c.snap_in_gap_m = c.snap_candidate_m
                    c.snap_in_support_speed_m_per_s = c.candidate_speed_m_per_s
                c.snaps += 1.0
            c.snap_candidate_m, c.ratio_prev, c.mid_prev_m = -1.0, 0.0, -1.0
    c.gap_prev_m = d
    c.support_prev[0], c.support_prev[1], c.support_prev[2] = sx, sy, sz
    c.h2_s, c.h1_s = c.h1_s, h


@numba.njit(cache=True, inline="always")
def _pull_off(c) -> None:
    """The largest tension the path carried while the contact held, per episode (module doc)."""
    d, f = c.gap_m, c.f_total_n
    if d <= c.cutoff_m:
        if c.in_episode == 0:
            c.in_episode, c.episode_tension_n, c.episode_force_n, c.held = 1, 0.0, 0.0, 0
        if f > c.episode_force_n:
            c.episode_force_n = f
        if c.path_adr >= 0:
            if c.held == 0 or c.tension_n > c.held_max_n:
                c.held_max_n = c.tension_n
            c.held, c.held_last_n = 1, c.tension_n
    if c.in_episode != 0:
        if c.path_adr < 0 and c.tension_n > c.episode_tension_n:
            c.episode_tension_n = c.tension_n
        if d > c.cutoff_m and f < LET_GO_FRACTION * c.episode_force_n:
            if c.path_adr < 0:
                if c.episode_tension_n > c.pull_off_force_n:
                    c.pull_off_force_n = c.episode_tension_n
            elif c.held != 0 and c.held_last_n > 0.0 and c.held_max_n > c.pull_off_force_n:
                c.pull_off_force_n = c.held_max_n
            c.releases += 1.0
            c.in_episode = 0


def summary(c) -> dict[str, float | None]:
    """A pair's metrics (metrics.json contacts.<pair>): snap-in gap and the support's closing speed where the
    jump began, pull-off force (None: none), releases."""
    return {"snap_in_gap_m": float(c["snap_in_gap_m"]) if c["snap_in_gap_m"] >= 0 else None,
            "snap_in_support_speed_m_per_s": float(c["snap_in_support_speed_m_per_s"]) if c["snap_in_gap_m"] >= 0
            else None,
            "pull_off_force_n": float(c["pull_off_force_n"]) if c["pull_off_force_n"] >= 0 else None,
            "releases": float(c["releases"])}
