"""The output columns: one registry of (name, unit, source) for every time-series column.

The same registry gives the kernel's row writes (each column is gathered from
a field of a kernel record, viewed as flat float64), the header of the
time-series files, the recorder's panels and the README's column table
(`microrobot columns`). Units follow the stage kind (m or rad, N or N*m).

  t                              s      time of the row (the state at the start of the step)
  A.pos, A.vel, A.z, A.f_friction, A.f_ripple, A.current, A.f_motor      every axis
  A.pos_des, A.vel_des, A.acc_des, A.s, A.f_friction_est                 closed-loop runs
  f_contact                      N      the tip-wafer contact force (MuJoCo's solved force)
  tip_gap                        m      the tip-wafer distance (MuJoCo's geom distance sensor)
  f_measured, f_desired          N      force control: what the force sensor gave the
                                        controller, and what it was asked for
"""
from __future__ import annotations

import dataclasses

import numpy as np

from microrobot.records import dtype_of, flat_offset

# Which flat record array a column reads (kernel.run_until's `flats`).
FLAT_AXES, FLAT_SENSORS, FLAT_CONTACTS = range(3)
UNITS = {  # per stage kind's unit: linear (m) / rotary (rad)
    "position": {"m": "m", "rad": "rad"},
    "velocity": {"m": "m/s", "rad": "rad/s"},
    "acceleration": {"m": "m/s^2", "rad": "rad/s^2"},
    "force": {"m": "N", "rad": "N*m"},
    "current": {"m": "A", "rad": "A"},
}


@dataclasses.dataclass(frozen=True)
class ColumnSpec:
    """A kind of column: what it is and which record field holds it."""

    key: str  # the column name (for axis columns: A.key)
    quantity: str  # a key of UNITS, or a plain unit for non-axis columns
    field: str  # dotted path of the record field
    doc: str


AXIS_COLUMNS = (
    ColumnSpec("pos", "position", "out.pos", "position (true, from MuJoCo)"),
    ColumnSpec("vel", "velocity", "out.vel", "velocity (true)"),
    ColumnSpec("z", "position", "out.z", "LuGre bristle deflection of the plant"),
    ColumnSpec("f_friction", "force", "out.f_friction", "plant friction force (LuGre)"),
    ColumnSpec("f_ripple", "force", "out.f_ripple", "plant force ripple"),
    ColumnSpec("current", "current", "out.current", "motor current"),
    ColumnSpec("f_motor", "force", "out.f_motor", "motor force K_f * current"),
)
CONTROL_COLUMNS = (
    ColumnSpec("pos_des", "position", "control.out.x_d", "position reference x_d"),
    ColumnSpec("vel_des", "velocity", "control.out.v_d", "its rate (the estimator's under force control)"),
    ColumnSpec("acc_des", "acceleration", "control.out.a_d", "its acceleration"),
    ColumnSpec("s", "velocity", "control.out.s", "sliding surface s = e2 + lambda*e1"),
    ColumnSpec("f_friction_est", "force", "control.out.f_hat", "the observer's friction estimate"),
)
CONTACT_COLUMN = ColumnSpec("f_contact", "N", "force_n", "tip-wafer contact force (MuJoCo's solved normal force)")
GAP_COLUMN = ColumnSpec("tip_gap", "m", "gap_m", "tip-wafer gap: MuJoCo's distance between the tip and the wafer "
                        "(negative: penetration)")
MEASURED_COLUMN = ColumnSpec("f_measured", "N", "measured", "force-sensor reading the controller used (tared "
                             "once force control starts)")
DESIRED_COLUMN = ColumnSpec("f_desired", "N", "control.force.desired_n", "desired contact force (0 while force "
                            "control is off)")
GRIP_COLUMN = ColumnSpec("f_grip", "N", "measured", "grip-force sensor reading (a gripper; tared before each grasp)")
# A pick-and-place run's handled part: the true contact forces on it (contact monitors).
PART_COLUMNS = (ColumnSpec("f_part_wafer", "N", "force_n", "part-wafer contact force (MuJoCo's, true)"),
                ColumnSpec("f_part_finger", "N", "force_n", "part-left finger contact force (true)"))
PART_MONITORS = {"f_part_wafer": "part_wafer", "f_part_finger": "part_finger_left"}


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a run: name, SI unit, meaning, panel group, and where the kernel reads it."""

    name: str
    unit: str
    doc: str
    group: str  # "time", "axis", "force"
    owner: str  # the axis (group "axis"), else ""
    flat: int  # FLAT_* (-1: time)
    index: int  # float64 index within that flat array


def _unit(spec: ColumnSpec, kind_unit: str) -> str:
    return UNITS[spec.quantity][kind_unit] if spec.quantity in UNITS else spec.quantity


def for_run(axes, closed_loop: bool, force_axis: int | None, force_sensor: int | None,
            grip_sensor: int | None = None, monitors: list[str] | None = None) -> list[Column]:
    """The columns of a run. axes: (name, kind unit 'm' or 'rad') in axis order; closed_loop: any
    axis under motion or force control; force_axis/force_sensor: indices under force control;
    grip_sensor: index of the grip-force sensor; monitors: the contact monitors' names, in order
    (a handled part's monitors add its contact forces)."""
    from microrobot.kernel import AxisRecord
    from microrobot.monitors import ContactMonitorRecord
    from microrobot.physics.sensors import ForceSensorRecord

    def index(cls, i: int, path: str) -> int:
        dt = dtype_of(cls)
        return i * (dt.itemsize // 8) + flat_offset(dt, path)

    cols = [Column("t", "s", "time of the row (the state at the start of the physics step)", "time", "", -1, 0)]
    specs = AXIS_COLUMNS + (CONTROL_COLUMNS if closed_loop else ())
    for j, (name, kind_unit) in enumerate(axes):
        cols += [Column(f"{name}.{c.key}", _unit(c, kind_unit), c.doc, "axis", name, FLAT_AXES,
                        index(AxisRecord, j, c.field)) for c in specs]
    cols.append(Column(CONTACT_COLUMN.key, "N", CONTACT_COLUMN.doc, "force", "", FLAT_CONTACTS,
                       index(ContactMonitorRecord, 0, CONTACT_COLUMN.field)))
    cols.append(Column(GAP_COLUMN.key, "m", GAP_COLUMN.doc, "gap", "", FLAT_CONTACTS,
                       index(ContactMonitorRecord, 0, GAP_COLUMN.field)))
    if force_axis is not None:
        cols.append(Column(MEASURED_COLUMN.key, "N", MEASURED_COLUMN.doc, "force", "", FLAT_SENSORS,
                           index(ForceSensorRecord, force_sensor, MEASURED_COLUMN.field)))
        cols.append(Column(DESIRED_COLUMN.key, "N", DESIRED_COLUMN.doc, "force", "", FLAT_AXES,
                           index(AxisRecord, force_axis, DESIRED_COLUMN.field)))
    if grip_sensor is not None:
        cols.append(Column(GRIP_COLUMN.key, "N", GRIP_COLUMN.doc, "force", "", FLAT_SENSORS,
                           index(ForceSensorRecord, grip_sensor, GRIP_COLUMN.field)))
    for c in PART_COLUMNS:
        if monitors and PART_MONITORS[c.key] in monitors:
            cols.append(Column(c.key, "N", c.doc, "force", "", FLAT_CONTACTS,
                               index(ContactMonitorRecord, monitors.index(PART_MONITORS[c.key]), c.field)))
    return cols


def sources(columns: list[Column]) -> np.ndarray:
    """(n, 2) int64: each column's flat array and index, for the kernel's row gather."""
    return np.array([[c.flat, c.index] for c in columns], dtype=np.int64)


def reference_table() -> str:
    """The column reference as a Markdown table (README, `microrobot columns`)."""
    lines = ["| column | unit | meaning |", "|---|---|---|", "| `t` | s | time of the row (the state at the start "
             "of the physics step) |"]
    for c in AXIS_COLUMNS + CONTROL_COLUMNS:
        units = " / ".join(dict.fromkeys(UNITS[c.quantity].values()))
        scope = "" if c in AXIS_COLUMNS else " (closed loop)"
        lines.append(f"| `A.{c.key}` | {units} | {c.doc}{scope} |")
    for c, scope in ((CONTACT_COLUMN, ""), (GAP_COLUMN, ""), (MEASURED_COLUMN, " (force control)"), (DESIRED_COLUMN, " (force control)"),
                     (GRIP_COLUMN, " (pick-and-place)")) + tuple((c, " (pick-and-place runs only)") for c in PART_COLUMNS):
        lines.append(f"| `{c.key}` | {c.quantity} | {c.doc}{scope} |")
    return "\n".join(lines)
