"""The robot as a real controller has it: observations from its sensors, commands as verbs, the nominal model.

The task layer talks to the simulated machine only through a Robot (Drake wires a controller to sensor
ports only; robosuite hands its controllers corrupted observations: the same idea). What it offers:

  observations  time_s; encoder(axis): the axis's encoder reading as the servo saw it at its latest
                sample (quantized: sensors.encoder_resolution_*); reference(axis): the position the
                axis is commanded to now; mode(axis); force(sensor): the force sensor's reading at its
                latest sample (tared, noisy, quantized), force_vector(sensor) where the tool has a
                multi-axis one; gripper_opening(): the gripper's encoder; the camera's images
                (robot/camera.py); fired: the stop condition the latest event was (an observed one: a
                time, an encoder within a tolerance, a force-sensor threshold)
  nominal       the layout's kinematics at the encoder readings (robot/nominal.py): tip_height(),
                tip_in_chuck(), tool_yaw(), solve(...) (the lateral IK)
  commands      hold, ramp, move, follow, set_mode, set_force, grip, release, tare, set_gains, end_run;
                check_stops(stops): what ends the robot's current step must be an observed quantity

It never reads MuJoCo's state for the task: the encoders and the force sensors are the kernel's sensor
records (what the servo itself reads), the nominal model a scratch MjData of its own.
"""
from __future__ import annotations

import numpy as np

from microrobot.control.registry import MODES
from microrobot.control.trajectory import Segment, plan_move, reference, set_hold, set_ramp, set_segment
from microrobot.kernel.loop import STOP_AXIS_NEAR, STOP_SENSOR_ABOVE, STOP_SENSOR_BELOW, STOP_TIME
from microrobot.robot.nominal import NominalKinematics

# The stop kinds a robot may wait on: what its own clock, encoders and force sensors say.
OBSERVED_STOPS = (STOP_TIME, STOP_AXIS_NEAR, STOP_SENSOR_ABOVE, STOP_SENSOR_BELOW)


class Robot:
    """What the task layer may know of and do to the simulated machine (module doc)."""

    def __init__(self, sim, layout):
        self._sim = sim
        self.layout = layout
        self.axis_names = tuple(sim.axis_names)
        self.sensor_names = tuple(sim.sensor_names)
        self.dt_s = float(sim.scenario.dt_s)
        self._axis = {n: i for i, n in enumerate(self.axis_names)}
        self._control = {n: sim.axes[i]["control"] for n, i in self._axis.items()}
        self._encoder = {n: sim.axes[i]["encoder"] for n, i in self._axis.items()}
        homes = {n: layout.axes[n].home for n in self.axis_names}
        self.nominal = NominalKinematics(sim.model, sim.built, homes=homes) if _has_chuck(sim.model) else None
        self.camera = None  # robot/camera.py CameraSensor, where the layout has a camera (set by the task)

    # --- observations ---------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self._sim.time_s

    def encoder(self, axis: str) -> float:
        """Axis `axis`'s encoder reading at its latest sample [m or rad]."""
        return float(self._encoder[axis]["x_m"])

    def encoders(self) -> dict[str, float]:
        return {n: self.encoder(n) for n in self.axis_names}

    def reference(self, axis: str) -> float:
        """The position axis `axis` is commanded to now (its motion reference)."""
        return float(reference(self.time_s, self._control[axis]["reference"])[0])

    def mode(self, axis: str) -> str:
        return MODES[int(self._control[axis]["mode"])]

    def sensor(self, name: str) -> int:
        """A force sensor's index by name ("tool", "grip")."""
        return self.sensor_names.index(name)

    def sensor_source(self, sensor: str) -> int:
        """What force sensor `sensor` is (physics/sensors.py: SPRING, CONTACT, SITE, FLEXURE): hardware."""
        return int(self._sim.sensors[self.sensor(sensor)]["source"])

    def force(self, sensor: str) -> float:
        """Force sensor `sensor`'s reading at its latest sample (tared, noisy, quantized) [N]."""
        return float(self._sim.sensors[self.sensor(sensor)]["measured"])

    def force_vector(self, sensor: str = "tool") -> np.ndarray:
        """The tool's measured force vector, world x, y, z [N] (a multi-axis sensor; else zeros but the
        pressing component)."""
        return np.array(self._sim.sensors[self.sensor(sensor)]["vector"], dtype=float)

    def gripper_opening(self) -> float:
        """The gripper's encoder reading (each finger's distance from the centre) [m]."""
        return self.encoder(self.layout.gripper_axis)

    @property
    def fired(self):
        """The stop condition the latest event was."""
        return self._sim.fired_stop

    # --- the nominal model at the encoder readings ---------------------------------------------

    def kinematics(self, q: dict | None = None) -> NominalKinematics:
        """The nominal model at the encoder readings (with q's axes at the values given)."""
        here = self.encoders()
        if q:
            here.update(q)
        return self.nominal.at(here)

    def tip_height(self, q: dict | None = None) -> float:
        """The tip's height above the chuck as the nominal model puts it at the encoders [m]."""
        return self.kinematics(q).tip_height()

    def tip_in_chuck(self) -> np.ndarray:
        return self.kinematics().tip()

    def tool_yaw(self) -> float:
        return self.kinematics().tool_yaw()

    def solve(self, names: list[str], xy, yaw: float | None, fixed: dict) -> dict:
        """The lateral IK on the nominal model from the encoder readings (robot/nominal.py solve)."""
        return self.nominal.solve(self.encoders(), names, xy, yaw, fixed)

    # --- commands ------------------------------------------------------------------------------

    def set_mode(self, axis: str, mode: str) -> None:
        """Switch `axis` to controller `mode` (control/registry.py MODES) from the next step."""
        self._sim.set_mode(axis, mode)

    def hold(self, axis: str, position: float | None = None) -> None:
        """Hold `axis` at `position` (default: where its encoder reads now)."""
        set_hold(self._control[axis]["reference"], self.encoder(axis) if position is None else position)

    def ramp(self, axis: str, velocity: float) -> None:
        """Move `axis` at constant velocity from where its encoder reads now."""
        set_ramp(self._control[axis]["reference"], self.time_s, self.encoder(axis), velocity)

    def follow(self, axis: str, segment) -> None:
        """Make `axis` follow a planned Segment, or an object with apply(reference record) (a sine, an
        identification experiment's phase)."""
        r = self._control[axis]["reference"]
        if isinstance(segment, Segment):
            set_segment(r, segment)
        else:
            segment.apply(r)

    def move(self, targets: dict) -> float:
        """Synchronized jerk-limited rest-to-rest move of the named axes from their encoder readings to
        `targets`, under motion control; returns its end time [s]."""
        names = list(targets)
        lay = self.layout
        here = np.array([self.encoder(n) for n in names])
        goal = np.array([targets[n] for n in names])
        limits = np.array([[lay.axes[n].max_vel, lay.axes[n].max_acc, lay.axes[n].max_jerk] for n in names])
        t0 = self.time_s
        segments = plan_move(t0, here, goal, limits)
        for n, seg in zip(names, segments):
            if self.mode(n) != "motion":
                self.set_mode(n, "motion")
            set_segment(self._control[n]["reference"], seg)
        return t0 + segments[0].T

    def set_force(self, axis: str, sensor: str, desired_n: float, direction: float) -> None:
        """Force control of `axis` on force sensor `sensor` at desired_n [N], pressing when the axis moves
        towards `direction` (+1 or -1), from the next step (the law is changed in place if already on)."""
        self._sim.set_force_law(axis, self.sensor(sensor), desired_n, direction)
        if self.mode(axis) != "force":
            self.set_mode(axis, "force")

    def set_force_law(self, axis: str, sensor: str, desired_n: float, direction: float) -> None:
        """What force control on `axis` regulates, without switching to it."""
        self._sim.set_force_law(axis, self.sensor(sensor), desired_n, direction)

    def set_desired_force(self, axis: str, desired_n: float) -> None:
        self._control[axis]["force"]["desired_n"] = desired_n

    def grip(self, force_n: float, sensor: str = "grip") -> None:
        """Close the gripper under force control until `sensor` reads force_n (closing presses)."""
        axis = self.layout.gripper_axis
        self.set_force_law(axis, sensor, force_n, -1.0)
        self.set_mode(axis, "force")

    def release(self, open_position: float) -> float:
        """Open the gripper to open_position under motion control; returns the move's end time [s]."""
        axis = self.layout.gripper_axis
        self.set_mode(axis, "motion")
        return self.move({axis: open_position})

    def check_stops(self, stops) -> list:
        """The stops a robot's step waits on, checked to be observed quantities (OBSERVED_STOPS)."""
        for st in stops:
            if st.kind not in OBSERVED_STOPS:
                raise ValueError(f"a robot's stop must be one it can observe (time, an encoder, a force sensor): "
                                 f"kind {st.kind} ({st.reason!r}) is the world's")
        return list(stops)

    def tare(self, sensor: str) -> None:
        """Zero force sensor `sensor` at its next sample."""
        self._sim.request_tare(self.sensor(sensor))

    def set_gains(self, axis: str, **gains: float) -> None:
        self._sim.set_gains(axis, **gains)

    def end_run(self) -> None:
        """Nothing left to do: the run ends at this step."""
        self._sim.run[0]["end_step"] = self._sim.step_index

    def axis_index(self, axis: str) -> int:
        """The axis's index in stop conditions (STOP_AXIS_NEAR compares its encoder reading)."""
        return self._axis[axis]


def _has_chuck(model) -> bool:
    import mujoco

    return all(mujoco.mj_name2id(model, t, n) >= 0 for t, n in
               ((mujoco.mjtObj.mjOBJ_BODY, "chuck"), (mujoco.mjtObj.mjOBJ_SITE, "tip"),
                (mujoco.mjtObj.mjOBJ_BODY, "gripper")))
