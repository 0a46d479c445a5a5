"""The tray tolerance and the microscope camera (layout.parts.pocket_tolerance_*, [layout.camera]):
the localization against MuJoCo's true pose, the placements with the camera on and off, the one-line
errors, and a machine without an OpenGL platform.

The camera tests need an OpenGL platform for MuJoCo's offscreen renderer (EGL: Mesa's libegl1
libegl-mesa0 libgl1-mesa-dri libgbm1, or a GPU driver); without one they fail with the install line
(robot/camera.py INSTALL), they are never skipped."""
from __future__ import annotations

import math
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from microrobot.kernel.sim import Simulation
from microrobot.plant.model import part_slot
from microrobot.schema import scenario as scenario_mod
from microrobot.tasks import vision
from microrobot.tasks.registry import make_task

from conftest import REPO, cli_in_process

TOOL, FIXED = "pick_and_place_gantry_camera", "pick_and_place_wafer_stage_camera"
SUB_PIXEL_PX = 0.1  # the stated accuracy: the located centre within a tenth of a pixel of the true one
ANGLE_RAD = 0.5e-3  # and its orientation within 0.5 mrad


def _localization_errors(name: str, n: int = 6, seed: int = 3, noise_std: float = 0.0):
    """Located minus true pose of the handled part, put at n random poses within the pocket tolerance
    around slots of the tray, the camera where the task takes its image (tool mount: the tool brought
    over the slot by the planner's IK). Returns (errors in px (x, y), angle errors [rad], pixel pitch [m])."""
    s = scenario_mod.load(name, {"layout.camera.noise_std": noise_std})
    sim = Simulation(s)
    task = make_task(s, sim)
    ctx, cam, lay = task.ctx, task.ctx.camera, s.layout
    m, d, robot = sim.model, sim.data, task.robot
    rng = np.random.default_rng(seed)
    tol_m, tol_rad = lay.parts.pocket_tolerance_m, lay.parts.pocket_tolerance_rad
    errs, angles = [], []
    for k in range(n):
        i, j = k % lay.parts.rows, k % lay.parts.cols
        sx, sy = part_slot(lay, i, j)
        if lay.camera.mount == "tool":
            q = robot.solve(ctx.lateral, (sx - lay.camera.offset_x_m, sy - lay.camera.offset_y_m), 0.0, {})
            for axis, v in q.items():
                d.qpos[sim.built.axis(axis).qpos_adr] = v
                sim.axis(axis)["encoder"]["x_m"] = v  # the robot's encoders read where the stage is put
        x, y = sx + rng.uniform(-tol_m, tol_m), sy + rng.uniform(-tol_m, tol_m)
        yaw = rng.uniform(-tol_rad, tol_rad) if k else 0.0  # the first along the pixel grid (the worst case)
        task.part.activate(sim, (x, y, ctx.z_wafer + ctx.size / 2), yaw)
        mujoco.mj_forward(m, d)
        found = vision.locate(cam.image())  # the sensor's image: the render, with its noise
        assert found is not None
        u, v, angle, area = found
        mx, my = cam.pixel_to_chuck(u, v, ctx.z_wafer + ctx.size)
        true = task.part.true_pose(d)
        errs.append((mx - true[0], my - true[1]))
        angles.append(math.remainder(cam.yaw_in_chuck(angle) - true[3], math.pi / 2))
    pitch = lay.camera.field_of_view_m / lay.camera.width_px
    return np.array(errs) / pitch, np.array(angles), pitch


@pytest.mark.parametrize("name", [TOOL, FIXED])
def test_localization_stays_sub_pixel_under_the_image_noise_of_a_real_sensor(name):
    """The same with the camera scenarios' 2 grey levels of noise per pixel: the locator weighs only the
    part's neighbourhood (vision.py MARGIN_PX), so the noise on the rest of the image does not pull it."""
    err_px, err_rad, pitch = _localization_errors(name, noise_std=2.0)
    print(f"{name} (noise 2 DN): worst |error| {np.abs(err_px).max():.4f} px, {np.abs(err_rad).max() * 1e6:.1f} urad")
    assert np.abs(err_px).max() < SUB_PIXEL_PX
    assert np.abs(err_rad).max() < ANGLE_RAD


@pytest.mark.parametrize("name", [TOOL, FIXED])
def test_localization_is_sub_pixel_against_the_true_pose(name):
    """The part located in the rendered image against MuJoCo's pose of it: within SUB_PIXEL_PX of a
    pixel (0.1 px: 0.16 um on the tool-mounted camera's 1.56 um pixels, 0.25 um on the fixed one's 2.5 um)
    and ANGLE_RAD, at poses anywhere within the pocket tolerance (measured: 0.008 px = 13 nm and 82 urad on the
    tool-mounted camera, 0.037 px = 93 nm and 24 urad on the fixed one; seed 3, 6 poses each)."""
    err_px, err_rad, pitch = _localization_errors(name)
    print(f"{name}: worst |error| {np.abs(err_px).max():.4f} px ({np.abs(err_px).max() * pitch * 1e9:.1f} nm), "
          f"{np.abs(err_rad).max() * 1e6:.1f} urad")
    assert np.abs(err_px).max() < SUB_PIXEL_PX
    assert np.abs(err_rad).max() < ANGLE_RAD


def test_the_located_centre_moves_with_the_part_by_a_fraction_of_a_pixel():
    """A part shifted by a third of a pixel is located a third of a pixel further (sub-pixel resolution
    itself, not only a small bias): the difference of two images, to 0.05 px, for a part square to the
    pixel grid (the worst case: without layout.camera.supersampling it moves by 0 or 1/2 px)."""
    s = scenario_mod.load(FIXED)
    sim = Simulation(s)
    task = make_task(s, sim)
    ctx = task.ctx
    cam, d = ctx.camera, sim.data
    pitch = s.layout.camera.field_of_view_m / s.layout.camera.width_px
    sx, sy = part_slot(s.layout, 0, 0)
    us = []
    for dx in (0.0, pitch / 3):
        task.part.activate(sim, (sx + 3e-6 + dx, sy, ctx.z_wafer + ctx.size / 2))
        mujoco.mj_forward(sim.model, d)
        us.append(vision.locate(cam.render(d))[0])
    assert us[1] - us[0] == pytest.approx(1 / 3, abs=0.05)


def test_the_pocket_offsets_are_seeded_and_within_the_tolerance():
    s = scenario_mod.load(TOOL, {"layout.camera.enabled": False})
    a = make_task(s, Simulation(s)).ctx.pocket
    b = make_task(s, Simulation(s)).ctx.pocket
    s1 = scenario_mod.load(TOOL, {"layout.camera.enabled": False, "sensors.seed": 1})
    c = make_task(s1, Simulation(s1)).ctx.pocket
    assert a == b and a != c
    tol_m, tol_rad = s.layout.parts.pocket_tolerance_m, s.layout.parts.pocket_tolerance_rad
    for dx, dy, dyaw in a + c:
        assert abs(dx) <= tol_m and abs(dy) <= tol_m and abs(dyaw) <= tol_rad
    zero = scenario_mod.load("pick_and_place_gantry")
    assert all(o == (0.0, 0.0, 0.0) for o in make_task(zero, Simulation(zero)).ctx.pocket)


ONE_PART = {"task.parts": [{"slot": "0_0", "site": "a"}]}  # site a: theta 0, the fingers' faces along y


def test_camera_on_places_within_a_micrometre_and_off_by_the_pocket_offset(run_scenario):
    """20 um pocket tolerance. Camera on: placed within 1 um. Off: the fingers centre the part across
    their faces (x) but not along them (y): it arrives off its site by its pocket offset along y
    (the independent figure: the drawn offset, within 1 um), of the order of the tolerance."""
    on = run_scenario(TOOL, **ONE_PART).parts[0]
    off = run_scenario(TOOL, **ONE_PART, **{"layout.camera.enabled": False}).parts[0]
    assert on["success"], on["failure_reason"]
    assert abs(on["placement_error_x_m"]) < 1e-6 and abs(on["placement_error_y_m"]) < 1e-6
    assert abs(on["location_error_x_m"]) < 0.2e-6 and abs(on["location_error_y_m"]) < 0.2e-6
    assert on["pocket_offset_y_m"] == off["pocket_offset_y_m"]
    assert abs(off["pocket_offset_y_m"]) > 5e-6  # seed 0 draws 15 um: the test means something
    assert off["placement_error_y_m"] == pytest.approx(off["pocket_offset_y_m"], abs=1e-6)
    assert abs(off["placement_error_x_m"]) < 1e-6
    assert not off["success"] and "location_error_x_m" not in off


@pytest.mark.parametrize("sets, words", [
    (["layout.camera.mount=\"side\""], ["layout.camera.mount", "tool"]),
    (["layout.camera.width_px=20"], ["layout.camera.field_of_view_m", "10 px"]),
    (["layout.camera.working_distance_m=1e-4"], ["layout.camera.working_distance_m", "120 degrees"]),
    (["layout.camera.mount=\"fixed\""], ["layout.camera.field_of_view_m", "whole tray"]),
    (["layout.camera.light_level=2"], ["layout.camera.light_level", "[0, 1]"]),
    (["layout.camera.width_px=5000"], ["layout.camera.width_px", "4096"]),
    (["layout.camera.supersampling=7"], ["layout.camera.width_px", "supersampling 7"]),
    (["layout.camera.lens=\"fisheye\""], ["layout.camera.lens", "telecentric"]),
    (["layout.parts.pocket_tolerance_rad=1.0"], ["layout.parts.pocket_tolerance_rad", "pi/4"]),
])
def test_bad_camera_keys_are_one_line_errors(tmp_path, sets, words):
    args = [a for s_ in sets for a in ("--set", s_)]
    r = cli_in_process("run", TOOL, *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert "\n" not in line
    for w in words:
        assert w in line, line
    assert not (tmp_path / "o").exists()


def test_without_an_opengl_platform_a_camera_scenario_stops_with_the_install_line(tmp_path):
    """EGL made unusable (PyOpenGL told to use another platform): exit 2, one line naming what to install,
    nothing written; the camera's renderer is only imported when a camera is on."""
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa", PYTHONPATH=str(REPO))
    env.pop("MUJOCO_GL", None)
    r = subprocess.run([sys.executable, "-m", "microrobot", "run", TOOL, "--no-record", "--out", str(tmp_path / "o")],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "layout.camera.enabled" in line and "libegl1" in line, line
    assert not (tmp_path / "o").exists()
    script = ("import sys; from microrobot.schema import scenario; from microrobot.results.runner import run; "
              f"run(scenario.load('pick_and_place_gantry', {{'duration_s': 0.01}}), __import__('pathlib').Path("
              f"{str(tmp_path / 'p')!r}), record=False, progress=False); "
              "print(sorted(m for m in sys.modules if m in ('microrobot.robot.camera', 'mujoco.egl', 'OpenGL')))")
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"
