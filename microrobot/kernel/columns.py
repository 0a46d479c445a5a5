"""The output columns: one registry of (name, unit, group, source) for every time-series column.

Each record declares its own columns beside its dataclass (records.ColumnSpec: the field it
reads, its unit, the panel group the recorder draws it in, the sensor or monitor it belongs
to by name): the axis outputs in loop.py, the force sensors' in physics/sensors.py, the
contact monitors' in physics/monitors.py; the controller outputs below (control/ is the controllers'
own). This module gathers them for a run: the same registry gives the kernel's row writes
(each column is gathered from a field of a kernel record, viewed as flat float64), the header
of the time-series files, the recorder's panels (by group) and the README's column table
(`microrobot columns`). Units follow the stage kind (m or rad, N or N*m).

  t                              s      time of the row (the state at the start of the step)
  A.pos, A.vel, A.z, A.f_friction, A.f_ripple, A.current, A.f_motor      every axis
  A.pos_des, A.vel_des, A.acc_des, A.s, A.f_friction_est                 closed-loop runs
  f_contact                      N      the tip-wafer contact force (MuJoCo's solved force)
  tip_gap                        m      the tip-wafer distance (MuJoCo's geom distance sensor)
  f_measured, f_desired          N      force control: what the force sensor gave the
                                        controller, and what it was asked for
  f_measured_x, _y, _z           N      closed loop with a site or flexure force sensor: its
                                        measured force vector, world frame
  f_grip, f_part_wafer, f_part_finger   N   pick-and-place
  f_pin_hole_x, _y, _z           N      insertion: the true pin-hole contact force on the pin, world frame
  f_adh_P_vdw, _capillary, _electrostatic  N  a pair P with adhesion laws (physics/adhesion.py)
  adh_gap_P                      m      its smallest asperity gap (a face pair)

Adding a column: a ColumnSpec beside its record's dataclass, and its line in for_run below
(when a run has it).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from microrobot.kernel.loop import AXIS_COLUMNS, AxisRecord
from microrobot.physics.adhesion import ADHESION_COLUMNS, ADHESION_GAP_COLUMNS, AdhesionPairRecord
from microrobot.physics.monitors import (CONTACT_COLUMN, GAP_COLUMN, PART_COLUMNS, PIN_HOLE_COLUMNS,
                                        ContactMonitorRecord)
from microrobot.physics.sensors import FLEXURE, GRIP_COLUMN, MEASURED_COLUMN, SITE, VECTOR_COLUMNS, ForceSensorRecord
from microrobot.schema.records import ColumnSpec, dtype_of, flat_offset

# The flat record arrays a column may read, by name: kernel.run_until's `flats` is built in this order
# (sim.py: tuple(flats[name] for name in FLATS)), a column's `flat` is its index here.
FLATS = ("axes", "sensors", "contacts", "adhesion")
RECORDS = {"axes": AxisRecord, "sensors": ForceSensorRecord, "contacts": ContactMonitorRecord,
           "adhesion": AdhesionPairRecord}
UNITS = {  # per stage kind's unit: linear (m) / rotary (rad)
    "position": {"m": "m", "rad": "rad"},
    "velocity": {"m": "m/s", "rad": "rad/s"},
    "acceleration": {"m": "m/s^2", "rad": "rad/s^2"},
    "force": {"m": "N", "rad": "N*m"},
    "current": {"m": "A", "rad": "A"},
}

# The controller's outputs (control/registry.py AxisControlRecord), per axis in closed loop, and the force
# law's desired force on the force axis.
CONTROL_COLUMNS = (
    ColumnSpec("pos_des", "position", "control.out.x_d", "position reference x_d", "motion"),
    ColumnSpec("vel_des", "velocity", "control.out.v_d", "its rate (the estimator's under force control)", "motion"),
    ColumnSpec("acc_des", "acceleration", "control.out.a_d", "its acceleration", "motion"),
    ColumnSpec("s", "velocity", "control.out.s", "sliding surface s = e2 + lambda*e1", "motion"),
    ColumnSpec("f_friction_est", "force", "control.out.f_hat", "the observer's friction estimate", "motion"),
)
DESIRED_COLUMN = ColumnSpec("f_desired", "N", "control.force.desired_n", "desired contact force (0 while force "
                            "control is off)", "force", "", "force control")
PLAIN_COLUMNS = (CONTACT_COLUMN, GAP_COLUMN, MEASURED_COLUMN, DESIRED_COLUMN, GRIP_COLUMN, *PART_COLUMNS,
                 *VECTOR_COLUMNS, *PIN_HOLE_COLUMNS, *ADHESION_COLUMNS, *ADHESION_GAP_COLUMNS)  # every column that is no axis's, in a run's order
TIME_DOC = "time of the row (the state at the start of the physics step)"


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a run: name, SI unit, meaning, panel group, and where the kernel reads it."""

    name: str
    unit: str
    doc: str
    group: str  # the panel it is drawn in (ColumnSpec.group; "time" for t)
    owner: str  # the axis (an axis column), else ""
    flat: int  # index into FLATS (-1: time)
    index: int  # float64 index within that flat array


def _unit(spec: ColumnSpec, kind_unit: str) -> str:
    return UNITS[spec.quantity][kind_unit] if spec.quantity in UNITS else spec.quantity


def _column(spec: ColumnSpec, flat: str, i: int, name: str | None = None, unit: str | None = None,
            owner: str = "") -> Column:
    dt = dtype_of(RECORDS[flat])
    return Column(name or spec.key, unit or spec.quantity, spec.doc, spec.group, owner, FLATS.index(flat),
                  i * (dt.itemsize // 8) + flat_offset(dt, spec.field))


def for_run(axes, closed_loop: bool, force_axis: int | None, sensors: list[tuple[str, int]],
            monitors: list[str], part_in_play: bool = False, adhesion: tuple[str, ...] = ()) -> list[Column]:
    """The columns of a run. axes: (name, kind unit 'm' or 'rad') in axis order; closed_loop: any axis
    under motion or force control; force_axis: the index of the axis under force control (None: none);
    sensors: (name, source) of the force sensors in record order (sim.sensor_names); monitors: the
    contact monitors' names in record order; part_in_play: a task that handles parts (their forces,
    the grip force); adhesion: the pairs with adhesion laws on, in record order (their columns come last)."""
    cols = [Column("t", "s", TIME_DOC, "time", "", -1, 0)]
    specs = AXIS_COLUMNS + (CONTROL_COLUMNS if closed_loop else ())
    for j, (name, kind_unit) in enumerate(axes):
        cols += [_column(c, "axes", j, f"{name}.{c.key}", _unit(c, kind_unit), name) for c in specs]
    names = [n for n, _ in sensors]
    tool_source = dict(sensors).get("tool")
    for c in (CONTACT_COLUMN, GAP_COLUMN):
        cols.append(_column(c, "contacts", monitors.index(c.of)))
    if force_axis is not None:
        cols.append(_column(MEASURED_COLUMN, "sensors", names.index(MEASURED_COLUMN.of)))
        cols.append(_column(DESIRED_COLUMN, "axes", force_axis))
    if part_in_play and GRIP_COLUMN.of in names:
        cols.append(_column(GRIP_COLUMN, "sensors", names.index(GRIP_COLUMN.of)))
    for c in PART_COLUMNS:
        if part_in_play and c.of in monitors:
            cols.append(_column(c, "contacts", monitors.index(c.of)))
    if closed_loop and tool_source in (SITE, FLEXURE):  # last: the columns before keep their places
        cols += [_column(c, "sensors", names.index(c.of)) for c in VECTOR_COLUMNS]
    cols += [_column(c, "contacts", monitors.index(c.of)) for c in PIN_HOLE_COLUMNS if c.of in monitors]
    cols += [_column(c, "adhesion", list(adhesion).index(c.of)) for c in ADHESION_COLUMNS + ADHESION_GAP_COLUMNS
             if c.of in adhesion]
    return cols


def sources(columns: list[Column]) -> np.ndarray:
    """(n, 2) int64: each column's flat array and index, for the kernel's row gather."""
    return np.array([[c.flat, c.index] for c in columns], dtype=np.int64)


def group_of(name: str) -> str:
    """The declared group of column `name` (a run's registry carries it; this is for rows given by name)."""
    if name == "t":
        return "time"
    if "." in name:
        key = name.split(".", 1)[1]
        return next((c.group for c in AXIS_COLUMNS + CONTROL_COLUMNS if c.key == key), "motion")
    return next((c.group for c in PLAIN_COLUMNS if c.key == name), "signals")


def reference_table() -> str:
    """The column reference as a Markdown table (README, `microrobot columns`)."""
    lines = ["| column | unit | meaning |", "|---|---|---|", f"| `t` | s | {TIME_DOC} |"]
    for c in AXIS_COLUMNS + CONTROL_COLUMNS:
        units = " / ".join(dict.fromkeys(UNITS[c.quantity].values()))
        scope = "" if c in AXIS_COLUMNS else " (closed loop)"
        lines.append(f"| `A.{c.key}` | {units} | {c.doc}{scope} |")
    for c in PLAIN_COLUMNS:
        lines.append(f"| `{c.key}` | {c.quantity} | {c.doc}{f' ({c.scope})' if c.scope else ''} |")
    return "\n".join(lines)
