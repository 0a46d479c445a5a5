"""The identification experiments (`[identify]`): what each one makes the stage do, phase by phase.

All three run the stage under its closed motion loop (control.mode = "motion"), so the same
sequence of references can be given to a real stage's servo and its position and current logged:

  stribeck    constant-velocity plateaus, one per speed in `speeds`, each run away from home and
              back at the same speed (the direction alternates, so every one-direction stretch of
              the data is one plateau). A plateau lasts max(plateau_distance / speed,
              plateau_min_s): long enough at low speed for the bristles to reach steady sliding
              (their relaxation length is F_s/sigma_0, ~16 um), long enough at high speed for the
              loop to settle. The steady current gives K_f*u = F_ss(v) + ripple(x).
  ripple      one slow constant speed (`ripple_speed`, above the Stribeck region) over
              `ripple_stroke` and back: several magnet pitches (2*pi/omega, 20 mm at 314 rad/m),
              so the position-periodic part of the force separates from the constant friction.
  presliding  a stepped sine of the position reference, `presliding_amplitude` (micrometres, far
              inside the bristles' travel F_c/sigma_0) at each of `presliding_frequencies_hz` for
              `presliding_cycles` cycles, around the bristle resonance sqrt(sigma_0/m)/(2*pi)
              (~36 Hz on the bench), so both the stiffness sigma_0 and the damping sigma_1 show.

Each experiment starts and ends with `settle_s` of holding still. The stage moves away from the
wafer first where its axis runs along the tool's approach, else towards the side with more travel.
Units: the axis's (m, m/s; rad, rad/s on a rotary stage).

Short strokes (`fit_to_travel`, on by default): the experiment fits the travel it has, from home to the
end stop it moves towards less a margin (MARGIN, or a tenth of the travel where that is less). A
Stribeck plateau keeps its duration and the speeds whose plateau does not fit are left out (at least
MIN_SPEEDS of them must remain, or all that were given: the curve has four parameters); the ripple run shortens to the travel at a speed
scaled with it, so that it lasts as long (under two magnet pitches the fit holds omega at the layout's
value: identification/ripple.py). A refusal says
the stroke needed and the stroke available, in mm (mrad on a rotary stage).
"""
from __future__ import annotations

import dataclasses
import math

from microrobot.control.trajectory import SINE, set_hold, set_ramp
from microrobot.schema.params import ScenarioError, param
from microrobot.tasks.registry import DEFAULT_KIND

EXPERIMENTS = ("", "stribeck", "presliding", "ripple")
DEFAULT_SPEEDS = [2e-4, 4e-4, 7e-4, 1e-3, 1.5e-3, 2.5e-3, 4e-3, 7e-3, 0.015, 0.03, 0.06, 0.1]
MARGIN = 1e-3  # m (rad): kept between an experiment's stroke and the end stops (a tenth of a shorter travel)
MIN_SPEEDS = 4  # stribeck: plateaus needed for F_c, F_s, v_s and sigma_2


@dataclasses.dataclass(frozen=True)
class IdentifyParams:
    """An identification experiment on one axis (module doc)."""

    experiment: str = param("", "-", "which experiment the [[moves]] are replaced by: stribeck, presliding, "
                            "ripple (empty: none)", choices=EXPERIMENTS)
    axis: str = param("x", "-", "the stage the experiment moves (the other stages hold their home)")
    speeds: list[float] = param(list(DEFAULT_SPEEDS), "m/s (rad/s)", "stribeck: plateau speeds, each run away "
                                "and back", "positive")
    plateau_distance: float = param(2e-4, "m (rad)", "stribeck: a plateau lasts at least this distance's travel",
                                    "positive")
    plateau_min_s: float = param(0.1, "s", "stribeck: and at least this long", "positive")
    ripple_speed: float = param(0.03, "m/s (rad/s)", "ripple: the constant speed", "positive")
    ripple_stroke: float = param(0.045, "m (rad)", "ripple: how far it runs each way (several magnet pitches "
                                 "2*pi/omega)", "positive")
    presliding_amplitude: float = param(2e-6, "m (rad)", "presliding: amplitude of the position sine",
                                        "positive")
    presliding_frequencies_hz: list[float] = param([10.0, 30.0, 60.0], "Hz", "presliding: the sine's "
                                                   "frequencies, in order", "positive")
    presliding_cycles: int = param(6, "-", "presliding: cycles at each frequency", "positive")
    settle_s: float = param(0.05, "s", "holding still before and after", "nonnegative")
    fit_to_travel: bool = param(True, "-", "fit the experiment to the stage's travel: leave out the Stribeck "
                                "speeds whose plateau does not fit and shorten the ripple run, its speed scaled "
                                "with it (module doc of "
                                "identification/experiment.py); false: refuse a stroke that does not fit")


@dataclasses.dataclass(frozen=True)
class Phase:
    """One reference of the experiment's axis from time_s on: hold, ramp (constant rate) or sine."""

    time_s: float
    label: str
    kind: str  # "hold", "ramp", "sine"
    x0: float  # hold / ramp start / sine centre [m or rad]
    rate: float = 0.0  # ramp [m/s or rad/s]
    amplitude: float = 0.0  # sine
    frequency_hz: float = 0.0  # sine

    def apply(self, reference) -> None:
        """Set an axis's ReferenceRecord to this phase."""
        if self.kind == "ramp":
            set_ramp(reference, self.time_s, self.x0, self.rate)
        elif self.kind == "sine":
            reference["kind"], reference["start"], reference["amplitude"] = SINE, self.x0, self.amplitude
            reference["frequency_hz"], reference["t_start"] = self.frequency_hz, self.time_s
        else:
            set_hold(reference, self.x0)


def plateau_s(p: IdentifyParams, speed: float) -> float:
    """How long the Stribeck plateau at `speed` lasts [s]."""
    return max(p.plateau_distance / speed, p.plateau_min_s)


def direction(layout, axis: str) -> float:
    """+1 or -1: the way the experiment moves first (away from the wafer, else towards more travel)."""
    pressing = layout.pressing_direction(axis)
    if pressing != 0.0:
        return -pressing
    st = layout.axes[axis]
    return 1.0 if st.max_pos - st.home >= st.home - st.min_pos else -1.0


def room(layout, axis: str) -> tuple[float, float]:
    """(the travel from home towards the experiment's first direction, the margin kept from that end stop)."""
    st = layout.axes[axis]
    travel = (st.max_pos - st.home) if direction(layout, axis) > 0 else (st.home - st.min_pos)
    return travel, min(MARGIN, 0.1 * travel)


def _usable(p: IdentifyParams, layout) -> float:
    travel, margin = room(layout, p.axis)
    return travel - margin


def speeds(p: IdentifyParams, layout=None) -> list[float]:
    """stribeck: the plateau speeds the experiment runs (those that fit the travel, with fit_to_travel)."""
    if layout is None or not p.fit_to_travel:
        return list(p.speeds)
    reach = _usable(p, layout)
    return [v for v in p.speeds if v * plateau_s(p, v) <= reach]


def ripple_stroke(p: IdentifyParams, layout=None) -> float:
    """ripple: how far the run goes each way (shortened to the travel, with fit_to_travel)."""
    if layout is None or not p.fit_to_travel:
        return p.ripple_stroke
    return min(p.ripple_stroke, _usable(p, layout))


def ripple_speed(p: IdentifyParams, layout=None) -> float:
    """ripple: its speed, scaled with a shortened run so that the run lasts as long (enough rows to fit)."""
    return p.ripple_speed * ripple_stroke(p, layout) / p.ripple_stroke


def stroke(p: IdentifyParams, layout=None) -> float:
    """How far from home the experiment takes its axis [m or rad] (layout: fitted to its travel)."""
    if p.experiment == "stribeck":
        return max((v * plateau_s(p, v) for v in speeds(p, layout)), default=0.0)
    if p.experiment == "ripple":
        return ripple_stroke(p, layout)
    return p.presliding_amplitude


def plan(p: IdentifyParams, layout) -> tuple[list[Phase], float]:
    """The phases of the experiment and the time it ends [s]."""
    home = layout.axes[p.axis].home
    d = direction(layout, p.axis)
    phases = [Phase(0.0, f"identify {p.experiment} on {p.axis}: hold", "hold", home)]
    t = p.settle_s
    if p.experiment == "stribeck":
        for v in speeds(p, layout):
            T = plateau_s(p, v)
            phases.append(Phase(t, f"plateau {d * v:+g} for {T:g} s", "ramp", home, d * v))
            phases.append(Phase(t + T, f"plateau {-d * v:+g} for {T:g} s", "ramp", home + d * v * T, -d * v))
            t += 2 * T
    elif p.experiment == "ripple":
        run, speed = ripple_stroke(p, layout), ripple_speed(p, layout)
        T = run / speed
        phases.append(Phase(t, f"ripple run {d * speed:+g} for {T:g} s", "ramp", home, d * speed))
        phases.append(Phase(t + T, f"ripple run {-d * speed:+g} for {T:g} s", "ramp", home + d * run, -d * speed))
        t += 2 * T
    else:
        for f in p.presliding_frequencies_hz:
            phases.append(Phase(t, f"presliding sine {p.presliding_amplitude:g} at {f:g} Hz", "sine", home,
                                amplitude=d * p.presliding_amplitude, frequency_hz=f))
            t += p.presliding_cycles / f
    phases.append(Phase(t, "hold", "hold", home))
    return phases, t + p.settle_s


def check(s, layout, origin) -> None:
    """An experiment's scenario: motion control, no [[moves]], an axis of the layout, a stroke within its
    travel and a duration that holds the whole experiment (one-line errors)."""
    p = s.identify
    if not p.experiment:
        return
    names = tuple(layout.axes)
    if p.axis not in names or layout.kind(p.axis).fingers:
        raise ScenarioError(origin("identify.axis"), "identify.axis", "a linear or rotary stage of the layout ("
                            f"{', '.join(n for n in names if not layout.kind(n).fingers)})", p.axis)
    if s.control.mode != "motion":
        raise ScenarioError(origin("control.mode"), "control.mode", '"motion" for an identification experiment '
                            "(the stage's own servo runs it)", s.control.mode)
    if s.moves or s.task.kind != DEFAULT_KIND:
        key = "moves" if s.moves else "task.kind"
        raise ScenarioError(origin(key), key, f"no [[moves]] and task.kind = \"{DEFAULT_KIND}\" with identify.experiment "
                            "(the experiment plans the moves)")
    st = layout.axes[p.axis]
    d = direction(layout, p.axis)
    travel, margin = room(layout, p.axis)
    key = {"stribeck": "identify.speeds", "ripple": "identify.ripple_stroke"}.get(p.experiment,
                                                                                 "identify.presliding_amplitude")
    unit, scale = ("mrad", 1e3) if layout.kind(p.axis).rotary else ("mm", 1e3)
    where = (f"from home towards {'+' if d > 0 else '-'} on {p.axis} (end stops {st.min_pos * scale:g} and "
             f"{st.max_pos * scale:g} {unit}, {margin * scale:g} {unit} kept)")
    if p.experiment == "stribeck" and p.fit_to_travel and len(speeds(p, layout)) < min(MIN_SPEEDS, len(p.speeds)):
        need = sorted(v * plateau_s(p, v) for v in p.speeds)[MIN_SPEEDS - 1] if len(p.speeds) >= MIN_SPEEDS else 0.0
        raise ScenarioError(origin(key), key, f"at least {MIN_SPEEDS} plateau speeds that fit the travel: "
                            f"{len(speeds(p, layout))} of {len(p.speeds)} do; {MIN_SPEEDS} need a stroke of "
                            f"{need * scale:.4g} {unit} and {(travel - margin) * scale:.4g} {unit} are available "
                            f"{where} (lower the speeds or identify.plateau_min_s)", p.speeds)
    reach = stroke(p, layout)
    if reach > travel - margin:
        hint = {"stribeck": "; lower the fastest speed or identify.plateau_min_s, or set identify.fit_to_travel = "
                            "true"}.get(p.experiment, "")
        raise ScenarioError(origin(key), key, f"a stroke that fits: it needs {reach * scale:.4g} {unit} and "
                            f"{(travel - margin) * scale:.4g} {unit} are available {where}{hint}",
                            getattr(s.identify, key.split('.')[1]))
    if p.experiment == "presliding":
        fastest = max(p.presliding_frequencies_hz)
        if fastest * 20 * s.control.sample_period_s > 1.0:
            key = "identify.presliding_frequencies_hz"
            raise ScenarioError(origin(key), key, f"frequencies <= 1/(20*control.sample_period_s) = "
                                f"{1 / (20 * s.control.sample_period_s):g} Hz (20 samples per cycle)", fastest)
    _, end = plan(p, layout)
    if s.duration_s + 1e-9 < end:
        need = math.ceil(end / s.dt_s - 1e-6) * s.dt_s
        raise ScenarioError(origin("duration_s"), "duration_s", f">= {need:.6g} s, the {p.experiment} "
                            "experiment's length", s.duration_s)
