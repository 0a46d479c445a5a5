"""The robot as a standalone MJCF file (`microrobot model --xml`) and `microrobot view` without a display."""
import mujoco
import numpy as np
import pytest

from conftest import cli, cli_in_process
from microrobot.plant import model
from microrobot.interface import standalone


@pytest.mark.parametrize("target", ["gantry", "pick_and_place_wafer_stage"])
def test_the_exported_file_loads_in_plain_mujoco_with_the_same_model(tmp_path, target):
    path = tmp_path / "robot.xml"
    r = cli_in_process("model", target, "--xml", str(path), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    plain = mujoco.MjModel.from_xml_path(str(path))  # plain MuJoCo, nothing of this project
    s = standalone.target_scenario(target)
    ours = model.build(s.layout, s.dt_s, parts_as_geoms=True).model
    assert (plain.nbody, plain.njnt, plain.ngeom, plain.nu, plain.nsensor, plain.npair, plain.neq) == \
           (ours.nbody, ours.njnt, ours.ngeom, ours.nu, ours.nsensor, ours.npair, ours.neq)
    for b in range(ours.nbody):
        assert plain.body(b).name == ours.body(b).name
    for field in ("body_mass", "body_inertia", "body_ipos", "jnt_range", "jnt_stiffness", "geom_friction",
                  "geom_solref", "geom_solimp", "geom_contype", "geom_conaffinity", "geom_size", "pair_solref",
                  "pair_solimp", "pair_margin", "actuator_gear", "actuator_ctrlrange", "eq_solref"):
        # MuJoCo's XML writer prints 6 significant digits: computed values (a box's inertia m/12*(a^2+b^2))
        # come back to 1e-6, values set as written (masses, solref, gear) exactly.
        np.testing.assert_allclose(getattr(plain, field), getattr(ours, field), rtol=1e-5, atol=0, err_msg=field)
    np.testing.assert_allclose(plain.key("home").qpos, ours.qpos0, rtol=1e-5, atol=0)
    assert plain.opt.timestep == ours.opt.timestep and plain.opt.tolerance == ours.opt.tolerance

    # The same dynamics from home: the stages fall and the flexures swing alike under gravity alone.
    d_plain, d_ours = mujoco.MjData(plain), mujoco.MjData(ours)
    mujoco.mj_resetDataKeyframe(plain, d_plain, plain.key("home").id)
    for _ in range(200):
        mujoco.mj_step(plain, d_plain)
        mujoco.mj_step(ours, d_ours)
    moved = np.abs(d_ours.qpos - ours.qpos0).max()
    assert moved > 1e-9, "something moved under gravity"
    np.testing.assert_allclose(d_plain.qpos - ours.qpos0, d_ours.qpos - ours.qpos0, rtol=0, atol=1e-4 * moved)


def test_a_summary_without_xml_lists_every_body(tmp_path):
    r = cli_in_process("model", "wafer_stage", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("x_stage", "y_stage", "theta_stage", "chuck", "z_stage", "gripper"):
        assert name in r.stdout


@pytest.mark.parametrize("args, words", [
    (["model", "nothere"], ["TARGET", "gantry", "scenario"]),
    (["model", "gantry", "--xml", "/nonexistent/dir/robot.xml"], ["--xml", "existing directory"]),
    (["model", "gantry", "--set", "layout.axes.x.carriage_mass_kg=1e-30"], ["carriage_mass_kg", "1e-9 kg"]),
])
def test_bad_model_targets_are_one_line_errors(tmp_path, args, words):
    r = cli_in_process(*args, cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert all(w in r.stderr for w in words), r.stderr


def test_view_without_a_display_is_one_line_and_exit_2(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = cli("view", "gantry", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "needs a display" in r.stderr and "--xml" in r.stderr
