"""Thermal drift: the machine's structure expands with temperature and moves the tip against the wafer.

Each structural member m of the layout (MEMBERS: the base plate, the bridge posts or the column, the
bridge beam or the column's arm, the stages' carriages and rails, the hanger, the tool, the pedestal,
the chuck, the wafer) is a rigid link whose length vector L_m [m] (plant/structure.py
`thermal_members`, from the layout's geometry at home) grows by alpha_m * dT_m(t) * L_m:

    alpha_m   linear expansion coefficient of its material [1/K] (layout.thermal: the member's material
              and the materials' coefficients, MATERIALS below),
    dT_m(t)   its temperature change [K]: the first-order response, time constant tau [s], to its
              history u(t) (the scenario's [thermal]: a step, or a ramp of duration ramp_s, to delta_t_k
              starting at start_s; for the whole machine or per member):
                  tau * d(dT_m)/dt = u(t) - dT_m,   dT_m(0) = 0,
              evaluated in closed form (member_temperature), so it does not depend on the time step.

The members form two chains from the base's top (the structural loop): the tool side (base -> posts or
column -> beam or arm -> stages -> hanger -> tool -> tip) and the work side (base -> work stages or
pedestal -> chuck -> wafer surface). Each chain's root (the body above which every stage of that
chain sits) moves by the sum of its members' expansions,

    s_side(t) = sum over the side's members of alpha_m * dT_m(t) * L_m,

and the tip's drift against the wafer is s_tool - s_work. The model (plant/model.py) builds it as
MuJoCo slide joints at the two chain roots (one per world axis the side's members reach along), whose
positions follow the targets the kernel sets (below): the drift is prescribed, two rigid translations
of the chain roots, not a structural simulation (no member's geom grows, no temperature gradient bends
a member; metrics.json's thermal.model says so, MODEL). The roots' displacements are in MuJoCo's
geometry, so contacts, grasps and placements see them; the encoders, which read the stages' joints, do
not. metrics.json's thermal block reports MuJoCo's displacements (kernel/sim.py thermal_stats), which
tests/test_thermal.py checks against a sum of its own over lengths read from the compiled geoms.
Translations commute with the chains' linear stages, so lumping a side's members at its root is exact
for them; a member below a rotary stage (the hanger and the tool under the gantry's theta) expands
along the rotation axis (z), where it commutes too. The planner's nominal kinematics
(robot/nominal.py) has these joints at 0, like the geometric errors: it knows no drift.

Each joint is held by a joint equality (a single joint: q = q0 + c0) whose constant c0 the kernel sets
to the target before every physics step (`apply`); stiff (solref 2*dt) and near-hard (SOLIMP), it
lags and sags (under the weight it carries: ARMATURE_KG) by ~1e-11 m. Its constraint rows cost
20-35 % of a step while a history runs; without one nothing is built. Two cheaper mechanisms were
tried and dropped. A jointless body moved by writing mjModel.body_pos (exact in position) gives the
drift no velocity, and MuJoCo's friction acts on velocities: a gripper drifting so slides under the
part it holds instead of carrying it (the wafer stage's demo, a 1 K step between grasp and place: the
part landed 7 nm from its site instead of the drift's 0.59 um). A slide without a constraint whose
position and velocity the kernel sets each step needs a huge armature to stay put within the step,
and that is numerically fragile in the contact solve (1e8 kg broke the demo's grasps; 1e5-1e6 kg
moved the carried part by 0.05-0.4 um against the model without it), while a small one lets the
stages' reactions move it.

Linear expansion coefficients near 20 C (defaults of layout.thermal.alpha_*_per_k): carbon steel
11.5e-6 /K, aluminium alloys 23e-6 /K, granite 6-8e-6 /K (7e-6 here), Invar 36 1.2e-6 /K (A. H. Slocum,
Precision Machine Design, Prentice Hall 1992, ch. 2 material property tables; CRC Handbook of
Chemistry and Physics, "Thermal expansion of metals and alloys"); silicon 2.6e-6 /K (Okada & Tokumaru,
J. Appl. Phys. 56 (1984) 314).

Time scales: a real machine's members approach a room temperature step with time constants of minutes
to hours. The structure's elastic response to its temperature is quasi-static (its lowest mode is
~100 Hz), so the settled drift does not depend on tau: a shipped scenario compresses tau to tenths of
a second so that the settled drift shows within seconds of simulated time (the drift velocity stays
micrometres per second, whose inertial forces are nanonewtons).
"""
from __future__ import annotations

import dataclasses
import math

import numba

from microrobot.schema.params import ScenarioError, param

MATERIALS = ("steel", "aluminium", "granite", "invar", "silicon")
MEMBERS = ("base", "posts", "beam", "stages", "hanger", "tool", "pedestal", "chuck", "wafer")
AXES = "xyz"
# metrics.json thermal.model (kernel/sim.py thermal_stats): what the reported drift is.
MODEL = ("prescribed: rigid translations of the tool and work chain roots by the sum of alpha*dT(t)*L over "
         "each chain's members (physics/thermal.py; L from the layout's drawn geometry, dT first-order in "
         "closed form); the drift reported is MuJoCo's displacement of the tool root minus the work root; "
         "no member's geometry expands, none bends")
# The thermal joints' equality: stiff (solref 2*dt) and near-hard (d = 0.9999), so that the weight they
# carry sags them by ~1e-11 m (the default 0.9 would let it sag ~4e-8 m).
SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
# On each thermal slide [kg]: it moves what a stage's joint may move along the same axis (the joint-space
# inertia would be singular without). Large, because a soft constraint's static error is (1 - d)/d times
# the joint's unconstrained acceleration over its stiffness, and that acceleration is the carried weight
# over this armature where a stage's motor holds the weight along the same axis (the wafer stage's Z on
# its thermal z slide: ~5000 m/s^2 at 1e-3 kg, a 2e-8 m sag; ~0.5 m/s^2, 2e-12 m, at 10 kg). The slide
# moves micrometres per second: the inertia costs no force worth naming.
ARMATURE_KG = 10.0


@dataclasses.dataclass(frozen=True)
class LayoutThermalParams:
    """Materials of the layout's structural members and their expansion coefficients (layout.thermal)."""

    base: str = param("granite", "-", "base plate (its expansion moves the column's foot on the wafer stage; "
                      "both chains stand on its top, so its thickness cancels)", choices=MATERIALS)
    posts: str = param("steel", "-", "the gantry's bridge posts, or the wafer stage's column (base top up to "
                       "the beam's or arm's top)", choices=MATERIALS)
    beam: str = param("steel", "-", "the gantry's bridge beam, or the wafer stage's cantilever arm (its height; "
                      "the arm also its length from the column to the first tool stage)", choices=MATERIALS)
    stages: str = param("aluminium", "-", "every stage's carriage and rail (their heights in the stacks)",
                        choices=MATERIALS)
    hanger: str = param("aluminium", "-", "the hanger from the lowest tool stage down to the force sensor",
                        choices=MATERIALS)
    tool: str = param("steel", "-", "the force sensor and the tool below it, down to the tip's lowest point",
                      choices=MATERIALS)
    pedestal: str = param("steel", "-", "the pedestal under a chuck that no stage carries", choices=MATERIALS)
    chuck: str = param("aluminium", "-", "the chuck (its height under the wafer)", choices=MATERIALS)
    wafer: str = param("silicon", "-", "the process wafer (its thickness)", choices=MATERIALS)
    alpha_steel_per_k: float = param(11.5e-6, "1/K", "linear expansion coefficient of steel (Slocum 1992; "
                                     "physics/thermal.py)", "nonnegative")
    alpha_aluminium_per_k: float = param(23e-6, "1/K", "of aluminium alloys", "nonnegative")
    alpha_granite_per_k: float = param(7e-6, "1/K", "of granite (6-8e-6)", "nonnegative")
    alpha_invar_per_k: float = param(1.2e-6, "1/K", "of Invar 36", "nonnegative")
    alpha_silicon_per_k: float = param(2.6e-6, "1/K", "of silicon (Okada & Tokumaru 1984)", "nonnegative")

    def material(self, member: str) -> str:
        return getattr(self, member)

    def alpha(self, member: str) -> float:
        """Member's expansion coefficient [1/K]."""
        return float(getattr(self, f"alpha_{self.material(member)}_per_k"))


@dataclasses.dataclass(frozen=True)
class TemperatureHistory:
    """A temperature change: a step (ramp_s = 0) or a linear ramp to delta_t_k, approached first-order."""

    delta_t_k: float = param(0.0, "K", "member A's temperature change (final value of its step or ramp; A: base, "
                             "posts, beam, stages, hanger, tool, pedestal, chuck, wafer), replacing the machine's")
    start_s: float = param(0.0, "s", "when member A's step or ramp begins", "nonnegative")
    ramp_s: float = param(0.0, "s", "duration of member A's ramp from 0 to delta_t_k (0: a step)", "nonnegative")
    time_constant_s: float = param(0.2, "s", "first-order time constant of member A's temperature following its "
                                   "history (0: at once); compressed from a real machine's minutes (module doc)",
                                   "nonnegative")


@dataclasses.dataclass(frozen=True)
class ThermalParams:
    """The machine's temperature history ([thermal]): the whole machine's, and per member where given."""

    delta_t_k: float = param(0.0, "K", "the whole machine's temperature change (0 everywhere: no thermal "
                             "drift, nothing built)")
    start_s: float = param(0.0, "s", "when the machine's step or ramp begins", "nonnegative")
    ramp_s: float = param(0.0, "s", "duration of its ramp (0: a step)", "nonnegative")
    time_constant_s: float = param(0.2, "s", "first-order time constant of every member's temperature "
                                   "following the history (0: at once); a real machine's are minutes, compressed "
                                   "here: the settled drift does not depend on it (physics/thermal.py)",
                                   "nonnegative")
    members: dict[str, TemperatureHistory] = param({}, "-", "per member (one of base, posts, beam, stages, "
                                                   "hanger, tool, pedestal, chuck, wafer): its own history "
                                                   "[thermal.members.M], replacing the machine's for it")

    def history(self, member: str) -> TemperatureHistory:
        if member in self.members:
            return self.members[member]
        return TemperatureHistory(self.delta_t_k, self.start_s, self.ramp_s, self.time_constant_s)

    @property
    def on(self) -> bool:
        return any(self.history(m).delta_t_k != 0.0 for m in MEMBERS)


def check(params: ThermalParams, approach: str, origin) -> None:
    """Member names; thermal drift needs a wafer on a chuck (approach -z: the structure of plant/structure.py)."""
    for name in params.members:
        if name not in MEMBERS:
            key = f"thermal.members.{name}"
            raise ScenarioError(origin(key), key, f"a structural member, one of {', '.join(MEMBERS)}", name)
    if params.on and approach != "-z":
        key = "thermal.delta_t_k"
        raise ScenarioError(origin(key), key, "0 on a layout whose tool does not approach along -z (the bench has "
                            "no structural loop modelled)", params.delta_t_k)


@numba.njit(cache=True)
def member_temperature(t: float, delta: float, start: float, ramp: float, tau: float) -> float:
    """dT(t) [K]: the first-order response (time constant tau) to a ramp of duration `ramp` (0: a step) from
    0 to `delta` beginning at `start`, in closed form."""
    s = t - start
    if s <= 0.0 or delta == 0.0:
        return 0.0
    if tau <= 0.0:
        return delta if s >= ramp else delta * s / ramp
    if ramp <= 0.0:
        return delta * -math.expm1(-s / tau)
    rate = delta / ramp
    if s <= ramp:
        return rate * (s + tau * math.expm1(-s / tau))
    y_end = rate * (ramp + tau * math.expm1(-ramp / tau))
    return delta + (y_end - delta) * math.exp(-(s - ramp) / tau)


@numba.njit(cache=True)
def apply(history, coef, eq_ids, eq_data, t: float) -> None:
    """Every thermal joint's target at time t [s] into its joint equality's constant term: the sum over
    histories m of coef[j, m] * dT_m(t). history: (histories, 4) delta, start, ramp, tau (delta 0:
    skipped); coef: (joints, histories) the sum of alpha * L along the joint's axis over the members
    that follow history m [m/K] (kernel/sim.py: members sharing a history share its row)."""
    for j in range(eq_ids.shape[0]):
        eq_data[eq_ids[j], 0] = 0.0
    for m in range(history.shape[0]):
        if history[m, 0] == 0.0:
            continue
        dT = member_temperature(t, history[m, 0], history[m, 1], history[m, 2], history[m, 3])
        for j in range(eq_ids.shape[0]):
            eq_data[eq_ids[j], 0] += coef[j, m] * dT
