"""The Rerun recording, read back with Rerun's own reader (rr.chunk.RrdReader).

Shipped scenarios are run through the CLI into tmp directories; the recording is
compared with the time series and with the exact rows the recorder was handed
(captured by wrapping Recorder.log_rows), against a deliberately simple,
loop-based statement of the decimation rule written here, not imported.
"""
from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import types
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
import rerun as rr

from microrobot.interface import cli
from microrobot.results import output
from microrobot.recording import recorder as rec_mod
from microrobot.schema import scenario as scenario_mod
from microrobot.plant.model import build, tray_parts
from microrobot.kernel.sim import Simulation

F32 = float(np.finfo(np.float32).eps)  # "equal within float32 precision": relative 1.2e-7
RATE_HZ = rec_mod.DISPLAY_RATE_HZ

# Presliding against the wafer. Rows every 7 steps (7e-5 s): display bins of 14 or 15 rows
# (uneven) and runner chunks (5000 rows) that end in the middle of a bin.
# These open-loop runs press the stage into the wafer on purpose: no crash limit.
CONTACT_SETS = ["layout.tool.clearance_m=2e-6", "duration_s=0.5", "record.every_n_steps=7", "task.collision_limit_n=1e3"]
IMPACT_SETS = ["layout.tool.clearance_m=1e-3", "duration_s=0.4", "task.collision_limit_n=1e3"]  # stick-slip: impact, bounce, re-contact
LIMIT_SETS = ["layout.axes.x.min_pos=-0.002", "layout.axes.x.max_pos=0.002"]  # slips into the +-2 mm end stop


# --- reading a recording back --------------------------------------------------------------

class Rrd:
    """A recording read back: static and temporal record batches per entity path, blueprint."""

    def __init__(self, path: Path):
        self.reader = rr.chunk.RrdReader(path)
        self.static: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for ch in self.reader.stream().to_chunks():
            (self.static if ch.is_static else self.temporal)[ch.entity_path].append(ch.to_record_batch())

    @property
    def paths(self) -> set[str]:
        return set(self.static) | set(self.temporal)

    def static_value(self, path: str, component: str) -> list:
        """The latest static value of a component (a list of instances)."""
        values = [b.column(component).to_pylist()[-1] for b in self.static[path] if component in b.schema.names]
        assert values, f"{path} has no static {component}"
        return values[-1]

    def column(self, path: str, component: str) -> tuple[np.ndarray, list]:
        """(sim_time [ns], values) of a temporal component, in time order."""
        batches = [b for b in self.temporal[path] if component in b.schema.names]
        assert batches, f"{path} has no temporal {component}"
        t = np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches])
        v = sum((b.column(component).to_pylist() for b in batches), [])
        order = np.argsort(t, kind="stable")
        return t[order], [v[i] for i in order]

    def scalars(self, path: str) -> tuple[np.ndarray, np.ndarray]:
        batches = [b for b in self.temporal[path] if "Scalars:scalars" in b.schema.names]
        assert batches, f"{path} has no scalars"
        t = np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches])
        v = np.concatenate([pc.list_flatten(b.column("Scalars:scalars")).to_numpy(zero_copy_only=False)
                            for b in batches])
        assert len(t) == len(v), "one scalar per row"
        order = np.argsort(t, kind="stable")
        return t[order], v[order]

    def events(self) -> list[tuple[int, str, str]]:
        t, text = self.column("/events", "TextLog:text")
        _, level = self.column("/events", "TextLog:level")
        return [(int(ti), x[0], lv[0]) for ti, x, lv in zip(t, text, level)]

    def blueprint_names(self, which: int = -1) -> set[str]:
        """Panel names of the first layout (0: sent before any data, every panel the columns allow)
        or of the final one (-1: sent at close, only panels with data: a subset of the first)."""
        stores = self.reader.blueprints()
        assert len(stores) == 2, "the first layout and the final one stored in the recording"
        layouts = []
        for store in stores:
            names = set()
            for ch in self.reader.stream(store=store).to_chunks():
                rb = ch.to_record_batch()
                for comp in ("ViewBlueprint:display_name", "ContainerBlueprint:display_name"):
                    if comp in rb.schema.names:
                        names.update(n for row in rb.column(comp).to_pylist() if row for n in row)
            layouts.append(names)
        layouts.sort(key=len, reverse=True)
        return layouts[0 if which == 0 else 1]


def ns(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def reference_indices(t: np.ndarray, v: np.ndarray, rate_hz: float) -> list[int]:
    """The decimation rule, stated plainly: bins of 1/rate_hz; per bin the first minimum and
    the first maximum, in time order, once each."""
    bins = np.floor(t * rate_hz + 1e-6).astype(np.int64)
    keep: list[int] = []
    start = 0
    for end in list(np.flatnonzero(np.diff(bins)) + 1) + [len(t)]:
        lo, hi = start + int(np.argmin(v[start:end])), start + int(np.argmax(v[start:end]))
        keep += sorted({lo, hi})
        start = end
    return keep


# --- runs ----------------------------------------------------------------------------------

class Run(types.SimpleNamespace):
    out: Path
    code: int
    columns: list[str]
    units: list[str]
    csv: np.ndarray
    rows: np.ndarray  # exactly what Recorder.log_rows was given, all batches
    batches: int
    rrd: Rrd
    scenario: scenario_mod.Scenario


def _run(tmp: Path, name: str, sets: list[str]) -> Run:
    """The CLI `run`, in this process, with Recorder.log_rows wrapped to keep what it was given."""
    given: list[np.ndarray] = []
    original = rec_mod.Recorder.log_rows

    def spy(self, rows, free_qpos=None):
        given.append(np.array(rows, copy=True))
        return original(self, rows, free_qpos)

    out = tmp / name
    argv = ["run", name, "--out", str(out)] + [a for s in sets for a in ("--set", s)]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rec_mod.Recorder, "log_rows", spy)
        code = cli.main(argv)
    columns, csv = output.read_timeseries(out)
    scenario = scenario_mod.load(name, scenario_mod.parse_set(sets))
    sim = Simulation(scenario)
    assert sim.columns == columns
    return Run(out=out, code=code, columns=columns, units=sim.units, csv=csv, rows=np.concatenate(given),
               batches=len(given), rrd=Rrd(out / "recording.rrd"), scenario=scenario)


def series(run: Run, k: int) -> tuple[str, float]:
    """Entity path and display scale of column k (newton plain columns are shown in uN, the gap in um)."""
    path = "/" + rec_mod.entity_path(run.columns[k], run.units[k])
    if path == "/" + rec_mod.GAP:
        return path, rec_mod.UM_PER_M
    return path, (rec_mod.UN_PER_N if path.startswith("/force/") else 1.0)


@pytest.fixture(scope="module")
def contact(tmp_path_factory) -> Run:
    run = _run(tmp_path_factory.mktemp("contact"), "openloop_presliding", CONTACT_SETS)
    assert run.code == 0
    assert run.csv[:, run.columns.index("f_contact")].max() > 0, "the stage must reach the wafer"
    return run


@pytest.fixture(scope="module")
def impact(tmp_path_factory) -> Run:
    run = _run(tmp_path_factory.mktemp("impact"), "openloop_stickslip", IMPACT_SETS)
    assert run.code == 0
    return run


@pytest.fixture(scope="module")
def limit(tmp_path_factory) -> Run:
    run = _run(tmp_path_factory.mktemp("limit"), "openloop_stickslip", LIMIT_SETS)
    assert run.code == 1, "hitting the end stop is a failed run"
    return run


# --- 3D ------------------------------------------------------------------------------------

def test_every_visible_geom_is_static_geometry_under_its_body(contact):
    m = build(contact.scenario.layout, contact.scenario.dt_s).model
    assert m.ngeom == 7  # base, wafer, carriage, arm, tip; the rail and its riser (structure.py)
    shape_component = {int(mujoco.mjtGeom.mjGEOM_BOX): "Boxes3D:half_sizes",
                       int(mujoco.mjtGeom.mjGEOM_SPHERE): "Ellipsoids3D:half_sizes"}
    for g in range(m.ngeom):
        kind = shape_component[int(m.geom_type[g])]
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
        path = f"/scene/{body}/geoms/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)}"
        assert path in contact.rrd.static and path not in contact.rrd.temporal
        size = m.geom_size[g] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else [m.geom_size[g][0]] * 3
        np.testing.assert_allclose(contact.rrd.static_value(path, kind), [size], rtol=F32)
        np.testing.assert_allclose(contact.rrd.static_value(path, "Transform3D:translation"), [m.geom_pos[g]],
                                   rtol=F32, atol=1e-12)
        rgba = contact.rrd.static_value(path, kind.split(":")[0] + ":colors")
        assert rgba[0] == int.from_bytes(bytes(np.round(m.geom_rgba[g] * 255).astype(np.uint8)), "big")


def test_body_poses_follow_the_recorded_axis_position(contact):
    """The stage's pose over sim_time is its rest pose shifted by x.pos (slide along world x),
    one pose per display bin, at the bin's first row; the wafer and the world are static."""
    assert "/scene/fixture" in contact.rrd.static and "/scene/fixture" not in contact.rrd.temporal
    assert "/scene/world" in contact.rrd.static
    t_ns, translation = contact.rrd.column("/scene/x_stage", "Transform3D:translation")
    _, quaternion = contact.rrd.column("/scene/x_stage", "Transform3D:quaternion")
    rows = contact.rows
    bins = np.floor(rows[:, 0] * RATE_HZ + 1e-6).astype(np.int64)
    first = np.r_[0, np.flatnonzero(np.diff(bins)) + 1]
    np.testing.assert_array_equal(t_ns, ns(rows[first, 0]))
    x = rows[first, contact.columns.index("x.pos")]
    # Rerun stores transforms as float32.
    np.testing.assert_allclose(np.array(translation)[:, 0], np.c_[x, np.zeros((len(x), 2))], rtol=F32, atol=1e-30)
    np.testing.assert_array_equal(np.array(quaternion)[:, 0], np.tile([0, 0, 0, 1.0], (len(x), 1)))
    assert 0 < x.max() - x.min() < 1e-4, "micrometre presliding motion made it into the poses"


def test_closeup_frame_follows_the_tip_in_millimetres(contact):
    scale = contact.rrd.static_value("/scene/x_stage/geoms/tip/closeup", "Transform3D:scale")
    np.testing.assert_allclose(scale, [[1e-3] * 3], rtol=F32)


# --- signals -------------------------------------------------------------------------------

def test_every_column_has_a_series_named_with_its_unit(contact):
    for k, column in enumerate(contact.columns[1:], start=1):
        path, scale = series(contact, k)
        assert path in contact.rrd.temporal, path
        name = contact.rrd.static_value(path, "SeriesLines:names")[0]
        shown = {"N": "[uN]", "m": "[um]"}[contact.units[k]] if scale != 1 else f"[{contact.units[k]}]"
        assert name.startswith(column) and name.endswith(shown), name
    assert "/axes/x/pos" in contact.rrd.paths and "/force/f_contact" in contact.rrd.paths


def test_series_follow_the_decimation_rule_exactly(contact):
    """Lengths, timestamps and values: the per-bin min/max samples of the rows given."""
    rows, total = contact.rows, 0
    assert contact.batches > 1, "the rule must hold across batch boundaries"
    for k, column in enumerate(contact.columns[1:], start=1):
        path, scale = series(contact, k)
        t_ns, v = contact.rrd.scalars(path)
        keep = reference_indices(rows[:, 0], rows[:, k], RATE_HZ)
        assert len(v) == len(keep), column
        np.testing.assert_array_equal(t_ns, ns(rows[keep, 0]), err_msg=column)
        np.testing.assert_array_equal(v, rows[keep, k] * scale, err_msg=column)
        total += len(v)
    n_bins = int(np.ceil(contact.scenario.duration_s * RATE_HZ))
    assert total <= 2 * n_bins * (len(contact.columns) - 1) < len(rows) * (len(contact.columns) - 1)


def test_logged_values_equal_the_timeseries(contact):
    """Every logged sample is a time-series row's value (SI after undoing the uN scaling)."""
    np.testing.assert_array_equal(ns(contact.csv[:, 0]), ns(contact.rows[:, 0]))
    csv_row = {t: i for i, t in enumerate(ns(contact.csv[:, 0]))}
    for k, column in enumerate(contact.columns[1:], start=1):
        path, scale = series(contact, k)
        t_ns, v = contact.rrd.scalars(path)
        expected = contact.csv[[csv_row[t] for t in t_ns], k]
        np.testing.assert_allclose(v / scale, expected, rtol=F32, atol=0, err_msg=column)


@pytest.mark.parametrize("which", ["contact", "impact"])
def test_contact_force_peak_is_kept(which, request):
    run = request.getfixturevalue(which)
    f_csv = run.csv[:, run.columns.index("f_contact")]
    t_ns, f_un = run.rrd.scalars("/force/f_contact")
    assert len(f_un) < len(f_csv), "decimated"
    np.testing.assert_allclose(f_un.max() / rec_mod.UN_PER_N, f_csv.max(), rtol=F32)
    assert t_ns[np.argmax(f_un)] == ns(run.csv[np.argmax(f_csv), 0])


def test_contact_events_at_the_rows_where_contact_changes(impact):
    """first contact, contact lost, contact regained: at the first row of each new state."""
    f = impact.csv[:, impact.columns.index("f_contact")]
    changes = np.flatnonzero(np.diff((f > 0).astype(int))) + 1
    assert len(changes) >= 3, "the impact scenario bounces: contact, lost, regained"
    events = impact.rrd.events()
    assert [e[0] for e in events] == list(ns(impact.csv[changes, 0]))
    assert events[0][1].startswith("first contact") and events[0][2] == "INFO"
    assert events[1][1].startswith("contact lost")
    assert events[2][1].startswith("contact regained")


def test_impact_spike_is_narrow_and_still_exact(impact):
    """The bounce lasts a few ms; its peak sample is in the recording with its exact value."""
    f = impact.rows[:, impact.columns.index("f_contact")]
    t_ns, f_un = impact.rrd.scalars("/force/f_contact")
    i = int(np.argmax(f))
    assert f_un[list(t_ns).index(ns(impact.rows[i, 0]))] == f[i] * rec_mod.UN_PER_N


# --- blueprint, failures, flags ------------------------------------------------------------

def test_default_blueprint_is_stored(contact):
    names = contact.rrd.blueprint_names()
    for expected in ("Robot", "Tip close-up [mm]", "Contact force [uN]", "Tip-wafer gap [um]", "Events", "axis x",
                     "x: position [m]", "x: velocity [m/s]", "x: current [A]", "x: ripple [N]",
                     "x: drive and friction force [N]"):  # plot titles go on to name their lines
        assert any(n == expected or n.startswith(expected + ": ") for n in names), (expected, sorted(names))


def test_the_final_layout_keeps_only_panels_with_data(contact, tmp_path):
    """An open-loop run without contact gets no contact panel; one that touches keeps it."""
    assert "Contact force [uN]" in contact.rrd.blueprint_names(0)
    assert "Contact force [uN]" in contact.rrd.blueprint_names(-1)
    free = _run(tmp_path, "openloop_presliding", ["duration_s=0.05"])
    assert free.code == 0
    assert "Contact force [uN]" in free.rrd.blueprint_names(0)
    final = free.rrd.blueprint_names(-1)
    assert "Contact force [uN]" not in final and "x: position [m]: pos" in final


def test_the_untared_force_reading_is_not_drawn_before_force_control(tmp_path):
    """Before force.start_s f_measured is the untared sensor (the gripper's weight, -0.5 N): masked,
    so that the 50 uN touch-down reads; from force control on it is drawn, tared."""
    run = _run(tmp_path, "robot_touchdown_gantry", ["duration_s=0.6"])
    assert run.code == 0
    t_ns, f_un = run.rrd.scalars("/force/f_measured")
    start = ns(run.scenario.force.start_s)
    assert np.isnan(f_un[t_ns < start]).all() and len(f_un[t_ns < start]) > 100
    assert np.isfinite(f_un[t_ns > start + ns(0.01)]).all()
    assert np.abs(f_un[t_ns > start + ns(0.01)]).max() < 1e3, "tared: micronewtons, not the weight"
    _, gap_um = run.rrd.scalars("/gap/tip_wafer")
    assert gap_um[0] == pytest.approx(run.scenario.layout.tool.clearance_m * 1e6, rel=1e-3)
    assert 0 < gap_um[-1] < 3, "after the move the tip hovers about 2 um above the wafer"


def test_run_stopped_by_an_error_leaves_a_readable_recording(limit):
    """The end stop ends the run (exit code 1); the recording is complete up to that point:
    the ERROR event at the failure time, and the last, partial display bin flushed on close."""
    errors = [e for e in limit.rrd.events() if e[2] == "ERROR"]
    assert len(errors) == 1 and "joint limit" in errors[0][1]
    t_end = json.loads((limit.out / "metrics.json").read_text())["t_end_s"]
    assert errors[0][0] == ns(t_end)
    assert ns(limit.csv[-1, 0]) <= ns(t_end)
    t_ns, pos = limit.rrd.scalars("/axes/x/pos")
    keep = reference_indices(limit.rows[:, 0], limit.rows[:, 1], RATE_HZ)
    np.testing.assert_array_equal(t_ns, ns(limit.rows[keep, 0]))
    assert ns(limit.csv[-1, 0]) - t_ns[-1] < 1e9 / RATE_HZ, "data reaches into the last bin before the failure"
    np.testing.assert_allclose(abs(pos).max(), abs(limit.csv[:, 1]).max(), rtol=F32,
                               err_msg="the approach to the end stop is recorded")


def test_no_record_writes_no_recording(tmp_path):
    code = cli.main(["run", "openloop_presliding", "--out", str(tmp_path), "--no-record", "--set", "duration_s=0.01"])
    assert code == 0
    assert (tmp_path / "timeseries.parquet").exists() and not (tmp_path / "recording.rrd").exists()


# --- the recorder on its own ----------------------------------------------------------------

def _synthetic(n=3000, seed=1, uneven=False):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 0.3, n)) if uneven else np.arange(n) * 1e-4
    f = np.zeros(n)
    f[1234:1240] = [1e-6, 5e-5, 3e-4, 2e-4, 4e-5, 0.0]  # a short spike, then contact is lost
    pos = 1e-6 * np.sin(40 * t) + 1e-9 * rng.standard_normal(n)
    return ["t", "x.pos", "f_contact"], ["s", "m", "N"], np.c_[t, pos, f]


@pytest.mark.parametrize("uneven", [False, True])
def test_batching_does_not_change_the_recording(tmp_path, uneven):
    """One batch or many odd-sized ones (partial bins carried over): the same samples, and the
    rule holds for uneven row spacing (the padded branch) too."""
    columns, units, rows = _synthetic(uneven=uneven)
    results = []
    for name, cuts in (("one", [len(rows)]), ("many", [1, 7, 333, 2, 1000, 10_000])):
        path = tmp_path / f"{name}.rrd"
        r = rec_mod.Recorder(columns, units, path=path, send_interval_s=0.0)
        start = 0
        for c in cuts:
            r.log_rows(rows[start:start + c])
            start += c
        r.close()
        results.append(Rrd(path))
    for path, k, scale in (("/axes/x/pos", 1, 1.0), ("/force/f_contact", 2, rec_mod.UN_PER_N)):
        keep = reference_indices(rows[:, 0], rows[:, k], RATE_HZ)
        for rrd in results:
            t_ns, v = rrd.scalars(path)
            np.testing.assert_array_equal(t_ns, ns(rows[keep, 0]))
            np.testing.assert_array_equal(v, rows[keep, k] * scale)
    for rrd in results:
        assert [e[1].split(":")[0].split(" (")[0] for e in rrd.events()] == ["first contact", "contact lost"]


def test_every_geom_type_is_mapped(tmp_path):
    """A model with every primitive, a mesh and a plane (the shipped bench has boxes and a sphere)."""
    xml = """
    <mujoco><worldbody>
      <geom name="floor" type="plane" size="0 0 1"/>
      <body name="arm" pos="0 0 0.1"><joint name="j" type="hinge" axis="0 0 1"/>
        <geom name="cyl" type="cylinder" size="0.01 0.02"/>
        <geom name="cap" type="capsule" size="0.005 0.03" pos="0.05 0 0"/>
        <geom name="ell" type="ellipsoid" size="0.01 0.02 0.03"/>
        <geom name="hidden" type="box" size="0.01 0.01 0.01" group="3"/>
        <geom name="tet" type="mesh" mesh="tet"/>
        <site name="tip" pos="0.1 0 0"/>
      </body></worldbody>
      <asset><mesh name="tet" vertex="0 0 0  0.01 0 0  0 0.01 0  0 0 0.01"/></asset>
    </mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    axes = [types.SimpleNamespace(name="j", qpos_adr=int(m.jnt_qposadr[0]))]
    built = types.SimpleNamespace(model=m, axes=axes)
    path = tmp_path / "all.rrd"
    r = rec_mod.Recorder(["t", "j.pos"], ["s", "rad"], path=path, built=built, send_interval_s=0.0)
    rows = np.c_[np.arange(30) * 1e-4, np.linspace(0, np.pi / 2, 30)]
    r.log_rows(rows)
    r.close()
    rrd = Rrd(path)
    expect = {"/scene/world/geoms/floor": "Boxes3D:half_sizes", "/scene/arm/geoms/cyl": "Cylinders3D:lengths",
              "/scene/arm/geoms/cap": "Capsules3D:lengths", "/scene/arm/geoms/ell": "Ellipsoids3D:half_sizes",
              "/scene/arm/geoms/tet": "Mesh3D:vertex_positions"}
    for p, comp in expect.items():
        assert rrd.static_value(p, comp), p
    assert "/scene/arm/geoms/hidden" not in rrd.paths, "group 3 is not drawn"
    assert rrd.static_value("/scene/arm/geoms/cyl", "Cylinders3D:lengths") == [pytest.approx(0.04)]
    assert rrd.static_value("/scene/arm/geoms/cap", "Capsules3D:translations") == [[0, 0, pytest.approx(-0.03)]]
    assert len(rrd.static_value("/scene/arm/geoms/tet", "Mesh3D:triangle_indices")) == 4
    assert "/scene/arm/sites/tip/closeup" in rrd.static, "no geom named tip: the close-up follows the site"
    # The hinge turns the arm about z: one pose per 1 ms bin (rows 0, 10, 20), q = (0, 0, sin a/2, cos a/2).
    t_ns, q = rrd.column("/scene/arm", "Transform3D:quaternion")
    a = rows[[0, 10, 20], 1]
    np.testing.assert_array_equal(t_ns, ns(rows[[0, 10, 20], 0]))
    np.testing.assert_allclose(np.array(q)[:, 0], np.c_[0 * a, 0 * a, np.sin(a / 2), np.cos(a / 2)], rtol=F32, atol=F32)


def test_streams_to_a_running_viewer(tmp_path):
    """--connect: a gRPC server stands in for the viewer; the run finishes promptly and the
    file sink is still complete."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = rr.RecordingStream("viewer_stand_in")
    url = server.serve_grpc(grpc_port=port)
    columns, units, rows = _synthetic()
    r = rec_mod.Recorder(columns, units, path=tmp_path / "x.rrd", connect_url=url)
    r.log_rows(rows)
    r.close()
    server.disconnect()
    assert len(Rrd(tmp_path / "x.rrd").scalars("/axes/x/pos")[0]) > 0


def test_only_the_recorder_imports_rerun():
    """Physics, control, model and runner never import rerun (the recorder is imported lazily)."""
    code = ("import sys, microrobot.results.runner, microrobot.kernel.sim, microrobot.plant.model, microrobot.interface.cli, microrobot.kernel.metrics; "
            "sys.exit('rerun' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    package = Path(rec_mod.__file__).parent.parent  # the whole microrobot package
    # The SDK (rerun, rerun.blueprint), not rerun_cli: the package that only holds the viewer binary.
    sdk = re.compile(r"^\s*(import rerun(\s|\.|$)|from rerun(\s|\.))", re.M)
    importers = sorted(p.relative_to(package).as_posix() for p in package.rglob("*.py") if sdk.search(p.read_text()))
    assert importers == ["recording/recorder.py"]


def test_robot_recording_poses_stages_and_the_coupled_finger(tmp_path):
    # The gantry opens its gripper by 0.2 mm per finger while X moves 5 mm.
    sets = ["duration_s=0.4", "moves=[{to = {x = 0.005, grip = 0.00045}}]", "layout.parts.rows=0"]
    run = _run(tmp_path, "robot_corners_gantry", sets)
    assert run.code == 0
    t_ns, left = run.rrd.column("/scene/finger_left", "Transform3D:translation")
    _, right = run.rrd.column("/scene/finger_right", "Transform3D:translation")
    _, grip = run.rrd.column("/scene/gripper", "Transform3D:translation")
    left, right, grip = (np.array([v[0] for v in a]) for a in (left, right, grip))
    # The fingers open symmetrically about the gripper, by grip.pos each.
    opening = right[:, 0] - left[:, 0]
    assert opening[-1] - opening[0] == pytest.approx(2 * (0.00045 - 0.00025), rel=1e-3)
    assert np.allclose(right[:, 0] - grip[:, 0], grip[:, 0] - left[:, 0], atol=1e-7)
    assert grip[-1, 0] - grip[0, 0] == pytest.approx(0.005, rel=1e-4)  # X carries the gripper


def test_scenario_phases_are_events_at_their_sim_times(tmp_path):
    run = _run(tmp_path, "robot_touchdown_gantry", ["duration_s=0.5", "layout.parts.rows=0"])
    assert run.code == 0
    texts = {e[1]: e[0] for e in run.rrd.events()}
    move = [k for k in texts if k.startswith("move 1/1: z -> -0.004998")]
    force = [k for k in texts if k.startswith("force control on z")]
    assert move and texts[move[0]] == 0
    assert force and texts[force[0]] == ns(0.4)


def test_micro_parts_ride_the_chuck_in_the_recording(tmp_path):
    # On the wafer stage the chuck carries the tray. The parts not in play are drawn under the chuck's
    # entity at their slots (chuck frame), so they follow it as it moves.
    run = _run(tmp_path, "robot_corners_wafer_stage", ["duration_s=0.5", "moves=[{to = {x = 0.01}}]"])
    assert run.code == 0
    _, chuck = run.rrd.column("/scene/chuck", "Transform3D:translation")
    chuck = np.array([v[0] for v in chuck])
    assert chuck[-1, 0] - chuck[0, 0] == pytest.approx(0.01, rel=1e-4)
    s = scenario_mod.load("robot_corners_wafer_stage")
    for name, pose in tray_parts(s.layout):
        _, part = run.rrd.column(f"/scene/chuck/parts/{name}", "Transform3D:translation")
        assert np.allclose(part[0][0], pose[:3], atol=1e-12), name
    assert len(tray_parts(s.layout)) == 6
