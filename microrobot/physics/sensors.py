"""What a real controller sees: quantized encoders and noisy force sensors.

Encoder (one per axis): position rounded to its resolution (0 = ideal). The
controller derives velocity as the backward difference of successive encoder
readings over one sample period; with an ideal encoder and sample period = dt
this is exactly MuJoCo's velocity (semi-implicit Euler: x[k] - x[k-1] = dt*v[k]).
Which resolution an axis gets follows its stage kind: linear stages read
`encoder_resolution_m`, rotary stages `encoder_resolution_rad`, the gripper's
fingers are ideal.

Force sensors (a list, each its own record): every physics step the sensor's
register takes the physical reading of the step just taken (one step of
latency); at each control sample the controller sees

    measured = quantize(reading - tare + noise_std * N(0, 1), resolution)

What the register reads depends on the sensor's source:
  SPRING   the spring force K*pen + B*pen_dot of a monitored contact (the bench;
           see physics/contact.py for why not MuJoCo's solved force);
  SITE     a MuJoCo site force sensor, projected on the pressing direction
           (the robot's sensor between the gripper and the stage above it: it
           also carries the weight and inertia of what hangs below it);
  CONTACT  the normal force of a contact monitor (the grip-force sensor on a
           finger);
  FLEXURE  a compliant gripper's flexure deflection times its stiffness, what a
           capacitive microforce sensor reads (no inertia of the parts above it).
A tare requested by the task (`tare_pending`) is taken at the next sample.
The noise comes from a seeded generator kept in the sensor's own record, so a
run gives the same noise however it is cut into chunks.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.params import param
from microrobot.physics.contact import spring_force
from microrobot.records import array_field

SPRING, SITE, CONTACT, FLEXURE = range(4)


@dataclasses.dataclass(frozen=True)
class SensorParams:
    """Encoder and force-sensor models (scenario keys `sensors.*`)."""

    encoder_resolution_m: float = param(0.0, "m", "linear-stage encoder quantization step (0 = ideal; 20e-9 is "
                                        "typical)", "nonnegative")
    encoder_resolution_rad: float = param(0.0, "rad", "rotary-stage encoder quantization step (0 = ideal)",
                                          "nonnegative")
    force_noise_std_n: float = param(0.0, "N", "force-sensor noise standard deviation (0 = ideal)", "nonnegative")
    force_resolution_n: float = param(0.0, "N", "force-sensor resolution (0 = ideal)", "nonnegative")
    grip_noise_std_n: float = param(0.0, "N", "grip-force sensor noise standard deviation (0 = ideal)",
                                    "nonnegative")
    grip_resolution_n: float = param(0.0, "N", "grip-force sensor resolution (0 = ideal)", "nonnegative")
    seed: int = param(0, "-", "seed of the sensors' noise", "nonnegative")
    ideal: bool = param(False, "-", "ideal sensors: every resolution and noise above taken as 0 (to compare)")

    def effective(self) -> "SensorParams":
        """The sensors as simulated: all ideal when `ideal` is set."""
        if not self.ideal:
            return self
        return SensorParams(seed=self.seed, ideal=True)


@dataclasses.dataclass
class EncoderRecord:
    """One axis's encoder and the velocity estimate from it (kernel record)."""

    resolution: float = 0.0  # m (rad)
    x_m: float = 0.0  # latest reading
    v_m: float = 0.0  # backward difference over one sample period
    x_prev: float = 0.0
    started: int = 0


@dataclasses.dataclass
class ForceSensorRecord:
    """One force sensor (kernel record; see module doc)."""

    source: int = SPRING
    adr: int = 0  # sensordata address: contact sensor (SPRING), site force sensor (SITE), jointpos (FLEXURE)
    monitor: int = 0  # CONTACT: index of the contact monitor read
    axis: np.ndarray = array_field((3,), "SITE: reading = axis . force in the site frame")
    stiffness_n_per_m: float = 0.0  # SPRING: K; FLEXURE: the flexure's stiffness
    damping_ns_per_m: float = 0.0  # SPRING: B
    noise_std_n: float = 0.0
    resolution_n: float = 0.0
    rng: np.uint64 = 0  # noise generator state (splitmix64)
    tare_pending: int = 0
    tare: float = 0.0  # N
    reading: float = 0.0  # N, the register: the physical reading of the latest step
    measured: float = 0.0  # N, what the controller saw at the latest sample
    # The force on the tool from what it touches, world frame (x, y, z) [N], as the controller saw it at
    # the latest sample (tared, noisy, quantized): the lateral components admittance control reads.
    vector: np.ndarray = array_field((3,), "measured force on the tool, world x, y, z [N]")


@numba.njit(cache=True, inline="always")
def quantize(value: float, step: float) -> float:
    """value rounded to a multiple of step (unchanged when step == 0)."""
    if step > 0.0:
        return step * math.floor(value / step + 0.5)
    return value


@numba.njit(cache=True, inline="always")
def encoder_sample(e, x: float, period_s: float) -> None:
    """Read true position x into encoder record e; velocity by backward difference."""
    x_m = quantize(x, e.resolution)
    if e.started == 0:
        e.x_prev = x_m
        e.started = 1
    e.v_m = (x_m - e.x_prev) / period_s
    e.x_prev = x_m
    e.x_m = x_m


@numba.njit(cache=True, inline="always")
def _uniform(s) -> float:
    """A uniform number in (0, 1) from the sensor's splitmix64 state (advanced in place)."""
    z = s.rng + np.uint64(0x9E3779B97F4A7C15)
    s.rng = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def gaussian(s) -> float:
    """A standard normal number (Box-Muller) from the sensor's generator."""
    u1 = _uniform(s)
    u2 = _uniform(s)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@numba.njit(cache=True, inline="always")
def sample_force(s) -> None:
    """One control sample of force sensor s: tare if asked, then measured (module doc)."""
    if s.tare_pending != 0:
        s.tare = s.reading
        s.tare_pending = 0
    f = s.reading - s.tare
    if s.noise_std_n > 0.0:
        f += s.noise_std_n * gaussian(s)
    s.measured = quantize(f, s.resolution_n)


@numba.njit(cache=True, inline="always")
def read_force(s, sensordata: np.ndarray, contacts) -> None:
    """The register after a physics step: what the sensor's source reads now [N]."""
    if s.source == SITE:
        a = s.adr
        s.reading = sensordata[a] * s.axis[0] + sensordata[a + 1] * s.axis[1] + sensordata[a + 2] * s.axis[2]
    elif s.source == SPRING:
        s.reading = spring_force(sensordata, s.adr, s.stiffness_n_per_m, s.damping_ns_per_m)
    elif s.source == FLEXURE:
        s.reading = -s.stiffness_n_per_m * sensordata[s.adr]  # pushed back against the approach: positive
    else:
        s.reading = contacts[s.monitor].force_n


def seed_state(seed: int, index: int) -> int:
    """A distinct generator state for sensor `index` from the scenario's seed."""
    return (seed * 0x9E3779B97F4A7C15 + (index + 1) * 0xD1B54A32D192ED03) % (1 << 64)
