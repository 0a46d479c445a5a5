"""Identification data: run directories and logger files in, one axis's (t, x, f_motor) out.

A DATA argument is a run directory (as `microrobot run` writes it: timeseries.parquet or
timeseries.csv, and scenario.json) or a plain Parquet or CSV file with a column for time [s], the
axis's position [m or rad] and its motor current [A] (or motor force [N or N*m]). The default
column names are the project's, `t`, `A.pos`, `A.current`, `A.f_motor`; a logger's own names are
mapped with `--columns t=time,pos=enc_x,current=iq_x` (roles t, pos, current, f_motor).

Which experiment a file holds: a run directory's scenario.json says (identify.experiment); for a
plain file it is read from the motion: a stroke under PRESLIDING_MAX_STROKE is presliding, else
steady constant-velocity plateaus (`plateaus`) whose speeds span more than a factor
SPEED_SPAN_STRIBECK are the Stribeck experiment, one speed is the ripple run.

Velocity from a quantized position: the fits never differentiate the encoder. The Stribeck stage
takes each plateau's speed as the slope of a least-squares line through hundreds of readings
(and its small mean acceleration from least-squares parabolas near its ends), whose error from a
quantization step q is of order q/T_window (20 nm over 0.03 s: 0.7 um/s, 0.3 % of the slowest
default speed); the ripple stage needs
positions only; the presliding stage compares positions. Only to cut the data into one-direction
stretches is a velocity used, the central difference over VELOCITY_WINDOW_S, whose quantization
error is at most q/VELOCITY_WINDOW_S (2 um/s for 20 nm): a velocity at that rate would cost 20 nm
/ 0.1 ms = 0.2 mm/s, as much as the slowest plateau.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

MIN_ROWS = 200  # fewer rows cannot hold an experiment
MIN_STROKE = 1e-7  # m (rad): a position that spans less than this did not move
PRESLIDING_MAX_STROKE = 2e-4  # m (rad): presliding motion stays far below this
SPEED_SPAN_STRIBECK = 3.0  # fastest / slowest stretch speed of a Stribeck experiment, at least
VELOCITY_WINDOW_S = 0.01  # s: the central difference that cuts the data into stretches
MIN_STRETCH_S = 0.02  # s: shorter one-direction stretches are transitions
STEADY_TOLERANCE = 0.05  # relative spread of the velocity allowed over a plateau's steady part
ROLES = ("t", "pos", "current", "f_motor")
EXPERIMENTS = ("stribeck", "presliding", "ripple")


class DataError(ValueError):
    """Bad identification data: the message names the file and what was expected."""

    def __init__(self, source: str, what: str):
        super().__init__(f"{source}: {what}")


@dataclasses.dataclass(frozen=True)
class AxisData:
    """One experiment's record of one axis (SI; m, N on a linear stage, rad, N*m on a rotary one)."""

    source: str  # the file or run directory, for messages
    experiment: str  # stribeck, presliding or ripple
    t: np.ndarray  # s
    x: np.ndarray  # position as measured (an encoder's reading)
    f: np.ndarray  # motor force K_f * current (as read: the current [A] while `current` is set)
    scenario: dict | None  # a run directory's scenario.json
    current: bool = False  # f holds the current still, to be multiplied by K_f (with_motor_constant)

    def with_motor_constant(self, K_f: float) -> "AxisData":
        """The record with its current turned into the motor force K_f * current [N or N*m]."""
        return dataclasses.replace(self, f=K_f * self.f, current=False) if self.current else self


@dataclasses.dataclass(frozen=True)
class Stretch:
    """A one-direction stretch of motion: rows [start, stop) and its sign."""

    start: int
    stop: int
    sign: float


def parse_columns(items: list[str] | None) -> dict[str, str]:
    """`role=name` items (comma-separated or repeated) -> {role: column name}; raises ValueError."""
    out: dict[str, str] = {}
    for item in ",".join(items or []).split(","):
        if not item.strip():
            continue
        role, sep, name = item.partition("=")
        role, name = role.strip(), name.strip()
        if not sep or role not in ROLES or not name:
            raise ValueError(f"--columns: expected ROLE=COLUMN with ROLE one of {', '.join(ROLES)}, got {item!r}")
        out[role] = name
    return out


def _read_table(path: Path, source: str):
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    try:
        if path.suffix.lower() == ".csv":
            return pa_csv.read_csv(path)
        return pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        kind = "CSV" if path.suffix.lower() == ".csv" else "Parquet"
        raise DataError(source, f"expected a readable {kind} file ({str(exc).splitlines()[0]})") from None


def load(path: str | Path, axis: str, columns: dict[str, str], K_f: float | None = None) -> AxisData:
    """One DATA argument's record of `axis` (module doc); raises DataError naming the file. Without K_f
    a current column stays a current (AxisData.with_motor_constant)."""
    path = Path(path)
    source = str(path)
    scenario = None
    if path.is_dir():
        table_path = next((path / n for n in ("timeseries.parquet", "timeseries.csv") if (path / n).is_file()),
                          None)
        if table_path is None:
            raise DataError(source, "expected a run directory with timeseries.parquet or timeseries.csv (or a "
                            "Parquet/CSV file)")
        source = str(table_path)
        if (path / "scenario.json").is_file():
            try:
                scenario = json.loads((path / "scenario.json").read_text())
            except (OSError, ValueError) as exc:
                raise DataError(str(path / "scenario.json"), f"expected readable JSON ({exc})") from None
    elif path.is_file():
        table_path = path
    else:
        raise DataError(source, "expected a run directory or a Parquet/CSV file; there is none")
    table = _read_table(table_path, source)
    names = {role: columns.get(role, "t" if role == "t" else f"{axis}.{role}") for role in ROLES}
    have = table.column_names

    def column(role: str) -> np.ndarray:
        try:
            chunks = table.column(names[role]).chunks  # (ChunkedArray.to_numpy would import pandas)
            return np.concatenate([np.asarray(c.to_numpy(zero_copy_only=False), dtype=np.float64) for c in chunks]
                                  or [np.empty(0)])
        except (ValueError, TypeError):
            raise DataError(source, f"column {names[role]!r}: expected numbers") from None

    listed = ", ".join(have[:12]) + (", ..." if len(have) > 12 else "")
    for role, what in (("t", "time [s]"), ("pos", f"the position of axis {axis}")):
        if names[role] not in have:
            raise DataError(source, f"missing column {names[role]!r} ({what}); it has {listed or 'no columns'} "
                            "(--axis, or --columns ROLE=NAME for a logger's names)")
    if names["current"] in have:
        force_role = "current"
    elif names["f_motor"] in have:
        force_role = "f_motor"
    else:
        raise DataError(source, f"missing column {names['current']!r} or {names['f_motor']!r} (the motor current "
                        f"[A] or force of axis {axis}); it has {listed}")
    t, x, f = column("t"), column("pos"), column(force_role)
    for role, values in (("t", t), ("pos", x), (force_role, f)):
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise DataError(source, f"row {k}: column {names[role]!r} is {values[k]!r} ({int(bad.sum())} rows "
                            "like it): expected finite numbers in every row (drop or fill those rows)")
    if len(t) < MIN_ROWS:
        raise DataError(source, f"{len(t)} rows: expected at least {MIN_ROWS} rows of an experiment")
    if not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0))) + 1
        raise DataError(source, f"row {k}: column {names['t']!r} does not increase ({t[k - 1]!r} then {t[k]!r}): "
                        "expected strictly increasing time")
    if np.ptp(x) < MIN_STROKE:
        raise DataError(source, f"no motion: column {names['pos']!r} spans {np.ptp(x):.3g}, expected the axis to "
                        f"move (at least {MIN_STROKE:g})")
    experiment = _experiment_of(source, scenario, axis, t, x)
    record = AxisData(source=source, experiment=experiment, t=t, x=x, f=f, scenario=scenario,
                      current=force_role == "current")
    return record.with_motor_constant(K_f) if K_f is not None else record


def _experiment_of(source: str, scenario: dict | None, axis: str, t: np.ndarray, x: np.ndarray) -> str:
    ident = (scenario or {}).get("identify") or {}
    if ident.get("experiment"):
        if ident.get("axis") != axis:
            raise DataError(source, f"scenario.json: identify.axis is {ident.get('axis')!r}: expected the --axis "
                            f"{axis!r} (this experiment moved another axis)")
        return ident["experiment"]
    if np.ptp(x) < PRESLIDING_MAX_STROKE:
        return "presliding"
    speeds = [abs(p.v) for p in plateaus(t, x)]
    if not speeds:
        raise DataError(source, f"no constant-velocity stretch of at least {MIN_STRETCH_S:g} s: expected one of "
                        "the identification experiments (docs/identify.md)")
    return "stribeck" if max(speeds) > SPEED_SPAN_STRIBECK * min(speeds) else "ripple"


def velocity(t: np.ndarray, x: np.ndarray, window_s: float = VELOCITY_WINDOW_S) -> np.ndarray:
    """Central-difference velocity over window_s (module doc) [m/s or rad/s]."""
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(window_s / (2 * dt))))
    n = len(x)
    lo = np.clip(np.arange(n) - w, 0, n - 1)
    hi = np.clip(np.arange(n) + w, 0, n - 1)
    return (x[hi] - x[lo]) / (t[hi] - t[lo])


def stretches(t: np.ndarray, x: np.ndarray) -> list[Stretch]:
    """The one-direction stretches of motion that last at least MIN_STRETCH_S."""
    v = velocity(t, x)
    quantum = np.diff(x)[np.diff(x) != 0]
    step = float(np.min(np.abs(quantum))) if len(quantum) else 0.0
    threshold = max(3.0 * step / VELOCITY_WINDOW_S, 1e-3 * float(np.max(np.abs(v))))
    sign = np.where(v > threshold, 1, np.where(v < -threshold, -1, 0))
    edges = np.flatnonzero(np.diff(sign)) + 1
    bounds = np.r_[0, edges, len(sign)]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if sign[a] != 0 and t[b - 1] - t[a] >= MIN_STRETCH_S:
            out.append(Stretch(int(a), int(b), float(sign[a])))
    return out


def steady_part(t: np.ndarray, s: Stretch, skip: float = 0.6, tail: float = 0.1) -> slice:
    """The rows of a stretch after its transient: from skip of its duration on, tail of it left off the end."""
    t0, t1 = t[s.start], t[s.stop - 1]
    a = s.start + int(np.searchsorted(t[s.start:s.stop], t0 + skip * (t1 - t0)))
    b = s.start + int(np.searchsorted(t[s.start:s.stop], t1 - tail * (t1 - t0)))
    return slice(a, max(b, a + 1))


def settled_part(t: np.ndarray, x: np.ndarray, s: Stretch, tolerance: float, tail: float = 0.05) -> slice:
    """The rows of a stretch from where its central-difference velocity has settled for good (within
    `tolerance` of the stretch's median speed, and a velocity window later), tail of it left off."""
    v = velocity(t, x)[s.start:s.stop]
    step = np.diff(x)[np.diff(x) != 0]
    q = float(np.min(np.abs(step))) if len(step) else 0.0
    median = float(np.median(v))
    off = np.flatnonzero(np.abs(v - median) > tolerance * abs(median) + 2 * q / VELOCITY_WINDOW_S)
    t0, t1 = t[s.start], t[s.stop - 1]
    early = off[t[s.start + off] < t0 + 0.6 * (t1 - t0)]
    first = s.start + (int(early[-1]) + 1 if len(early) else 0)
    a = first + int(np.searchsorted(t[first:s.stop], t[first] + VELOCITY_WINDOW_S))
    b = s.start + int(np.searchsorted(t[s.start:s.stop], t1 - tail * (t1 - t0)))
    return slice(min(a, b), b)


def plateau_fit(t: np.ndarray, x: np.ndarray, rows: slice) -> tuple[float, float, slice]:
    """(velocity, mean acceleration, the rows they hold for) of a plateau's steady part.

    The velocity is the slope of a least-squares line through the positions; the mean acceleration
    (v_2 - v_1) / (t_2 - t_1) between two instants a tenth of the way in from either end, each v the
    derivative there of a least-squares parabola through the fifth of the rows around it (a line
    would miss a decaying transient's curvature), over the rows between those instants (so that the
    mean of m*a over them is what is taken)."""
    n = rows.stop - rows.start
    w = max(3, n // 5)

    def rate_at(c: int) -> float:
        a, b = max(c - w // 2, 0), min(c + w // 2 + 1, len(t))
        c2, c1, _ = np.polyfit(t[a:b] - t[c], x[a:b] - x[c], 2)
        return float(c1)

    c1, c2 = rows.start + w // 2, rows.stop - 1 - w // 2
    inner = slice(c1, c2)
    tt = t[inner] - t[inner].mean()
    v = float(np.dot(tt, x[inner] - x[inner].mean()) / np.dot(tt, tt))
    return v, (rate_at(c2) - rate_at(c1)) / (t[c2] - t[c1]), inner


@dataclasses.dataclass(frozen=True)
class Plateau:
    """A steady constant-velocity stretch: its speed, mean acceleration and the rows they hold for."""

    v: float
    a: float
    rows: slice


def plateaus(t: np.ndarray, x: np.ndarray) -> list[Plateau]:
    """The stretches that are steady plateaus: over their steady part the central-difference velocity stays
    within STEADY_TOLERANCE of the plateau's speed (a reversal, a stop, an overshoot is none)."""
    vw = velocity(t, x)
    step = np.diff(x)[np.diff(x) != 0]
    q = float(np.min(np.abs(step))) if len(step) else 0.0
    out = []
    for s in stretches(t, x):
        rows = steady_part(t, s)
        if rows.stop - rows.start < 20:
            continue
        v, a, rows = plateau_fit(t, x, rows)
        if np.max(np.abs(vw[rows] - v)) <= STEADY_TOLERANCE * abs(v) + 2 * q / VELOCITY_WINDOW_S:
            out.append(Plateau(v, a, rows))
    return out


def finite(value: float) -> float | None:
    """JSON-safe: None for a non-finite number."""
    return value if math.isfinite(value) else None
