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

The measured force vector (`vector`, world x, y, z [N]: the force on the tool
from what it touches). The sensor works in its own frame: `axis` is its pressing
direction there (the approach, pointing at the work), `lat1`, `lat2` complete
an orthonormal basis. Its axial component is -measured (the pressing component
above, the same sample: measured = -axis . local vector); its two lateral
components are registered in `lat_reading` and sampled like measured, each
tared at the same tare request, with their own noise (`lateral_noise_std_n`,
from a second generator `rng_lateral`, so measured's noise sequence is the one
it has without them) and resolution (`lateral_resolution_n`). The local vector
is turned to world by the sensor frame's orientation (a MuJoCo framequat sensor
at `quat_adr`, read with the register; -1: the frame is the world's). Lateral
sources (`lateral`):
  LAT_NONE    0 (SPRING: the pressing component only);
  LAT_SITE    a MuJoCo site force sensor at `lat_adr` (the force the body's
              parent exerts on it, site frame; the force on the tool is its
              negative): SITE's own sensor, or one on the compliant gripper's
              flexure body where that has no lateral compliance (the flexure's
              constraint force: it also carries the inertia of the fingers
              below it, ~40 mg on the shipped layouts);
  LAT_JOINTS  lateral flexure joints (jointpos at `lat_adr` and `lat_adr2`,
              along lat1 and lat2, stiffnesses `lat_k1`, `lat_k2`): deflection
              times stiffness, as the axial flexure.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.schema.params import param
from microrobot.physics.contact import spring_force
from microrobot.schema.records import ColumnSpec, array_field

SPRING, SITE, CONTACT, FLEXURE = range(4)
SOURCE_NAMES = {SPRING: "spring", SITE: "site", CONTACT: "contact", FLEXURE: "flexure"}
# Where a force sensor's lateral components come from (ForceSensorRecord.lateral; module doc).
LAT_NONE, LAT_SITE, LAT_JOINTS = range(3)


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
    force_lateral_noise_std_n: float = param(0.0, "N", "force sensor: noise standard deviation of each lateral "
                                             "component of the measured force vector (0 = ideal)", "nonnegative")
    force_lateral_resolution_n: float = param(0.0, "N", "force sensor: resolution of each lateral component "
                                              "(0 = ideal)", "nonnegative")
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
    # The vector's lateral components (module doc).
    lateral: int = LAT_NONE
    lat_adr: int = -1  # LAT_SITE: the site force sensor's sensordata address; LAT_JOINTS: lat1's jointpos
    lat_adr2: int = -1  # LAT_JOINTS: lat2's jointpos
    lat_k1: float = 0.0  # LAT_JOINTS: stiffnesses along lat1, lat2 [N/m]
    lat_k2: float = 0.0
    lat1: np.ndarray = array_field((3,), "first lateral direction, sensor frame")
    lat2: np.ndarray = array_field((3,), "second lateral direction, sensor frame")
    quat_adr: int = -1  # sensordata address of the sensor frame's world orientation (framequat); -1: world
    frame_quat: np.ndarray = array_field((4,), "register: the sensor frame's orientation (w, x, y, z)")
    lat_reading: np.ndarray = array_field((2,), "register: lateral components of the force on the tool [N]")
    lat_tare: np.ndarray = array_field((2,), "lateral tare [N]")
    lateral_noise_std_n: float = 0.0
    lateral_resolution_n: float = 0.0
    rng_lateral: np.uint64 = 0  # the lateral components' noise generator state (splitmix64)


# The columns force sensors give a run (kernel/columns.py): the tool's pressing component under force control,
# its world vector in closed loop (a site or flexure sensor), the grip force in pick-and-place.
MEASURED_COLUMN = ColumnSpec("f_measured", "N", "measured", "force-sensor reading the controller used (tared "
                             "once force control starts)", "force", "tool", "force control")
VECTOR_COLUMNS = tuple(ColumnSpec(f"f_measured_{a}", "N", f"vector.{i}", f"measured force on the tool from what it "
                                  f"touches, world {a} (the force sensor's vector: tared with f_measured, lateral "
                                  "noise sensors.force_lateral_*)", "force_vector", "tool",
                                  "closed loop, a site or flexure force sensor") for i, a in enumerate("xyz"))
GRIP_COLUMN = ColumnSpec("f_grip", "N", "measured", "grip-force sensor reading (a gripper; tared before each grasp)",
                         "grip", "grip", "pick-and-place")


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
def _splitmix(state):
    """splitmix64: (the advanced state, a uniform number in (0, 1))."""
    z = state + np.uint64(0x9E3779B97F4A7C15)
    state = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return state, ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def _box_muller(u1: float, u2: float) -> float:
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@numba.njit(cache=True, inline="always")
def gaussian(s) -> float:
    """A standard normal number (Box-Muller) from the sensor's generator."""
    s.rng, u1 = _splitmix(s.rng)
    s.rng, u2 = _splitmix(s.rng)
    return _box_muller(u1, u2)


@numba.njit(cache=True, inline="always")
def gaussian_lateral(s) -> float:
    """A standard normal number from the sensor's second generator (the lateral components)."""
    s.rng_lateral, u1 = _splitmix(s.rng_lateral)
    s.rng_lateral, u2 = _splitmix(s.rng_lateral)
    return _box_muller(u1, u2)


@numba.njit(cache=True, inline="always")
def sample_force(s) -> None:
    """One control sample of force sensor s: tare if asked, then measured and the vector (module doc)."""
    if s.tare_pending != 0:
        s.tare = s.reading
        s.lat_tare[0] = s.lat_reading[0]
        s.lat_tare[1] = s.lat_reading[1]
        s.tare_pending = 0
    f = s.reading - s.tare
    if s.noise_std_n > 0.0:
        f += s.noise_std_n * gaussian(s)
    s.measured = quantize(f, s.resolution_n)
    c1 = s.lat_reading[0] - s.lat_tare[0]
    c2 = s.lat_reading[1] - s.lat_tare[1]
    if s.lateral_noise_std_n > 0.0:
        c1 += s.lateral_noise_std_n * gaussian_lateral(s)
        c2 += s.lateral_noise_std_n * gaussian_lateral(s)
    c1 = quantize(c1, s.lateral_resolution_n)
    c2 = quantize(c2, s.lateral_resolution_n)
    # The local vector: -measured along the pressing axis, the lateral components along lat1, lat2.
    lx = -s.measured * s.axis[0] + c1 * s.lat1[0] + c2 * s.lat2[0]
    ly = -s.measured * s.axis[1] + c1 * s.lat1[1] + c2 * s.lat2[1]
    lz = -s.measured * s.axis[2] + c1 * s.lat1[2] + c2 * s.lat2[2]
    w, x, y, z = s.frame_quat[0], s.frame_quat[1], s.frame_quat[2], s.frame_quat[3]
    s.vector[0] = (1.0 - 2.0 * (y * y + z * z)) * lx + 2.0 * (x * y - w * z) * ly + 2.0 * (x * z + w * y) * lz
    s.vector[1] = 2.0 * (x * y + w * z) * lx + (1.0 - 2.0 * (x * x + z * z)) * ly + 2.0 * (y * z - w * x) * lz
    s.vector[2] = 2.0 * (x * z - w * y) * lx + 2.0 * (y * z + w * x) * ly + (1.0 - 2.0 * (x * x + y * y)) * lz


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
    if s.lateral == LAT_SITE:  # the force on the tool: minus what the parent exerts on it
        a = s.lat_adr
        fx, fy, fz = -sensordata[a], -sensordata[a + 1], -sensordata[a + 2]
        s.lat_reading[0] = fx * s.lat1[0] + fy * s.lat1[1] + fz * s.lat1[2]
        s.lat_reading[1] = fx * s.lat2[0] + fy * s.lat2[1] + fz * s.lat2[2]
    elif s.lateral == LAT_JOINTS:  # what pushes the flexure deflects it along its joint
        s.lat_reading[0] = s.lat_k1 * sensordata[s.lat_adr]
        s.lat_reading[1] = s.lat_k2 * sensordata[s.lat_adr2]
    if s.quat_adr >= 0:
        for i in range(4):
            s.frame_quat[i] = sensordata[s.quat_adr + i]


def seed_state(seed: int, index: int) -> int:
    """A distinct generator state for sensor `index` from the scenario's seed."""
    return (seed * 0x9E3779B97F4A7C15 + (index + 1) * 0xD1B54A32D192ED03) % (1 << 64)


LATERAL_SEED_OFFSET = 1000  # the lateral generator of sensor i starts at seed_state(seed, i + this)


def lateral_seed_state(seed: int, index: int) -> int:
    """The lateral components' generator state of sensor `index` (distinct from every sensor's own)."""
    return seed_state(seed, index + LATERAL_SEED_OFFSET)
