"""The top-view microscope camera ([layout.camera]): MuJoCo's offscreen renderer draws what it sees.

The camera is a MuJoCo camera in the model (plant/model.py add_camera: on the tool body beside the tip,
or on the chuck over the tray), looking straight down, a pinhole whose vertical field of view gives
field_of_view_m across the image's width at working_distance_m. Lighting is MuJoCo's headlight, which
sits at the camera: "coaxial" is its directional light along the optical axis (faces towards the
camera bright, side faces dark), "diffuse" its ambient light alone; the model's other lights are off
in the camera's images.

Rendering needs an OpenGL platform. This module picks EGL (headless, Mesa or a GPU driver) unless
MUJOCO_GL=osmesa asks for OSMesa, and makes its own context, so that `import mujoco` elsewhere never
depends on it; nothing imports this module unless a camera is on. Without a platform Camera() raises a
one-line ScenarioError saying what to install (before anything runs).

The image is the sensor's: MuJoCo draws the true state (the camera where the simulation truly has it),
and layout.camera.noise_std adds Gaussian noise in grey levels (seeded by sensors.seed; none with
sensors.ideal). The mapping from pixels to the chuck frame is the robot's: the intrinsics from the
model, the extrinsics from the nominal model at the encoder readings (robot/nominal.py) off by the
calibration error (layout.camera.calibration_error_*: in the camera's frame, along its x and y and
about its optical axis). So a drift, a stage error or a calibration error shows in what it locates.
"""
from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from microrobot.schema.params import ScenarioError

INSTALL = ("an OpenGL platform for MuJoCo's offscreen renderer: install Mesa's EGL (apt-get install libegl1 "
           "libegl-mesa0 libgl1-mesa-dri libgbm1; or a GPU driver's EGL), or OSMesa (libosmesa6) with "
           "MUJOCO_GL=osmesa")


def gl_context(width: int, height: int, source: str = "layout.camera"):
    """A current offscreen OpenGL context (EGL, or OSMesa if MUJOCO_GL=osmesa); ScenarioError if none
    (source: the scenario, for the message)."""
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    try:
        if backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.egl import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # ImportError, OSError, RuntimeError, EGL errors: no platform here
        raise ScenarioError(source, "layout.camera.enabled", INSTALL + f" ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})", True) from None
    return ctx


class Camera:
    """The layout's camera on `robot` (robot/interface.py) in the simulation `sim` (module doc). image() ->
    (H, W, 3) uint8 RGB, row 0 at the top; image right = the camera's +x, image up = its +y. It draws
    supersampling times the resolution in x and y and averages each pixel's block (a sensor pixel
    integrates the light over its area)."""

    def __init__(self, robot, sim, params, sensors=None, source: str = "layout.camera"):
        m = sim.model
        self.p, self.model, self.robot, self._sim = params, m, robot, sim
        ideal = sensors is None or sensors.ideal
        self.noise_std = 0.0 if ideal else float(params.noise_std)
        # Its own stream of sensors.seed (key 18; the pockets' are 16 and 17).
        self._rng = np.random.default_rng([int(sensors.seed) if sensors is not None else 0, 18])
        c, s_ = math.cos(params.calibration_error_yaw_rad), math.sin(params.calibration_error_yaw_rad)
        self._cal_R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])  # camera from calibrated camera
        self._cal_p = np.array([params.calibration_error_x_m, params.calibration_error_y_m, 0.0])
        self.id = m.camera("microscope").id
        self.width, self.height = int(params.width_px), int(params.height_px)
        self.ss = int(params.supersampling)
        W, H = self.width * self.ss, self.height * self.ss  # what the renderer draws (supersampled)
        self._gl = gl_context(W, H, source)
        self._ctx = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(m, maxgeom=2000)
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.id
        self._rect = mujoco.MjrRect(0, 0, W, H)
        self._rgb = np.zeros((H, W, 3), np.uint8)
        self.telecentric = int(m.cam_projection[self.id]) == int(mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC)
        if self.telecentric:  # the pixel pitch [m], from the image's height
            self.pitch_m = m.cam_fovy[self.id] / self.height
        else:  # the focal length in pixels, from the model's vertical field of view
            self.focal_px = (self.height / 2) / math.tan(math.radians(m.cam_fovy[self.id]) / 2)

    def image(self) -> np.ndarray:
        """The sensor's image now: the rendered state with the image noise."""
        img = self.render(self._sim.data)
        if self.noise_std > 0.0:
            noisy = img + self._rng.normal(0.0, self.noise_std, img.shape)
            img = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return img

    def render(self, d) -> np.ndarray:
        """The noiseless image of the state in d (its kinematics as the last step left them)."""
        m, level = self.model, self.p.light_level
        head = m.vis.headlight
        saved = (head.ambient.copy(), head.diffuse.copy(), head.specular.copy(), int(head.active))
        if self.p.lighting == "coaxial":
            head.ambient[:], head.diffuse[:], head.specular[:] = 0.05 * level, level, 0.1 * level
        else:
            head.ambient[:], head.diffuse[:], head.specular[:] = level, 0.0, 0.0
        head.active = 1
        self._gl.make_current()
        try:
            mujoco.mjv_updateScene(m, d, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
            self._scene.nlight = 1  # the headlight (first): the model's own lights are off for the camera
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        finally:
            head.ambient[:], head.diffuse[:], head.specular[:], head.active = saved
        k = self.ss
        if k == 1:
            return np.flipud(self._rgb).copy()
        acc = np.zeros((self.height, self.width, 3), np.uint16)  # each pixel's k x k block, summed by slices
        for i in range(k):
            for j in range(k):
                acc += self._rgb[i::k, j::k]
        return np.flipud((acc + (k * k) // 2) // (k * k)).astype(np.uint8)

    # --- the robot's mapping: the calibrated pose on the nominal model ---------------------------

    def calibrated_pose(self):
        """(position, orientation) of the camera as the robot believes it (world frame of the nominal model
        at the encoders), and the nominal model itself (its chuck frame)."""
        kin = self.robot.kinematics()
        p, R = kin.camera_pose(self.id)
        return p + R @ self._cal_p, R @ self._cal_R, kin

    def pixel_to_chuck(self, u: float, v: float, z_chuck: float) -> np.ndarray:
        """Image point (u right, v down, in pixels from the top-left corner of the top-left pixel) on the
        chuck-frame plane z = z_chuck: (x, y) in the robot's chuck frame [m]."""
        p, R, kin = self.calibrated_pose()
        return _pixel_to_plane(self, p, R, kin.to_chuck, kin.rotation(), u, v, z_chuck)

    def yaw_in_chuck(self, angle_image: float) -> float:
        """An image angle (counter-clockwise from the image's +u axis as seen on the screen, v up) as a
        yaw about the robot's chuck vertical [rad]."""
        _, R, kin = self.calibrated_pose()
        Rc = kin.rotation().T @ R
        return angle_image + math.atan2(Rc[1, 0], Rc[0, 0])

    # --- the truth, for the recorder's marks -----------------------------------------------------

    def true_pixel(self, world, p_chuck) -> tuple[float, float]:
        """Where true chuck-frame point p_chuck appears in the image (world: world/cell.py PartWorld)."""
        d, frame = self._sim.data, world.frame
        R = d.cam_xmat[self.id].reshape(3, 3)
        p_cam = R.T @ (frame.to_world(d, np.asarray(p_chuck, float)) - d.cam_xpos[self.id])
        s = 1.0 / self.pitch_m if self.telecentric else -self.focal_px / p_cam[2]
        return float(self.width / 2 + s * p_cam[0]), float(self.height / 2 - s * p_cam[1])

    def close(self) -> None:
        """Free the GL resources (also when the task is garbage-collected: a sweep runs many cases in one
        process)."""
        if getattr(self, "_gl", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._gl.free()
            self._gl = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: nothing left to free into
            pass


def _pixel_to_plane(cam, p, R, to_chuck, chuck_R, u: float, v: float, z_chuck: float) -> np.ndarray:
    """Image point (u, v) of camera `cam` at pose (p, R) (world) on the chuck-frame plane z = z_chuck."""
    if cam.telecentric:  # a parallel ray through the image point
        offset = np.array([u - cam.width / 2, -(v - cam.height / 2), 0.0]) * cam.pitch_m
        origin = to_chuck(p + R @ offset)
        ray = chuck_R.T @ (R @ np.array([0.0, 0.0, -1.0]))
    else:
        ray_cam = np.array([u - cam.width / 2, -(v - cam.height / 2), -cam.focal_px])
        origin = to_chuck(p)
        ray = chuck_R.T @ (R @ ray_cam)
    s = (z_chuck - origin[2]) / ray[2]
    return (origin + s * ray)[:2]
