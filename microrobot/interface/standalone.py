"""The robot outside this simulator: a standalone MJCF file, and MuJoCo's own interactive viewer.

`microrobot model TARGET --xml FILE` writes the compiled layout (MjSpec.to_xml) with everything
MuJoCo needs to load it alone: bodies, joints with their end stops, masses and inertias, the
contact parameters (the tip-wafer pair's calibrated solref, the micro-contacts' solref, solimp,
friction and adhesion), actuators, sensors, the visual structure, and the tray's parts as visual
geoms. The stages' home pose is the keyframe `home` (and qpos0 in the file's own compile is the
joints' zero, as in any MJCF). MuJoCo's XML writer prints 6 significant digits: values computed
here (a box's inertia m/12*(a^2+b^2)) come back to 1e-6 relative, values set as written exactly. What it cannot hold is this project's Python layer: LuGre friction,
force ripple and the controllers, which are forces written each step, not model elements.

TARGET is a layout (a shipped name such as `gantry`, or a layout file) or a scenario (a shipped
name or a scenario file), whose layout and time step are used.
"""
from __future__ import annotations

import os
import time
import tomllib
from pathlib import Path

import mujoco

from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.schema.resources import scenarios_dir

LAYOUT_TABLES = ("stack", "axes")  # top-level tables that only a layout file has


def is_layout(target: str) -> bool:
    """TARGET names a layout (a shipped layout's name, or a file with a layout's [stack]/[axes]),
    not a scenario."""
    shipped_layouts = {p.stem for p in (scenarios_dir() / "layouts").glob("*.toml")}
    path = Path(target)
    if target in shipped_layouts:
        return True
    if path.suffix == ".toml" and path.is_file():
        try:
            return any(k in tomllib.loads(path.read_text()) for k in LAYOUT_TABLES)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return False  # the scenario loader gives the one-line error
    return False


def target_scenario(target: str, sets: dict | None = None) -> scenario.Scenario:
    """The scenario whose layout TARGET names (see module doc); ScenarioError if it is neither."""
    sets = sets or {}
    shipped_layouts = {p.stem for p in (scenarios_dir() / "layouts").glob("*.toml")}
    path = Path(target)
    if is_layout(target):
        file = target if target in shipped_layouts else str(path.resolve())
        raw = {"layout": {"file": file}}
        for key, value in sets.items():  # dotted --set keys into the raw table
            table = raw
            *head, last = key.split(".")
            for part in head:
                table = table.setdefault(part, {})
            table[last] = value
        return scenario.from_raw(raw, f"layout {target}", set(sets))
    shipped = {p.stem for p in scenarios_dir().glob("*.toml")}
    if target not in shipped and not path.is_file():
        raise ScenarioError(target, "TARGET", f"a layout ({', '.join(sorted(shipped_layouts))}), a layout file, "
                            "a shipped scenario (`microrobot list`) or a scenario file")
    return scenario.load(target, sets)


def build_spec(s: scenario.Scenario) -> mujoco.MjSpec:
    """The scenario's model as a spec ready to write: calibrated contact, tray parts drawn, home key."""
    built = model.build(s.layout, s.dt_s, parts_as_geoms=True)
    spec = model.build_spec(s.layout, s.dt_s, parts_as_geoms=True)
    spec.pair("tip_wafer").solref = list(built.model.pair_solref[built.model.pair("tip_wafer").id])
    spec.add_key(name="home", qpos=list(built.model.qpos0), time=0.0)
    return spec


def write_xml(s: scenario.Scenario, path: Path) -> Path:
    """Write the standalone MJCF file; returns its path."""
    xml = build_spec(s).to_xml()
    path.write_text(xml)
    return path


def mass_unit(kind) -> str:
    """The unit of what a motor of this stage kind moves: a mass on a slide, an inertia on a hinge."""
    return "kg" if kind.unit == "m" else "kg*m^2"


GAIN_FIELDS = (("phi", "phi"), ("lambda", "lambda_"), ("eps", "eps"), ("eta", "eta"), ("k", "k"), ("K_p", "K_p"),
               ("K_i", "K_i"))


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    """Aligned columns: numbers right-aligned, words left-aligned."""
    def numeric(i: int) -> bool:
        try:
            [float(r[i]) for r in rows]
        except ValueError:
            return False
        return True

    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    right = [numeric(i) for i in range(len(head))]
    return ["  " + "  ".join(c.rjust(w) if rj else c.ljust(w) for c, w, rj in zip(r, widths, right)).rstrip()
            for r in [head, *rows]]


def summary(s: scenario.Scenario, gains: bool = False) -> str:
    """Bodies, joints and masses of the compiled model, one line each (SI); then each motor's nominal
    moved mass (inertia on a rotary stage), read from the compiled model as the controller gets it;
    gains: also the controller gains the scenario gives each axis."""
    built = model.build(s.layout, s.dt_s)
    m = built.model
    lines = [f"layout {s.layout.name}: {m.nbody - 1} bodies, {m.njnt} joints, {m.ngeom} geoms, {m.nu} motors, "
             f"timestep {m.opt.timestep:g} s"]
    for b in range(1, m.nbody):
        joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
                  for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])]
        parent = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.body_parentid[b]) or "world"
        lines.append(f"  {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b):<16} on {parent:<16} "
                     f"mass {m.body_mass[b]:.6g} kg  joints: {', '.join(joints) or '-'}")
    lines.append("motors: the nominal mass (inertia) each one moves, the joint-space inertia at home (the "
                 "controller's plant mass), and the static load it holds")
    lines += _table(("axis", "kind", "moved mass", "unit", "load", "unit"),
                    [(a.name, a.kind.name, f"{a.moving_mass:.6g}", mass_unit(a.kind), f"{a.load:.6g}",
                      a.kind.force_unit) for a in built.axes])
    if gains:
        from microrobot.design.tuning import bandwidth_line, resolve, source_of

        given = s.control
        s, tuning = resolve(s, built)  # control.tuning = "auto": the gains it computes
        c = s.control
        lines.append(f"gains of scenario {s.name} (control.mode = {c.mode}, sample period {c.sample_period_s:g} s; "
                     f"K_p, K_i: the force law, used where an axis is under force control)")
        lines += _table(("axis", *(k for k, _ in GAIN_FIELDS), "from"),
                        [(a.name, *(f"{getattr(c.gains_of(a.name), f):g}" for _, f in GAIN_FIELDS),
                          source_of(tuning, a.name, f"control.axes.{a.name}.gains" if a.name in given.axes
                                    else "control.gains"))
                         for a in built.axes])
        line = bandwidth_line(tuning)
        if line:
            lines.append(line)
    return "\n".join(lines)


def display_problem() -> str | None:
    """Why MuJoCo's viewer cannot open here (None: it can). Checked before launching, because the
    viewer ends the whole process when GLFW finds no display."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        import glfw
    except ImportError as exc:
        return f"GLFW is not available ({exc})"
    if not glfw.init():
        return "GLFW could not open the display"
    glfw.terminate()
    return None


def view(s: scenario.Scenario) -> None:
    """MuJoCo's interactive viewer on the model at home, not simulated: the viewer's joint sliders
    move the stages by hand (a simulation needs this project's friction and controllers: `run`)."""
    import mujoco.viewer

    m = build_spec(s).compile()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    with mujoco.viewer.launch_passive(m, d) as v:
        while v.is_running():
            with v.lock():
                mujoco.mj_forward(m, d)
            v.sync()
            time.sleep(1 / 60)


__all__ = ["is_layout", "target_scenario", "write_xml", "summary", "display_problem", "view", "ScenarioError"]
