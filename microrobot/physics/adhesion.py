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

Snap-in and pull-off (metrics contacts.<pair>.snap_in_gap_m, .pull_off_force_n): the approach
jumps to contact where the adhesion's gradient exceeds the force path's stiffness k (the
equilibrium F(d) = k*deflection turns unstable there; SPEC sec. 8). The record takes the gradient
from the force it applied, step to step, (F - F_before)/(d_before - d) while the gap closes (the
gradient at about the step's middle gap), and keeps the gap where it first exceeds k (interpolated
between the two steps' middles); that gap becomes snap_in_gap_m when the
approach then reaches contact (d <= D0) without opening again (an approach that stops short has no
snap-in). k is path_stiffness_n_per_m, or from the layout (pair_stiffness). The
tension a contact holds is the adhesion minus the pair's contact force; pull_off_force_n is the
largest tension a contact held before it let go (the adhesion fell below LET_GO_FRACTION of its
contact value).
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
    """Where an approach on a force path of stiffness k jumps to contact, from the laws (pure): the largest gap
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
    path_stiffness_n_per_m: float = param(0.0, "N/m", "the stiffness of the force path that carries the tip or "
                                          "part, which the snap-in is judged against (0: from the layout: the "
                                          "gripper's flexure along the approach, a fingertip's flexure for a finger "
                                          "pair, else the tip contact's stiffness)", "nonnegative")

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
    tension_n: float = 0.0  # adhesion - contact force (> 0: the contact is pulled on)
    asperities: float = 0.0  # FACE: asperities facing the other surface
    menisci: float = 0.0
    # snap-in and pull-off
    path_stiffness_n_per_m: float = 0.0  # the force path's stiffness the snap-in is judged against
    gap_prev_m: float = -1.0
    f_prev_n: float = 0.0
    snap_candidate_m: float = -1.0  # the gap where the gradient passed the path's stiffness on this approach
    grad_prev_n_per_m: float = 0.0  # the step before's secant gradient, at the gap mid_prev_m
    mid_prev_m: float = -1.0
    snap_in_gap_m: float = -1.0  # the first snap-in's (-1: none)
    snaps: float = 0.0
    in_episode: int = 0
    episode_tension_n: float = 0.0
    episode_force_n: float = 0.0
    pull_off_force_n: float = -1.0  # the largest of the run (-1: no contact let go)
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


def pair_record(name: str, p: AdhesionPairParams, a: AdhesionParams, model, monitor_names, tip_radius_m: float,
                gap_adr: int, normal_adr: int, path_stiffness_n_per_m: float = 0.0) -> AdhesionPairRecord:
    """Pair `name`'s kernel record in compiled `model` (geom and body ids, the capillary's constants)."""
    mode, g1, g2, monitor = PAIRS[name]
    r = (p.radius_m or tip_radius_m) if mode == SPHERE else p.asperity_radius_m
    rec = AdhesionPairRecord(
        mode=mode, geom1=model.geom(g1).id, geom2=model.geom(g2).id, gap_adr=gap_adr, normal_adr=normal_adr,
        monitor=monitor_names.index(monitor) if monitor in monitor_names else -1, hamaker_j=p.hamaker_j,
        cutoff_m=p.cutoff_m, radius_m=r, cell_area_m2=1.0 / p.asperity_density_per_m2,
        sqrt_density=math.sqrt(p.asperity_density_per_m2), gamma=p.surface_tension_n_per_m,
        theta=p.contact_angle_rad, cos_theta=math.cos(p.contact_angle_rad), potential_v=p.potential_v,
        max_range_m=a.max_range_m, path_stiffness_n_per_m=p.path_stiffness_n_per_m or path_stiffness_n_per_m)
    rec.body1, rec.body2 = int(model.geom_bodyid[rec.geom1]), int(model.geom_bodyid[rec.geom2])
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
        c.tension_n = f - fcontact
        _statistics(c, t, h)


@numba.njit(cache=True, inline="always")
def _statistics(c, t: float, h: float) -> None:
    """Snap-in (the first jump to contact) and pull-off (the largest tension a contact held) (module doc)."""
    d, f = c.gap_m, c.f_total_n
    if c.gap_prev_m != -1.0:
        closing = d < c.gap_prev_m
        if closing and c.gap_prev_m > c.cutoff_m:
            grad = (f - c.f_prev_n) / (c.gap_prev_m - d)  # the secant: the gradient near the step's middle
            mid = 0.5 * (c.gap_prev_m + d)
            if c.snap_candidate_m < 0.0 and grad > c.path_stiffness_n_per_m and c.gap_prev_m < SNAP_RANGE_M:
                # the gradient has passed the path's stiffness: where, between this secant and the one before
                x = mid
                if c.grad_prev_n_per_m < c.path_stiffness_n_per_m and c.mid_prev_m > mid:
                    x = mid + (c.mid_prev_m - mid) * (grad - c.path_stiffness_n_per_m) / (grad - c.grad_prev_n_per_m)
                c.snap_candidate_m = x
            c.grad_prev_n_per_m, c.mid_prev_m = grad, mid
        else:
            c.grad_prev_n_per_m, c.mid_prev_m = 0.0, -1.0
            if d > c.gap_prev_m and c.snap_candidate_m >= 0.0 and d > c.snap_candidate_m:
                c.snap_candidate_m = -1.0  # it opened again before touching: no jump
        if d <= c.cutoff_m and c.snap_candidate_m >= 0.0:
            if c.snap_in_gap_m < 0.0:
                c.snap_in_gap_m = c.snap_candidate_m
            c.snaps += 1.0
            c.snap_candidate_m = -1.0
    c.gap_prev_m, c.f_prev_n = d, f
    if d <= c.cutoff_m:
        if c.in_episode == 0:
            c.in_episode, c.episode_tension_n, c.episode_force_n = 1, 0.0, 0.0
        if f > c.episode_force_n:
            c.episode_force_n = f
    if c.in_episode != 0:
        if c.tension_n > c.episode_tension_n:
            c.episode_tension_n = c.tension_n
        if d > c.cutoff_m and f < LET_GO_FRACTION * c.episode_force_n:
            if c.episode_tension_n > c.pull_off_force_n:
                c.pull_off_force_n = c.episode_tension_n
            c.releases += 1.0
            c.in_episode = 0


def summary(c) -> dict[str, float | None]:
    """A pair's metrics (metrics.json contacts.<pair>): snap-in gap, pull-off force (None: none)."""
    return {"snap_in_gap_m": float(c["snap_in_gap_m"]) if c["snap_in_gap_m"] >= 0 else None,
            "pull_off_force_n": float(c["pull_off_force_n"]) if c["pull_off_force_n"] >= 0 else None,
            "releases": float(c["releases"])}
