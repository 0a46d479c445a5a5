"""Rerun recording of a run: the only module in the project that imports rerun.

The recorder *reads* the simulation's results; it never drives the simulation.
The runner hands it each chunk of time-series rows (the same float64 rows that
go to timeseries.csv, columns `Simulation.columns`, SI units) and it turns them
into a Rerun recording on the `sim_time` timeline (a duration timeline, in
nanoseconds: Rerun's resolution):

3D (only with `built=`, the compiled model)
  scene                              view coordinates (MuJoCo is right-handed, Z up)
  scene/<body>                       the body's world pose: static for bodies no axis
                                     moves, else one Transform3D per display bin,
                                     from MuJoCo forward kinematics of the `<axis>.pos`
                                     columns (own MjData, mj_kinematics)
  scene/<body>/geoms/<geom>          static: the geom's pose in its body + its shape
  scene/<body>/sites/<site>          static: the site's pose in its body (no shape)
  <tip entity>/closeup               the close-up view's frame: the tip, in millimetres

Signals (one scalar series per column, SeriesLines name carries the unit), by the
column's declared group (kernel/columns.py; records.ColumnSpec.group):
  axes/<axis>/<quantity>             group "motion": per-axis columns (`x.pos` -> axes/x/pos), SI
  force/<name>                       groups "force" (f_contact, f_measured, f_desired),
                                     "grip" (f_grip, the part's forces) and "force_vector"
                                     (f_measured_x, _y, _z): shown in uN, the one display
                                     scaling; timeseries.csv stays SI. One panel per group.
  gap/tip_wafer                      group "gap": the tip_gap column (m), shown in um
  signals/<name>                     any other column (group "signals"), SI

Events
  events                             TextLog: first contact, contact lost/regained
                                     (found in f_contact as rows arrive) and whatever
                                     the runner logs (errors, limit hits)

Decimation ("display rate"): time is cut into bins of 1/display_rate_hz
(default 1 kHz, i.e. 1 ms bins = 10 rows at the usual 10 kHz row rate). For
every series and bin the recorder keeps the first sample attaining the bin's
minimum and the first attaining its maximum, in time order (one sample when
they coincide, e.g. a constant signal), with their own timestamps and exact
values. So at most 2 samples per bin and series (<= 2 kHz), nothing invented,
and every peak survives: a 1 ms contact spike shows its true maximum.
Body poses take the first row of each bin (<= 1 kHz). A bin is emitted once a
row of a later bin has arrived, so the last, possibly partial, bin of every
batch is carried over to the next one and flushed on close().

Everything is logged with `send_columns`, one call per series for a whole block
of rows, never per physics step or per row. Blocks go out at most every
`send_interval_s` of wall time (0.25 s with a viewer attached, 2 s when only
writing the file), the first at once; the .rrd file and any viewer connection
are written by Rerun's own threads. With a viewer attached
(--spawn/--connect) the data therefore streams while the run goes, a few
updates per second.

Precision: scalars are float64 (the CSV's values exactly; uN = N * 1e6); sim_time
is rounded to the nearest ns; Rerun stores transforms as float32, so 3D poses
resolve ~4 nm at 5 cm from the origin (plenty for display; the plots are exact).

The close-up view: Rerun's 3D eye clips everything nearer than 0.01 scene units
(hard-coded in re_view_spatial/src/eye.rs), 1 cm in metres, which makes a
sub-millimetre close-up impossible in a metre frame. The close-up is therefore
rooted at `<tip entity>/closeup`, a child frame of the tip scaled by 1e-3: in
that view one unit is a millimetre, the near plane is 10 um, and because the
frame rides on the tip, the camera follows it.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from microrobot.kernel.columns import group_of

if TYPE_CHECKING:
    from microrobot.plant.model import BuiltModel

_log = logging.getLogger(__name__)

APP_ID = "microrobot"
TIMELINE = "sim_time"

DISPLAY_RATE_HZ = 1000.0  # bins per simulated second (see module docstring)
LIVE_SEND_INTERVAL_S = 0.25  # wall time between sends with a viewer attached: a few updates per second
FILE_SEND_INTERVAL_S = 2.0  # wall time between sends when only writing the .rrd
# Rows within this fraction of a bin before a bin boundary count to the next bin,
# so that t = k*dt rounding (0.0009999999999 for 1 ms) never splits bins unevenly.
_BIN_EPS = 1e-6

UN_PER_N = 1e6  # display scaling of the force panel: N -> uN
MM_PER_M = 1e3

UM_PER_M = 1e6  # display scaling of the tip-wafer gap: m -> um

# Root entity paths.
SCENE = "scene"
AXES = "axes"
FORCE = "force"
GAP = "gap/tip_wafer"
GAP_COLUMN = "tip_gap"  # logged under GAP, in um
SIGNALS = "signals"
EVENTS = "events"
CAMERA = "camera"  # the microscope camera's images (robot/camera.py), each at the time it was taken

# The least y span a plot shows, by the series' SI unit: a constant signal stays a flat line at its
# value instead of being autoscaled to floating-point noise (x.pos at 0 +- 1e-22 m reads as chatter).
MIN_Y_SPAN = {"m": 1e-9, "rad": 1e-8, "m/s": 1e-9, "rad/s": 1e-8, "m/s^2": 1e-6, "rad/s^2": 1e-5,
              "N": 1e-6, "N*m": 1e-7, "A": 1e-5}
GAP_VIEW_SPAN_UM = 20.0  # the gap plot spans this above the closest approach [um]; travel runs off the top
LEGEND_HEADROOM = 0.45  # fraction of the data's span added above it, where a plot's legend sits

# The close-up view's frame under the tip, scaled to millimetres (see module docstring).
CLOSEUP_FRAME = "closeup"
CLOSEUP_EYE_OFFSET_M = np.array([-1.0e-3, -2.5e-3, 2.5e-3])  # camera offset from the tip, world axes

SPAWN_HOST, SPAWN_PORT = "127.0.0.1", 9876  # where a viewer started by --spawn listens: this machine only
SPAWN_URL = f"rerun+http://{SPAWN_HOST}:{SPAWN_PORT}/proxy"


def spawn_viewer(viewer: str | None) -> None:
    """Start a Rerun viewer (the executable `viewer`, else `rerun` on PATH) listening on 127.0.0.1
    only: the viewer's own default binds every interface (0.0.0.0), which would let anyone on the
    network stream into it or read what it holds. Detached, so it outlives the run."""
    import rerun_bindings

    rerun_bindings.spawn(port=SPAWN_PORT, memory_limit="75%", server_memory_limit="1GiB", hide_welcome_screen=False,
                         detach_process=True, executable_name="rerun", executable_path=viewer,
                         extra_args=["--bind", SPAWN_HOST], extra_env=[("RERUN_APP_ONLY", "true")])

MAX_CONTACT_EVENTS = 200  # chattering contact would otherwise flood the event log
PART_RGB = (217, 204, 77)  # micro-parts not in play

# Per-axis quantities grouped into one time-series view each, in panel order:
# (view title, quantities). Quantities not listed go to one view per unit.
AXIS_GROUPS = (
    ("position", ("pos", "pos_des")),
    ("velocity", ("vel", "vel_des")),
    ("acceleration", ("acc_des",)),
    ("drive and friction force", ("f_motor", "f_friction", "f_friction_est")),
    ("ripple", ("f_ripple",)),
    ("current", ("current",)),
    ("sliding surface", ("s",)),
    ("bristle deflection", ("z",)),
)
FORCE_ORDER = ("f_contact", "f_measured", "f_desired")
# The groups drawn in newtons (under force/, in uN), one panel each: (group, panel title, row share).
FORCE_PANELS = (("force", "Contact force [uN]", 3), ("grip", "Grip and part forces [uN]", 3),  # (one row)
                ("force_vector", "Measured force vector, world [uN]", 2))
FORCE_GROUPS = tuple(g for g, _, _ in FORCE_PANELS)
FORCE_ROW = ("force", "grip")  # drawn side by side in one row
# Columns drawn only while force control uses the sensor (f_desired > 0): the tool sensor's readings.
MASKED_UNTIL_FORCE = ("f_measured", "f_measured_x", "f_measured_y", "f_measured_z")
FORCE_LABEL = {"f_contact": "f_contact (true)"}

# Series colours, so that lines sharing a view differ: true values blue, desired green,
# estimates orange, measured red, the motor force purple; other columns get Rerun's own.
_BLUE, _GREEN, _ORANGE, _RED, _PURPLE = (31, 119, 180), (44, 160, 44), (255, 127, 14), (214, 39, 40), (148, 103, 189)
_COLOURS = {"f_measured": _RED, "f_desired": _GREEN, "f_motor": _PURPLE, "tip_gap": _BLUE,
            "f_measured_x": _RED, "f_measured_y": _GREEN, "f_measured_z": _BLUE}
_COLOUR_NAMES = {_BLUE: "blue", _GREEN: "green", _ORANGE: "orange", _RED: "red", _PURPLE: "purple"}
_TRUE_QUANTITIES = ("pos", "vel", "z", "f_friction", "f_ripple", "current", "s", "f_contact")


def _colour(quantity: str) -> tuple[int, int, int] | None:
    if quantity in _COLOURS:
        return _COLOURS[quantity]
    if quantity.endswith("_des"):
        return _GREEN
    if quantity.endswith("_est"):
        return _ORANGE
    return _BLUE if quantity in _TRUE_QUANTITIES else None


# MuJoCo viewers show geom groups 0-2 by default; 3-5 are for collision-only or hidden geoms.
VISIBLE_GEOM_GROUPS = (0, 1, 2)
_MJ_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


def _part(name: str) -> str:
    """One entity-path part: MuJoCo names may contain '/' (MjSpec attach prefixes)."""
    return rr.escape_entity_path_part(name)


def entity_path(column: str, unit: str = "", group: str | None = None) -> str:
    """timeseries.csv column -> Rerun entity path, by the column's group (None: its declared one,
    columns.group_of; the unit is not consulted).

    "x.pos" -> "axes/x/pos"; a column of a force group -> "force/<name>" (logged in uN);
    tip_gap -> "gap/tip_wafer"; any other column -> "signals/<name>".
    """
    group = group or group_of(column)
    if "." in column:
        axis, quantity = column.split(".", 1)
        return f"{AXES}/{_part(axis)}/{_part(quantity)}"
    if column == GAP_COLUMN:
        return GAP
    if group in FORCE_GROUPS:
        return f"{FORCE}/{_part(column)}"
    return f"{SIGNALS}/{_part(column)}"


def _display_scale(path: str) -> float:
    """The one display scaling of each panel: uN for forces, um for the gap, SI otherwise."""
    if path.startswith(FORCE + "/"):
        return UN_PER_N
    return UM_PER_M if path == GAP else 1.0


def _time_column(t_s: np.ndarray) -> rr.TimeColumn:
    """sim_time column, rounded to the nearest ns (Rerun's float path truncates, which
    would put 0.0007 s at 699999 ns)."""
    ns = np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.view("timedelta64[ns]"))


def bin_index(t_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Display bin of each time (bin k covers [k, k+1) / rate_hz)."""
    return np.floor(np.asarray(t_s) * rate_hz + _BIN_EPS).astype(np.int64)


def bin_extrema(bins: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per bin and column, the row index of the first minimum and of the first maximum.

    bins: (n,) non-decreasing bin ids; values: (n, k). Returns (starts, imin, imax):
    starts (nb,) the first row of each bin, imin/imax (nb, k) row indices into values.
    A NaN in a bin is both its min and max (numpy's argmin/argmax), so it is kept.
    Vectorised over bins and columns: uniform bins are a reshape, uneven ones are
    padded with +-inf, which can never win.
    """
    n = len(bins)
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    counts = np.diff(np.r_[starts, n])
    nb, width = len(starts), int(counts.max())
    if np.all(counts == width):
        v = values.reshape(nb, width, values.shape[1])
        imin, imax = v.argmin(axis=1), v.argmax(axis=1)
    else:
        seg = np.repeat(np.arange(nb), counts)
        pos = np.arange(n) - starts[seg]
        pad = np.full((nb, width, values.shape[1]), np.inf)
        pad[seg, pos] = values
        imin = pad.argmin(axis=1)
        pad.fill(-np.inf)
        pad[seg, pos] = values
        imax = pad.argmax(axis=1)
    return starts, imin + starts[:, None], imax + starts[:, None]


def minmax_indices(imin: np.ndarray, imax: np.ndarray) -> np.ndarray:
    """Row indices to keep for one series: per bin min and max in time order, once each."""
    lo, hi = np.minimum(imin, imax), np.maximum(imin, imax)
    idx = np.stack([lo, hi], axis=1).ravel()
    keep = np.ones(idx.shape, dtype=bool)
    keep[1::2] = hi != lo
    return idx[keep]


@dataclass
class _Series:
    column: int  # index into the rows
    path: str
    scale: float  # display scaling (1 for SI, 1e6 for the force panel)
    group: str = "signals"  # the column's declared group: its panel


class _Scene:
    """The compiled model as Rerun geometry, and body poses from recorded axis positions.

    Keeps its own MjData: the simulation's is never touched.
    """

    def __init__(self, built: BuiltModel, columns: list[str], free_qpos_adr: np.ndarray | None = None):
        m = built.model
        self.model = m
        self.data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, self.data)  # poses at qpos0, for the static bodies
        self.body_paths = [f"{SCENE}/{_part(self._name(mujoco.mjtObj.mjOBJ_BODY, b))}" for b in range(m.nbody)]

        # Axis positions -> qpos addresses (axes without a pos column keep qpos0).
        col = {c: i for i, c in enumerate(columns)}
        pairs = [(col[f"{a.name}.pos"], a.qpos_adr) for a in built.axes if f"{a.name}.pos" in col]
        # Free bodies (micro-parts): their qpos come as extra columns after the named ones.
        free = np.asarray(free_qpos_adr if free_qpos_adr is not None else [], dtype=np.int64)
        pairs += [(len(columns) + k, int(adr)) for k, adr in enumerate(free)]
        self.pos_cols = np.array([p[0] for p in pairs], dtype=np.int64)
        self.qpos_adr = np.array([p[1] for p in pairs], dtype=np.int64)
        # Joints coupled to an axis by a joint equality (the gripper's second finger):
        # q1 - q1_0 = poly(q2 - q2_0), MuJoCo's own rule, so they are posed too.
        self.coupled = []
        for e in range(m.neq):
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj2id[e] >= 0:
                lead = int(m.jnt_qposadr[m.eq_obj2id[e]])
                if lead in set(self.qpos_adr.tolist()):
                    self.coupled.append((int(m.jnt_qposadr[m.eq_obj1id[e]]), lead, np.array(m.eq_data[e, :5])))

        # Bodies that an axis moves: an axis joint on the body or on any ancestor.
        axis_joints = {j for j in range(m.njnt) if int(m.jnt_qposadr[j]) in set(self.qpos_adr.tolist())}
        moving = np.zeros(m.nbody, dtype=bool)
        for b in range(1, m.nbody):  # parents come before children in MuJoCo's body order
            own = any(int(m.body_jntadr[b]) + k in axis_joints for k in range(int(m.body_jntnum[b])))
            moving[b] = own or moving[m.body_parentid[b]]
        self.moving = np.flatnonzero(moving)
        self.tip_path = self._find_tip()
        # The tip frame's world rotation at qpos0, for the close-up camera (before poses()
        # reuses self.data).
        if self.tip_path is not None:
            _, i, kind = self.tip_path
            xmat = self.data.geom_xmat if kind == "geom" else self.data.site_xmat
            self._tip_rot = np.array(xmat[i]).reshape(3, 3)

    def _name(self, obj: mujoco.mjtObj, i: int) -> str:
        name = mujoco.mj_id2name(self.model, obj, i)
        if name:
            return name
        prefix = {mujoco.mjtObj.mjOBJ_BODY: "body", mujoco.mjtObj.mjOBJ_GEOM: "geom",
                  mujoco.mjtObj.mjOBJ_SITE: "site"}[obj]
        return "world" if obj == mujoco.mjtObj.mjOBJ_BODY and i == 0 else f"{prefix}_{i}"

    def geom_path(self, g: int) -> str:
        b = int(self.model.geom_bodyid[g])
        return f"{self.body_paths[b]}/geoms/{_part(self._name(mujoco.mjtObj.mjOBJ_GEOM, g))}"

    def site_path(self, s: int) -> str:
        b = int(self.model.site_bodyid[s])
        return f"{self.body_paths[b]}/sites/{_part(self._name(mujoco.mjtObj.mjOBJ_SITE, s))}"

    def _find_tip(self) -> tuple[str, int, str] | None:
        """(entity path, geom/site id, "geom"/"site") of the geom named `tip`, else the site
        named `tip`; None if neither exists (no close-up view then)."""
        m = self.model
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tip")
        if g >= 0:
            return self.geom_path(g), g, "geom"
        s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        if s >= 0:
            return self.site_path(s), s, "site"
        return None

    @property
    def closeup_path(self) -> str | None:
        return f"{self.tip_path[0]}/{CLOSEUP_FRAME}" if self.tip_path else None

    # --- static logging -----------------------------------------------------------

    def log_static(self, stream: rr.RecordingStream) -> int:
        """Geometry, local frames and static body poses. Returns the number of geoms logged."""
        m, d = self.model, self.data
        rr.log(SCENE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=stream)
        moving = set(self.moving.tolist())
        for b in range(m.nbody):
            if b not in moving:
                rr.log(self.body_paths[b], _transform(d.xpos[b], d.xquat[b]), static=True, recording=stream)
        n_geoms = 0
        for g in range(m.ngeom):
            shape = self._shape(g)
            if shape is None:
                continue
            path = self.geom_path(g)
            rr.log(path, _transform(m.geom_pos[g], m.geom_quat[g]), shape, static=True, recording=stream)
            n_geoms += 1
        for s in range(m.nsite):
            rr.log(self.site_path(s), _transform(m.site_pos[s], m.site_quat[s]), static=True, recording=stream)
        if self.tip_path is not None:
            # Child units are millimetres: parent point = 1e-3 * child point.
            rr.log(self.closeup_path, rr.Transform3D(scale=1.0 / MM_PER_M), static=True, recording=stream)
        return n_geoms

    def _rgba(self, g: int) -> np.ndarray:
        m = self.model
        rgba = np.array(m.geom_rgba[g], dtype=np.float32)
        mat = int(m.geom_matid[g])
        if mat >= 0 and np.allclose(rgba, _MJ_DEFAULT_RGBA):  # MuJoCo: material colour unless geom rgba set
            rgba = np.array(m.mat_rgba[mat], dtype=np.float32)
        return np.clip(np.round(rgba * 255), 0, 255).astype(np.uint8)

    def _shape(self, g: int):
        """The Rerun archetype drawing geom g in its own frame, or None if not drawn."""
        m = self.model
        rgba = self._rgba(g)
        if int(m.geom_group[g]) not in VISIBLE_GEOM_GROUPS or rgba[3] == 0:
            return None
        T = mujoco.mjtGeom
        kind, size = int(m.geom_type[g]), np.array(m.geom_size[g], dtype=np.float64)
        colors = [rgba]
        if kind == T.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_CYLINDER:  # MuJoCo: radius, half-length along local z; Rerun: centred on z
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_CAPSULE:  # Rerun's capsule runs from z=0 to z=length
            return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                 colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_PLANE:  # size 0 means infinite: draw it as large as the model
            extent = max(float(m.stat.extent), 1e-3)
            hx, hy = (size[0] if size[0] > 0 else extent), (size[1] if size[1] > 0 else extent)
            return rr.Boxes3D(half_sizes=[[hx, hy, 0.0]], colors=colors, fill_mode="solid")
        if kind == T.mjGEOM_MESH:
            mesh = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
            f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
            return rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv], triangle_indices=m.mesh_face[f0:f0 + nf],
                             albedo_factor=rgba, face_rendering=rr.components.MeshFaceRendering.DoubleSided)
        if kind == T.mjGEOM_HFIELD:
            return self._hfield(int(m.geom_dataid[g]), rgba)
        return None  # SDF and future types: not drawn

    def _hfield(self, h: int, rgba: np.ndarray) -> rr.Mesh3D:
        """Height field top surface: (nrow x ncol) elevations over [-rx, rx] x [-ry, ry]."""
        m = self.model
        nrow, ncol = int(m.hfield_nrow[h]), int(m.hfield_ncol[h])
        rx, ry, rz, _base = m.hfield_size[h]
        adr = int(m.hfield_adr[h])
        z = np.asarray(m.hfield_data[adr:adr + nrow * ncol]).reshape(nrow, ncol) * rz
        x, y = np.meshgrid(np.linspace(-rx, rx, ncol), np.linspace(-ry, ry, nrow))
        verts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        i = np.arange(nrow * ncol).reshape(nrow, ncol)
        a, b, c, dd = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
        tris = np.concatenate([np.stack([a, b, dd], 1), np.stack([a, dd, c], 1)]).astype(np.uint32)
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, albedo_factor=rgba,
                         face_rendering=rr.components.MeshFaceRendering.DoubleSided)

    # --- poses ------------------------------------------------------------------

    def poses(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, nmoving, 3) and xyzw quaternions (n, nmoving, 4) of the moving
        bodies for each row, by forward kinematics of the rows' axis positions.

        One mj_kinematics per row: rows are already decimated to one per display bin.
        """
        m, d = self.model, self.data
        n = len(rows)
        qpos = np.tile(m.qpos0, (n, 1))
        qpos[:, self.qpos_adr] = rows[:, self.pos_cols]
        for follower, lead, c in self.coupled:
            dq = qpos[:, lead] - m.qpos0[lead]
            qpos[:, follower] = m.qpos0[follower] + c[0] + dq * (c[1] + dq * (c[2] + dq * (c[3] + dq * c[4])))
        # Whole-array copies inside the loop, the selection after it: ~1 us per row
        # instead of ~3 us with fancy indexing per row.
        xpos = np.empty((n, m.nbody, 3))
        xquat = np.empty((n, m.nbody, 4))
        qp, xp, xq, kinematics = d.qpos, d.xpos, d.xquat, mujoco.mj_kinematics
        for i in range(n):
            qp[:] = qpos[i]
            kinematics(m, d)
            xpos[i] = xp
            xquat[i] = xq
        xpos, xquat = xpos[:, self.moving], xquat[:, self.moving]
        return xpos, xquat[..., [1, 2, 3, 0]]  # MuJoCo wxyz -> Rerun xyzw

    def closeup_eye(self) -> tuple[list[float], list[float]]:
        """Close-up camera position and up vector in the tip frame [mm], from a world-axes
        offset at qpos0 (so that "up" is world up even if the tip frame is rotated)."""
        rot = self._tip_rot
        eye = rot.T @ CLOSEUP_EYE_OFFSET_M * MM_PER_M
        up = rot.T @ np.array([0.0, 0.0, 1.0])
        return eye.tolist(), up.tolist()


def _y_axis(lo: float, hi: float, min_span: float, headroom: float) -> rrb.ScalarAxis:
    """A y range over [lo, hi] at least min_span wide (about the data's middle), with `headroom`
    times the span added above the data (where the legend sits) and a 5 % margin below."""
    span = hi - lo
    if span < min_span:
        mid = (lo + hi) / 2
        lo, hi, span = mid - min_span / 2, mid + min_span / 2, min_span
    return rrb.ScalarAxis(range=(lo - 0.05 * span, hi + (0.05 + headroom) * span))


def _transform(pos, quat_wxyz) -> rr.Transform3D:
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return rr.Transform3D(translation=np.asarray(pos, dtype=np.float64), quaternion=q[[1, 2, 3, 0]])


class Recorder:
    """Streams time-series batches (and, with `built`, the 3D scene) to a .rrd file and/or a viewer.

    columns/units: the rows' columns (column 0 is t [s]) and their SI units; or the run's
        column registry (a list of columns.Column) alone.
    path: the .rrd file (None: none). spawn: start a viewer and stream to it (viewer: its
    executable; None: `rerun` on PATH).
    connect_url: stream to a running viewer (gRPC URL, e.g. rerun+http://127.0.0.1:9876/proxy).
    recording_name: shown in the viewer. built: the compiled model (BuiltModel) for the 3D views.
    display_rate_hz: bins per simulated second for decimation (see the module docstring).
    contact_threshold_n: f_contact above this counts as contact for the events.
    send_interval_s: least wall time between two sends of decimated data (0: every batch);
        default: 0.25 s when a viewer is attached (spawn/connect), else 2 s (a file needs no
        live updates, and fewer, larger sends cost less: the cost is per series and send).
    """

    def __init__(self, columns: list, units: list[str] | None = None, *, path: Path | None = None,
                 spawn: bool = False, connect_url: str | None = None, recording_name: str = "",
                 built: BuiltModel | None = None, display_rate_hz: float = DISPLAY_RATE_HZ,
                 contact_threshold_n: float = 0.0, send_interval_s: float | None = None,
                 free_qpos_adr: np.ndarray | None = None, viewer: str | None = None,
                 focus_axis: str | None = None):
        if units is None:  # the run's column registry (columns.Column): names, units, groups from it
            groups = [c.group for c in columns]
            columns, units = [c.name for c in columns], [c.unit for c in columns]
        else:  # names and units: the groups the columns declare (kernel/columns.py)
            groups = [group_of(c) for c in columns]
        if columns[0] != "t":
            raise ValueError(f"column 0 must be t, got {columns[0]!r}")
        self.columns, self.units = list(columns), list(units)
        self.rate_hz = float(display_rate_hz)
        self.contact_threshold_n = float(contact_threshold_n)
        self._closed = False
        self._last_t = 0.0  # time of the latest row [s]
        # qpos addresses of the free bodies' coordinates that log_rows receives beside the rows.
        self._n_free = 0 if free_qpos_adr is None else len(free_qpos_adr)
        self._carry = np.empty((0, len(columns) + self._n_free))  # rows of the last, still open display bin
        self._pending: list[np.ndarray] = []  # rows of complete bins not sent yet
        if send_interval_s is None:
            send_interval_s = LIVE_SEND_INTERVAL_S if (spawn or connect_url) else FILE_SEND_INTERVAL_S
        self.send_interval_s = float(send_interval_s)
        self._last_send = -math.inf  # the first complete bins go out at once
        self._in_contact = False
        self._last_f = 0.0  # the latest finite f_contact [N]
        self._had_contact = False
        self._contact_events = 0
        self._contact_col = self.columns.index("f_contact") if "f_contact" in self.columns else None

        self.series = [_Series(i, entity_path(c, u, g), _display_scale(entity_path(c, u, g)), g)
                       for i, (c, u, g) in enumerate(zip(self.columns, self.units, groups)) if i > 0]
        self._value_cols = np.array([s.column for s in self.series], dtype=np.int64)
        self.scene = _Scene(built, self.columns, free_qpos_adr) if built is not None else None
        self.focus_axis = focus_axis
        # f_measured (and its vector) is drawn only while force control uses it (f_desired > 0): before, it
        # is the untared sensor (the gripper's weight, ~ -0.5 N), which would flatten the touch-down to a line.
        names = [self.columns[x.column] for x in self.series]
        self._measured = ([names.index(n) for n in MASKED_UNTIL_FORCE if n in names], self.columns.index("f_desired")) \
            if "f_measured" in names and "f_desired" in self.columns else None
        # What the data held, per series (display units), for the blueprint sent at close():
        # panels only where there is data, y ranges that keep constant signals flat.
        n = len(self.series)
        self._lo, self._hi = np.full(n, np.inf), np.full(n, -np.inf)
        self._nonzero = np.zeros(n, dtype=bool)
        self._n_events = 0
        self._n_images = 0
        self._has_camera = built is not None and mujoco.mj_name2id(built.model, mujoco.mjtObj.mjOBJ_CAMERA,
                                                                   "microscope") >= 0

        # A fresh recording id per run: runs streamed to one viewer stay separate.
        self.stream = rr.RecordingStream(APP_ID)
        sinks = []
        if path is not None:
            sinks.append(rr.FileSink(Path(path)))
        if spawn:
            spawn_viewer(viewer)  # starts the viewer only (on 127.0.0.1); the sink is below
            sinks.append(rr.GrpcSink(SPAWN_URL))
        if connect_url is not None and not (spawn and connect_url == SPAWN_URL):
            sinks.append(rr.GrpcSink(connect_url))
        self.blueprint = self._blueprint()
        if sinks:
            self.stream.set_sinks(*sinks, default_blueprint=self.blueprint)
        if recording_name:
            self.stream.send_recording_name(recording_name)
        self._log_static()

    # --- static content ---------------------------------------------------------

    def _series_name(self, s: _Series) -> str:
        column, unit = self.columns[s.column], self.units[s.column]
        if s.path == GAP:
            return f"{column} [um]"
        if s.path.startswith(FORCE + "/"):
            return f"{FORCE_LABEL.get(column, column)} [uN]"
        return f"{column} [{unit}]"

    def _log_static(self) -> None:
        for s in self.series:
            colour = _colour(self.columns[s.column].split(".", 1)[-1])
            style = {"colors": [colour]} if colour else {}
            rr.log(s.path, rr.SeriesLines(names=self._series_name(s), **style), static=True, recording=self.stream)
        if self.scene is not None:
            self.scene.log_static(self.stream)

    def _blueprint(self, final: bool = False) -> rrb.Blueprint:
        """Default layout: 3D left (whole robot, tip close-up), plots right (force, gap, axes, events).

        The first one (final=False) goes out before any data, with every panel the columns allow;
        the final one, sent at close(), keeps only the panels whose data exist (no contact panel in
        a run without contact, no empty events) and gives near-constant plots a least y span."""
        left = []
        if self.scene is not None:
            left.append(rrb.Spatial3DView(name="Robot", origin=SCENE))
            if self.scene.tip_path is not None:
                eye, up = self.scene.closeup_eye()
                left.append(rrb.Spatial3DView(
                    name="Tip close-up [mm]", origin=self.scene.closeup_path, contents=f"/{SCENE}/**",
                    eye_controls=rrb.EyeControls3D(position=eye, look_target=[0.0, 0.0, 0.0], eye_up=up),
                    line_grid=rrb.LineGrid3D(visible=True, spacing=0.1)))
        if self._has_camera and (not final or self._n_images):
            left.append(rrb.Spatial2DView(name="Microscope camera (green disc: true centre, red dot: measured)",
                                          origin=CAMERA))
        right, shares = [], []
        order = {name: i for i, name in enumerate(FORCE_ORDER)}
        row = []  # one panel per declared group; contact and grip forces side by side
        for group, title, share in FORCE_PANELS:
            ks = sorted((k for k, x in enumerate(self.series) if x.group == group and (not final or self._nonzero[k])),
                        key=lambda k: order.get(self.columns[self.series[k].column], len(order)))
            if ks and group in FORCE_ROW:
                row.append(self._plot(title, ks, final))
            elif ks:
                right.append(self._plot(title, ks, final))
                shares.append(share)
            if group == FORCE_ROW[-1] and row:
                right.append(row[0] if len(row) == 1 else rrb.Horizontal(*row))
                shares.append(3)
        gaps = [k for k, x in enumerate(self.series) if x.path == GAP]
        if gaps:
            k = gaps[0]
            lo, hi = self._lo[k] * UM_PER_M, self._hi[k] * UM_PER_M
            # GAP_VIEW_SPAN_UM above the closest approach: its last micrometres, not the millimetres of travel.
            axis_y = _y_axis(lo, min(hi, max(lo, 0.0) + GAP_VIEW_SPAN_UM), 1e-3, 0.0) if final and lo <= hi else None
            right.append(rrb.TimeSeriesView(name="Tip-wafer gap [um]", contents=[f"/{GAP}"], axis_y=axis_y,
                                            plot_legend=rrb.PlotLegend(visible=False)))
            shares.append(2)
        axis_panels = [self._axis_panel(axis, final) for axis in self._axis_names()]
        if axis_panels:
            names = self._axis_names()
            focus = names.index(self.focus_axis) if self.focus_axis in names else 0
            right.append(rrb.Tabs(*axis_panels, name="Axes", active_tab=focus))
            shares.append(6)
        others = [k for k, x in enumerate(self.series) if x.path.startswith(SIGNALS + "/")
                  and (not final or self._nonzero[k])]  # the groups without a panel of their own
        if others:
            right.append(self._plot("Other signals", others, final))
            shares.append(2)
        if not final or self._n_events:
            right.append(rrb.TextLogView(name="Events", origin=EVENTS))
            shares.append(2)
        right_panel = rrb.Vertical(*right, row_shares=shares)
        if left:
            layout = rrb.Horizontal(rrb.Vertical(*left), right_panel, column_shares=[2, 3])
        else:
            layout = right_panel
        # Side panels folded away for room; the time panel stays: it is the sim_time scrubber.
        return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                             rrb.TimePanel(state="collapsed" if final else "expanded"))

    def _plot(self, name: str, ks: list[int], final: bool, legend: bool = True) -> rrb.TimeSeriesView:
        """A time-series view of series ks: a legend (top left, above the data) only when it holds
        more than one and `legend`; in the final layout a y range with a least span and room for it."""
        axis_y = None
        legend = legend and len(ks) > 1
        if final:
            x0 = self.series[ks[0]]
            unit = self.units[x0.column]
            lo, hi = float(self._lo[ks].min()) * x0.scale, float(self._hi[ks].max()) * x0.scale
            if lo <= hi:
                axis_y = _y_axis(lo, hi, MIN_Y_SPAN.get(unit, 0.0) * x0.scale, LEGEND_HEADROOM if legend else 0.0)
        legend = rrb.PlotLegend(corner=rrb.Corner2D.LeftTop, visible=legend)
        contents = [f"/{self.series[k].path}" for k in ks]
        return rrb.TimeSeriesView(name=name, contents=contents, axis_y=axis_y, plot_legend=legend)

    def _axis_names(self) -> list[str]:
        names: list[str] = []
        for x in self.series:  # the "motion" group: A.quantity columns, one panel per axis A
            axis = self.columns[x.column].split(".", 1)[0]
            if x.group == "motion" and axis not in names:
                names.append(axis)
        return names

    def _axis_panel(self, axis: str, final: bool = False) -> rrb.Container:
        """One panel per axis: time-series views, one per quantity group (AXIS_GROUPS order)."""
        prefix = f"{axis}."
        present = {self.columns[x.column][len(prefix):]: k for k, x in enumerate(self.series)
                   if self.columns[x.column].startswith(prefix)}
        groups = [(title, [q for q in quantities if q in present]) for title, quantities in AXIS_GROUPS]
        used = {q for _, have in groups for q in have}
        by_unit: dict[str, list[str]] = {}
        for q, k in present.items():
            if q not in used:
                by_unit.setdefault(self.units[self.series[k].column], []).append(q)
        groups += [(", ".join(qs), qs) for qs in by_unit.values()]
        views = []
        for title, have in groups:
            if have:  # small plots: the title names the lines and their colours, no legend over the data
                unit = self.units[self.series[present[have[0]]].column]
                lines = ", ".join(f"{q} ({_COLOUR_NAMES.get(_colour(q), 'grey')})" for q in have) \
                    if len(have) > 1 else have[0]
                views.append(self._plot(f"{axis}: {title} [{unit}]: {lines}", [present[q] for q in have], final,
                                        legend=False))
        if len(views) > 4:  # a single column of 6-8 plots leaves each too flat to read
            return rrb.Grid(*views, grid_columns=2, name=f"axis {axis}")
        return rrb.Vertical(*views, name=f"axis {axis}")

    # --- streaming --------------------------------------------------------------

    def log_rows(self, rows: np.ndarray, free_qpos: np.ndarray | None = None) -> None:
        """One batch of rows (column 0 is t [s], time-ordered, continuing the previous batch),
        and, when the recorder was given free_qpos_adr, the free bodies' qpos of each row.

        Events are found at full rate right away. Rows of complete display bins are
        queued and sent (decimated) once `send_interval_s` of wall time has passed since
        the last send: fewer, larger send_columns calls, still several per second for a
        viewer. The last, possibly partial, bin waits for the next batch or close().
        """
        if self._closed:
            raise RuntimeError("Recorder is closed")
        rows = np.asarray(rows, dtype=np.float64)
        if not len(rows):
            return
        if self._n_free:
            rows = np.hstack([rows, np.asarray(free_qpos, dtype=np.float64).reshape(len(rows), self._n_free)])
        self._last_t = float(rows[-1, 0])
        self._detect_contact(rows)
        rows = np.concatenate([self._carry, rows]) if len(self._carry) else rows
        bins = bin_index(rows[:, 0], self.rate_hz)
        n_done = int(np.searchsorted(bins, bins[-1], side="left"))  # rows before the last bin
        self._carry = rows[n_done:].copy()
        if n_done:
            self._pending.append(rows[:n_done])
        if self._pending and time.perf_counter() - self._last_send >= self.send_interval_s:
            self._send_pending()

    def _send_pending(self) -> None:
        rows = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        self._pending = []
        self._send(rows, bin_index(rows[:, 0], self.rate_hz))
        self._last_send = time.perf_counter()

    def _send(self, rows: np.ndarray, bins: np.ndarray) -> None:
        values = rows[:, self._value_cols]  # a copy: masking leaves the rows alone
        if self._measured is not None:
            ks, desired = self._measured
            off = rows[:, desired] == 0.0
            for k in ks:
                values[off, k] = np.nan  # NaN breaks the line in the plot
        starts, imin, imax = bin_extrema(bins, values)
        t = rows[:, 0]
        fin = np.isfinite(values)
        self._lo = np.minimum(self._lo, np.where(fin, values, np.inf).min(axis=0))
        self._hi = np.maximum(self._hi, np.where(fin, values, -np.inf).max(axis=0))
        self._nonzero |= np.any(fin & (values != 0.0), axis=0)
        for k, s in enumerate(self.series):
            idx = minmax_indices(imin[:, k], imax[:, k])
            v = values[idx, k] * s.scale if s.scale != 1.0 else values[idx, k]
            rr.send_columns(s.path, indexes=[_time_column(t[idx])],
                            columns=rr.Scalars.columns(scalars=v), recording=self.stream)
        if self.scene is not None and len(self.scene.moving):
            first = rows[starts]
            xpos, xquat = self.scene.poses(first)
            index = [_time_column(first[:, 0])]
            for j, b in enumerate(self.scene.moving):
                rr.send_columns(self.scene.body_paths[b], indexes=index,
                                columns=rr.Transform3D.columns(translation=xpos[:, j], quaternion=xquat[:, j]),
                                recording=self.stream)


    def _detect_contact(self, rows: np.ndarray) -> None:
        """First contact / contact lost / regained, from f_contact at full row rate.

        State carries across batches. Non-finite rows are skipped (the run's error event
        says what happened).
        """
        if self._contact_col is None or self._contact_events > MAX_CONTACT_EVENTS:
            return
        f = rows[:, self._contact_col]
        finite = np.isfinite(f)
        t, f = rows[finite, 0], f[finite]
        if not len(f):
            return
        state = f > self.contact_threshold_n
        changes = np.flatnonzero(state != np.r_[self._in_contact, state[:-1]])
        before = np.r_[self._last_f, f[:-1]]  # each row's previous force, across batches
        self._in_contact, self._last_f = bool(state[-1]), float(f[-1])
        times, texts, levels = [], [], []
        for i in changes:  # a handful per run: the loop is over transitions, not rows
            if self._contact_events == MAX_CONTACT_EVENTS:
                times.append(t[i])
                texts.append(f"more than {MAX_CONTACT_EVENTS} contact changes: no further contact events logged")
                levels.append("WARN")
                self._contact_events += 1
                break
            if state[i]:
                what = "contact regained" if self._had_contact else "first contact"
                self._had_contact = True
                texts.append(f"{what}: f_contact = {f[i] * UN_PER_N:.6g} uN")
            else:
                texts.append(f"contact lost (f_contact was {before[i] * UN_PER_N:.6g} uN one row before)")
            times.append(t[i])
            levels.append("INFO")
            self._contact_events += 1
        if times:
            self._send_events(np.array(times), texts, levels)

    def _send_events(self, times: np.ndarray, texts: list[str], levels: list[str]) -> None:
        self._n_events += len(texts)
        rr.send_columns(EVENTS, indexes=[_time_column(times)],
                        columns=rr.TextLog.columns(text=texts, level=levels), recording=self.stream)

    def log_event(self, time_s: float, text: str, level: str = "INFO") -> None:
        """A scenario event (an error, a limit hit, ...) at its simulated time [s]."""
        if self._closed:
            raise RuntimeError("Recorder is closed")
        if not math.isfinite(time_s):  # never lose an error message over its time stamp
            time_s = self._last_t
        self._send_events(np.array([float(time_s)]), [text], [level])

    def log_part(self, time_s: float, name: str, pose, half_size_m: float, carrier: str = "chuck") -> None:
        """A micro-part that is not simulated (resting in the tray, or placed): drawn as a box under
        its carrier body's entity at pose (x, y, z, yaw) in the carrier's frame [m, rad] from time_s
        on; pose None: the part is in play (the simulated handled part shows it) and this one is cleared.
        The box is the handled part's geom ("part": a pin is longer than it is wide), else a cube of
        half side half_size_m."""
        if self._closed:
            raise RuntimeError("Recorder is closed")
        if self.scene is None:
            return
        m = self.scene.model
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, carrier)
        if b < 0:
            return
        path = f"{self.scene.body_paths[b]}/parts/{_part(name)}"
        rr.set_time(TIMELINE, duration=float(time_s), recording=self.stream)
        if pose is None:
            rr.log(path, rr.Clear(recursive=True), recording=self.stream)
        else:
            x, y, z, yaw = pose
            q = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]  # xyzw
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "part")
            half = ([float(v) for v in m.geom_size[g]] if g >= 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                    else [half_size_m] * 3)
            rr.log(path, rr.Transform3D(translation=[x, y, z], quaternion=q),
                   rr.Boxes3D(half_sizes=[half], colors=[PART_RGB], fill_mode="solid"),
                   recording=self.stream)
        rr.reset_time(recording=self.stream)

    def log_image(self, time_s: float, name: str, image, marks: dict) -> None:
        """A camera image (H, W, 3 uint8) of part `name`, taken at time_s [s], with its marks ({"true": (u, v),
        "measured": (u, v)} in pixels: the part's true centre and the one located in the image)."""
        if self._closed:
            raise RuntimeError("Recorder is closed")
        rr.set_time(TIMELINE, duration=float(time_s), recording=self.stream)
        rr.log(f"{CAMERA}/image", rr.Image(image), recording=self.stream)
        # The true centre as a larger green disc under a smaller red one, the measured: where they agree
        # to a pixel (as they do, 0.01-0.04 px), both still show.
        points = [(k, marks[k]) for k in ("true", "measured") if k in marks]
        rr.log(f"{CAMERA}/marks", rr.Points2D([p for _, p in points], radii=[6.0 if k == "true" else 2.5 for k, _ in points],
                                              colors=[(40, 220, 60) if k == "true" else (230, 40, 40) for k, _ in points]),
               recording=self.stream)
        rr.reset_time(recording=self.stream)
        self._n_images += 1

    def close(self) -> None:
        """Flush the carried-over bin, then close the sinks: writes the .rrd footer."""
        if self._closed:
            return
        self._closed = True
        if len(self._carry):
            self._pending.append(self._carry)
            self._carry = self._carry[:0]
        if self._pending:
            self._send_pending()
        try:  # the layout for what the run turned out to hold (a viewer attached live switches to it)
            self.stream.send_blueprint(self._blueprint(final=True), make_active=True, make_default=True)
        except Exception as exc:  # never lose the recording over its layout
            _log.warning("Rerun: could not send the final layout: %s", exc)
        try:
            self.stream.flush()
        except RuntimeError as exc:  # e.g. --connect to a viewer that is not there
            _log.warning("Rerun: could not deliver everything to the viewer: %s", exc)
        # Closes every sink; for the file sink this writes the footer, even if a
        # viewer connection failed above.
        self.stream.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
