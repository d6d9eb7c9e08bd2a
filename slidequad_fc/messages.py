"""Typed messages exchanged between flight tasks (the uORB equivalent).

Every message is a frozen dataclass carrying `timestamp_us` (microseconds since boot).
Frames and quaternion order are those of `slidequad_fc.frames`: NED world, FRD body,
Hamilton (w, x, y, z) body-to-NED. Estimate and ground truth share a type.
"""

from __future__ import annotations

import dataclasses
import math
from enum import IntEnum


def message(cls):
    """`@dataclass(frozen=True, slots=True)` with a constructor that costs about half as much.

    The stack builds a dozen messages every 4 ms. A frozen dataclass's `__init__` sets each field
    through `object.__setattr__` (its own `__setattr__` refuses); this one writes the slots through
    their descriptors. Instances stay immutable, and equality, hashing, repr, `replace` and
    `astuple` are the dataclass's own.
    """
    cls = dataclasses.dataclass(frozen=True, slots=True)(cls)
    fields = dataclasses.fields(cls)
    namespace = {f"_set_{f.name}": cls.__dict__[f.name].__set__ for f in fields}
    params = []
    for f in fields:
        if f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: message fields take plain (immutable) defaults")
        if f.default is dataclasses.MISSING:
            params.append(f.name)
        else:
            namespace[f"_default_{f.name}"] = f.default
            params.append(f"{f.name}=_default_{f.name}")
    body = "".join(f"    _set_{f.name}(self, {f.name})\n" for f in fields)
    exec(f"def __init__(self, {', '.join(params)}):\n{body}", namespace)  # noqa: S102 - our own field names
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    cls.__init__ = init
    return cls


class ControlMode(IntEnum):
    """How roll and pitch torque is produced (parameter SQ_CTRL_MODE)."""

    CONVENTIONAL = 0  # rotor speed deltas only, arms held at zero
    ARM_ONLY = 1      # sliding arms only: roll/pitch rotor deltas are exactly zero
    COMBINED = 2      # rotor deltas and arms together

    @classmethod
    def from_name(cls, name: str) -> "ControlMode":
        try:
            return cls[name.upper()]
        except KeyError:
            raise ValueError(f"unknown control mode {name!r}; "
                             f"choose from {', '.join(m.name.lower() for m in cls)}") from None


@message
class MassProperties:
    """Mass properties about the current CoG, body FRD axes, from the arm displacements.

    `inertia_kg_m2` holds tensor elements (xx, yy, zz, xy, xz, yz), so J[0][1] = xy = -sum m dx dy.
    `rotor_arm_m` holds each rotor's thrust point relative to the CoG (rotors 1..4).
    `arm_mass_fraction` is (mass moving with arm X, mass moving with arm Y) / total mass: the CoG
    moves by fraction * displacement, which sets the torque authority of the arms.
    """

    timestamp_us: int
    mass_kg: float
    cog_m: tuple[float, float, float]
    inertia_kg_m2: tuple[float, float, float, float, float, float]
    rotor_arm_m: tuple[tuple[float, float, float], ...]
    arm_mass_fraction: tuple[float, float]


@message
class VehicleState:
    """Rigid-body state of the body reference point (the geometric centre of the frame)."""

    timestamp_us: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    q: tuple[float, float, float, float]
    rate_frd_radps: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@message
class ArmState:
    """Measured arm displacements: arm X (rotors 1, 3) along body x, arm Y (rotors 2, 4) along y."""

    timestamp_us: int
    displacement_m: tuple[float, float]
    velocity_mps: tuple[float, float]


@message
class TrajectorySetpoint:
    """Position setpoint with optional velocity and acceleration feed-forward, NED."""

    timestamp_us: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0


@message
class AttitudeSetpoint:
    """Roll/pitch/yaw setpoint and the collective rotor speed w_h that holds the thrust."""

    timestamp_us: int
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust_n: float
    hover_speed_radps: float


@message
class ActuatorCommand:
    """Commands to the six actuators: four rotor speeds and two arm displacements.

    `rotor_delta_radps` records the (roll, pitch, yaw) rotor-speed deltas the mixer applied, so
    the arm_only guarantee (roll and pitch deltas exactly zero) can be checked from outside.
    """

    timestamp_us: int
    rotor_speed_radps: tuple[float, float, float, float]
    arm_displacement_m: tuple[float, float]
    rotor_delta_radps: tuple[float, float, float]


@message
class SensorImu:
    """One IMU sample: body rates and specific force (what an accelerometer reads: a - g), FRD."""

    timestamp_us: int
    gyro_frd_radps: tuple[float, float, float]
    accel_frd_mps2: tuple[float, float, float]


@message
class SensorGps:
    """A GNSS fix. `timestamp_us` is when the position was true (the receiver's latency is already
    behind it when the sample arrives). Altitude is above mean sea level."""

    timestamp_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    velocity_ned_mps: tuple[float, float, float]
    fix_type: int          # MAVLink GPS_FIX_TYPE: 0 none ... 3 3-D fix
    eph_m: float           # horizontal accuracy (1 sigma)
    epv_m: float           # vertical accuracy (1 sigma)
    satellites_visible: int
    speed_accuracy_mps: float  # velocity accuracy (1 sigma per axis)


@message
class SensorBaro:
    """Static pressure and temperature."""

    timestamp_us: int
    pressure_pa: float
    temperature_degc: float


@message
class SensorMag:
    """Magnetic field in body FRD [gauss]."""

    timestamp_us: int
    field_frd_gauss: tuple[float, float, float]


@message
class EstimatorStatus:
    """Health of the state estimate, for arming checks, SYS_STATUS and ESTIMATOR_STATUS.

    The ratios are the EKF's innovation test ratios as PX4 reports them: sqrt of the largest
    low-passed innovation^2 / (gate^2 * innovation variance) of the group's components, so 1 is
    the gate's edge; NaN when the group was not measured lately. The accuracies are 1-sigma of the
    position estimate (sqrt of the horizontal covariance trace, of the vertical variance); NaN
    before alignment. `gps_glitch`: a component of the last fix beyond its gate (raw ratio > 1).
    """

    timestamp_us: int
    attitude_valid: bool
    velocity_valid: bool
    position_valid: bool
    gps_fused: bool
    baro_fused: bool
    mag_fused: bool
    height_aided: bool = False  # baro or GPS altitude fused lately
    gps_glitch: bool = False
    vel_horiz_ratio: float = math.nan
    vel_vert_ratio: float = math.nan
    pos_horiz_ratio: float = math.nan
    pos_vert_ratio: float = math.nan  # GPS altitude and baro
    mag_ratio: float = math.nan
    pos_horiz_accuracy_m: float = math.nan
    pos_vert_accuracy_m: float = math.nan


class HealthComponent(IntEnum):
    """What the health checks judge; bit `1 << component` of a `HealthReport` mask."""

    GYRO = 0
    ACCEL = 1
    MAG = 2
    BARO = 3
    GPS = 4
    ARM_ENCODERS = 5
    ATTITUDE_ESTIMATE = 6
    POSITION_ESTIMATE = 7  # the local (horizontal) position estimate
    ARM_SERVOS = 8  # the sliding-arm servos follow their commands (the failure detector's verdict)


@message
class HealthReport:
    """The health checks' verdict (PX4's health_report): the components that exist (`present`),
    those failing their checks (`failing`, a required one that is missing included), and the
    failures that block arming, as the operator is told them (PX4's "Preflight Fail: ..." texts)."""

    timestamp_us: int
    present: int
    failing: int
    arming_failures: tuple[str, ...]


@message
class VehicleStatus:
    """Arming state and who is steering."""

    timestamp_us: int
    armed: bool
    control_mode: ControlMode
    flying_on_truth: bool  # the controller is fed ground truth (paper reproduction), not the estimate


@message
class ParameterUpdate:
    """The parameter store changed (PX4's parameter_update): each owner's task re-reads its own
    parameters when it sees a new one. `generation` is the store's change count."""

    timestamp_us: int
    generation: int


@message
class HomePosition:
    """Where the vehicle returns to and what relative altitudes are measured from (HOME_POSITION).

    Held in both frames because both are asked for: the geodetic point for HOME_POSITION and
    relative-altitude mission items, the NED point (in the estimator's local frame) for flying.
    `manual`: set by a command (DO_SET_HOME) rather than taken at arming, so arming keeps it.
    """

    timestamp_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    position_ned_m: tuple[float, float, float]
    yaw_rad: float
    manual: bool


@message
class BatteryState:
    """What the power module measures."""

    timestamp_us: int
    voltage_v: float
    current_a: float
    consumed_mah: float
    remaining_fraction: float  # 0..1
