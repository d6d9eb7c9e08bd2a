"""The flight stack as it runs on the board: drivers, estimator, cascade, outputs, as scheduled tasks.

`Firmware.tasks()` is the task table, declared in one place in data-flow order. Tasks talk through
the typed `Bus`; the flight algorithms (slidequad_fc) get plain values and return messages.

The barometer on the bus (`sensor_baro`) is the corrected one, the raw reading less CAL_BARO0_OFF
(PX4's vehicle_air_data, what its estimator and HIGHRES_IMU use); the baro task runs the GNSS
calibration that sets the offset (slidequad_fc.baro_calibration) and writes it to the store, where
it persists (`param_listeners`, as for a parameter set by a ground station).

Parameters apply themselves, as PX4's modules subscribe to parameter_update: the `parameters` task
publishes `parameter_update` when the store has changed, and each task that owns flight code hands
its owners the new values (`set_params`) on its next run, between two of its cycles. A parameter
declared `reboot_required` is read only when the vehicle is built (the plant's by
`PlantConfig.from_params`, the battery pack's, the turn-on biases' and the EKF's initial
uncertainties by the constructors here).
"""

from __future__ import annotations

import math
from typing import Callable

from firmware_sim.sim import fault_injection
from firmware_sim.sim.battery import BatteryModel
from firmware_sim.runtime.bus import Bus
from firmware_sim.runtime.outputs import OutputDriver
from firmware_sim.sim.hal import Hal
from firmware_sim.sim.imu_truth import ImuReader
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sim.sensors import SensorSuite
from firmware_sim.sim.truth_feed import TruthFeed
from slidequad_fc.airframe import Airframe
from slidequad_fc.baro_calibration import BaroCalibration
from slidequad_fc.cascade import Cascade
from slidequad_fc.commander import Commander, CommandResult
from slidequad_fc.estimator import Estimator
from slidequad_fc.events import ActuatorSet, Event, Severity, StatusText
from slidequad_fc.failure_detector import ArmFailureDetector, ArmFault
from slidequad_fc.frames import GRAVITY_MPS2
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.health import assess as assess_health
from slidequad_fc.horizontal_aiding import HorizontalAiding, level_horizontally
from slidequad_fc.land_detector import LandDetector
from slidequad_fc.messages import (ActuatorCommand, AttitudeSetpoint, HealthComponent, HealthReport, ParameterUpdate,
                                   TrajectorySetpoint, VehicleState, VehicleStatus)
from slidequad_fc.mission_items import MissionStore
from slidequad_fc.params import ParamStore

BASE_RATE_HZ = 1000      # the scheduler's base tick: every task's rate divides it
ATTITUDE_RATE_HZ = 250   # IMU, estimator, attitude loop, outputs (PX4 flies attitude at ~250 Hz)
ARM_RATE_HZ = 250        # arm encoders and the arm loop
POSITION_RATE_HZ = 125   # every second attitude cycle
BARO_MAG_RATE_HZ = 50
GPS_RATE_HZ = 10
COMMANDER_RATE_HZ = 25
BATTERY_RATE_HZ = 10
HEALTH_RATE_HZ = 10      # PX4's commander runs its health checks at about this rate

# what `arm` answers while a health check fails, after each failure's own "Preflight Fail: ..." (PX4)
ARMING_DENIED_HEALTH = "Arming denied: Resolve system health failures first"
ARMING_DENIED_NO_STATE = "Arming denied: no state estimate"

SetpointSource = Callable[[int, VehicleState], TrajectorySetpoint]


class Firmware:
    """Owns the bus and the flight code; its task methods are what the scheduler runs."""

    def __init__(self, store: ParamStore, hal: Hal, home: GeodeticPoint, seed: int, airframe: Airframe,
                 missions: MissionStore | None = None, first_item_seq: int = 0, arducopter: bool = False):
        self.store = store
        values = store.values()
        self.hal = hal
        self._imu_reader = ImuReader(hal)
        self.origin = home  # the estimator's local-frame origin; home itself is set at arming
        self.bus = Bus()
        self.sensors = SensorSuite(values, home, seed)
        self.estimator = Estimator(values, home)
        self.baro_calibration = BaroCalibration(values)
        self.truth_feed = TruthFeed(values, seed)
        self.cascade = Cascade(values, airframe)
        self.missions = missions if missions is not None else MissionStore()
        self.commander = Commander(values, home, self.missions, first_item_seq, arducopter)
        self.land_detector = LandDetector(values)
        self.horizontal_aiding = HorizontalAiding()
        self.arm_failure_detector = ArmFailureDetector(values)
        hal.set_faults(values)  # the plant's actuator faults (SIM_ARM_STUCK, SIM_MOT_*) as the store says
        self.fault_injector = fault_injection.FaultInjector(self.sensors, hal, values)
        self.outputs = OutputDriver(values)  # which actuator each output drives (PWM_MAIN_FUNCn)
        self.battery = BatteryModel(values, values["SIM_KM"])
        self._weight_n = airframe.mass_kg * GRAVITY_MPS2
        # an override of the commander's setpoint (paper studies, tests): called at the position rate
        self.setpoint_source: SetpointSource | None = None
        self.event_listeners: list[Callable[[Event], None]] = []  # the commander's events, as they happen
        # told (name, value) of each parameter the flight code writes itself, to persist it
        self.param_listeners: list[Callable[[str, float], None]] = []
        self.load_source: Callable[[], int] = lambda: 0           # CPU load [permille], for SYS_STATUS
        self.latest_truth = None
        self._was_armed = False
        self._param_generation = store.generation
        # one parameter_update subscription per task that owns flight code (see the module notes)
        self._params_imu_sub = self.bus.subscribe("parameter_update")
        self._params_baro_sub = self.bus.subscribe("parameter_update")
        self._params_estimator_sub = self.bus.subscribe("parameter_update")
        self._params_mass_sub = self.bus.subscribe("parameter_update")
        self._params_commander_sub = self.bus.subscribe("parameter_update")
        self._params_position_sub = self.bus.subscribe("parameter_update")
        self._params_output_sub = self.bus.subscribe("parameter_update")
        self._params_battery_sub = self.bus.subscribe("parameter_update")
        self._gps_sub = self.bus.subscribe("sensor_gps")
        self._calibration_gps_sub = self.bus.subscribe("sensor_gps")
        self._baro_sub = self.bus.subscribe("sensor_baro")
        self._mag_sub = self.bus.subscribe("sensor_mag")
        # each control loop runs on a new state only (see `_estimator`)
        self._position_sub = self.bus.subscribe("control_state")
        self._attitude_sub = self.bus.subscribe("control_state")
        self._arm_sub = self.bus.subscribe("control_state")
        self._state_imu_us: int | None = None  # the IMU sample the last published state is from
        # when each driver last got a sample (None: never), for the health checks
        self._data_us: dict[HealthComponent, int | None] = dict.fromkeys(
            (HealthComponent.GYRO, HealthComponent.ACCEL, HealthComponent.MAG, HealthComponent.BARO,
             HealthComponent.GPS, HealthComponent.ARM_ENCODERS))
        self._publish_status(0)

    def tasks(self) -> tuple[Task, ...]:
        """The task table, in data-flow order (every rate divides BASE_RATE_HZ)."""
        return (
            #    name                run                      Hz  budget us  prio
            # a changed parameter store is announced first, so every task of the frame sees it
            Task("parameters",       self._parameters,       ATTITUDE_RATE_HZ, 20, -1),
            # drivers first: everything after them needs a fresh sample
            Task("sensors_imu",      self._sensors_imu,      ATTITUDE_RATE_HZ, 40, 0),
            Task("sensors_baro_mag", self._sensors_baro_mag, BARO_MAG_RATE_HZ, 40, 1),
            Task("sensors_gps",      self._sensors_gps,      GPS_RATE_HZ,      60, 2),
            Task("arm_encoders",     self._arm_encoders,     ARM_RATE_HZ,      20, 3),
            # the estimate the whole cascade flies on
            Task("estimator",        self._estimator,        ATTITUDE_RATE_HZ, 250, 4),
            # the paper's parameter estimation: J and CoG from the measured arm positions
            Task("mass_properties",  self._mass_properties,  POSITION_RATE_HZ, 80, 5),
            # arming, parameters and mode changes take effect here, between control cycles
            Task("commander",        self._commander,        COMMANDER_RATE_HZ, 80, 6),
            Task("position_control", self._position_control, POSITION_RATE_HZ, 120, 7),
            Task("attitude_control", self._attitude_control, ATTITUDE_RATE_HZ, 80, 8),
            Task("arm_control",      self._arm_control,      ARM_RATE_HZ,      60, 9),
            # last: the command of this cycle goes to the motors and servos
            Task("actuator_output",  self._actuator_output,  ATTITUDE_RATE_HZ, 20, 10),
            # the power module: what the rotors drew since the last sample
            Task("battery",          self._battery,           BATTERY_RATE_HZ, 40, 11),
            # health and arming checks, for SYS_STATUS (after the logs, before the link sends it)
            Task("health",           self._health,            HEALTH_RATE_HZ, 100, 13),
        )

    # ------------------------------------------------------------------ commands from outside
    @property
    def armed(self) -> bool:
        return self.commander.armed

    def arm(self, now_us: int, force: bool = False) -> CommandResult:
        """Arm through the health checks and the commander's pre-arm checks (`force`: skip them,
        MAVLink's 21196). A failing health check refuses as PX4 does: each failure's text to every
        listener (STATUSTEXT critical), then ARMING_DENIED_HEALTH as the reason."""
        if not force and not self.commander.armed:
            failures = self.assess_health(now_us).arming_failures
            if failures:
                for text in failures:
                    self._emit(StatusText(Severity.CRITICAL, text))
                return CommandResult(False, ARMING_DENIED_HEALTH)
        state = self.bus.latest("control_state")
        if state is None:  # the IMU never delivered: not even a forced arming has a state to fly on
            return CommandResult(False, ARMING_DENIED_NO_STATE)
        result = self.commander.arm(now_us, state, self.estimator.status(now_us), force)
        self._note_arming(now_us)
        return result

    def disarm(self, now_us: int, force: bool = False) -> CommandResult:
        result = self.commander.disarm(now_us, force)
        self._note_arming(now_us)
        return result

    def _note_arming(self, now_us: int) -> None:
        armed = self.commander.armed
        if armed and not self._was_armed:
            self.cascade.reset()  # integrators start empty on every arming
        if not armed and self._was_armed:  # an actuator failure is latched until disarming
            self.arm_failure_detector.reset()
            if self.cascade.fallback:
                self.cascade.clear_fallback()
        self._was_armed = armed
        self._publish_status(now_us)

    def assess_health(self, now_us: int) -> HealthReport:
        """The health checks on the drivers' data and the estimator as they are at `now_us`."""
        gps = self.bus.latest("sensor_gps")
        return assess_health(now_us, self._data_us, None if gps is None else gps.fix_type,
                             self.estimator.status(now_us), self.commander.armed,
                             bool(self.arm_failure_detector.failed))

    def inject_failure(self, unit: fault_injection.Unit | None, failure: fault_injection.Injected | None,
                       instance: int) -> fault_injection.Outcome:
        """An injected failure (MAV_CMD_INJECT_FAILURE), refused unless SYS_FAILURE_EN is set now
        (read at the request, as PX4's link reads it), whatever it asks; unit or failure None (one
        the board has no name for) is unsupported. It acts from the next sensor sample or plant step."""
        if not fault_injection.enabled(self.store.get("SYS_FAILURE_EN")):
            return fault_injection.Outcome.DISABLED
        if unit is not None and failure is not None and self.fault_injector.inject(unit, failure, instance):
            return fault_injection.Outcome.ACCEPTED
        return fault_injection.Outcome.UNSUPPORTED

    def _write_param(self, name: str, value: float) -> None:
        """A parameter the flight code sets itself: stored, re-read as any change is, persisted."""
        value = self.store.set(name, value)
        for listener in self.param_listeners:
            listener(name, value)

    def _emit(self, event: Event) -> None:
        for listener in self.event_listeners:
            listener(event)

    def cpu_load_permille(self) -> int:
        return self.load_source()

    def throttle_percent(self) -> int:
        thrust = self.cascade.attitude_setpoint.thrust_n if self.commander.armed else 0.0
        return max(0, min(100, int(round(100.0 * thrust / self.cascade.max_thrust_n))))

    # ------------------------------------------------------------------ tasks
    def _parameters(self, now_us: int) -> None:
        """Publish `parameter_update` when the store has changed since the last run."""
        generation = self.store.generation
        if generation != self._param_generation:
            self._param_generation = generation
            self.bus.publish("parameter_update", ParameterUpdate(now_us, generation))

    def _new_params(self, subscription) -> dict[str, float] | None:
        """The store's values if `subscription` has a parameter update this task has not seen, else None."""
        return None if subscription.update() is None else self.store.values()

    def _sensors_imu(self, now_us: int) -> None:
        values = self._new_params(self._params_imu_sub)
        if values is not None:  # the first driver of a frame: every sensor and injected failure
            self.sensors.set_params(values)
            self.fault_injector.set_params(values)
        truth = self._imu_reader.sample()
        self._truth = self.latest_truth = truth
        self.bus.publish("vehicle_state_groundtruth", truth.state)
        # stamped with the truth's time, so the EKF integrates over the interval the data covers
        imu = self.sensors.imu
        sample = imu.sample(truth.state, truth.specific_force_frd_mps2, truth.timestamp_us)
        self._data_us[HealthComponent.GYRO] = imu.gyro_data_us
        self._data_us[HealthComponent.ACCEL] = imu.accel_data_us
        if sample is not None:
            self.bus.publish("sensor_imu", sample)

    def _sensors_baro_mag(self, now_us: int) -> None:
        values = self._new_params(self._params_baro_sub)
        if values is not None:
            self.baro_calibration.set_params(values)
        state = self._truth.state
        raw = self.sensors.baro.sample(state, now_us)
        if raw is not None:
            self._data_us[HealthComponent.BARO] = now_us
            baro = self.baro_calibration.corrected(raw)
            self.bus.publish("sensor_baro", baro)
            gps = self._calibration_gps_sub.update()
            offset_pa = None if gps is None else self.baro_calibration.update(baro, gps, self.armed)
            if offset_pa is not None:
                self._write_param("CAL_BARO0_OFF", offset_pa)
        mag = self.sensors.mag.sample(state, now_us)
        if mag is not None:
            self._data_us[HealthComponent.MAG] = now_us
            self.bus.publish("sensor_mag", mag)

    def _sensors_gps(self, now_us: int) -> None:
        sample = self.sensors.gps.sample(self._truth.state, now_us)
        if sample is not None:
            self._data_us[HealthComponent.GPS] = now_us
            self.bus.publish("sensor_gps", sample)

    def _arm_encoders(self, now_us: int) -> None:
        sample = self.sensors.encoders.sample(self._truth.arm, now_us)
        if sample is not None:
            self._data_us[HealthComponent.ARM_ENCODERS] = now_us
            self.bus.publish("arm_state", sample)

    def _estimator(self, now_us: int) -> None:
        """The EKF always runs; with SIM_TRUTH_EST the controller is fed truth (+ noise) instead.

        A new state is published only for a new IMU sample. In free-running real time the plant may
        not have stepped since the last tick (its thread descheduled): the sample is then held, and
        loops closed on it wind up with no feedback, a command the plant then applies open loop for
        the whole lag when it catches up (a 250 ms stall at a waypoint: 0.4 rad of tilt, GPS
        rejected, a fly-away). On a held sample the loops hold their last command instead."""
        estimator = self.estimator
        values = self._new_params(self._params_estimator_sub)
        if values is not None:
            estimator.set_params(values)
            self.truth_feed.set_params(values)
        imu = self.bus.latest("sensor_imu")
        if imu is None:  # the IMU has never delivered: nothing to estimate with
            return
        estimator.update_imu(imu)
        gps = self._gps_sub.update()
        if gps is not None:
            estimator.fuse_gps(gps)
        baro = self._baro_sub.update()
        if baro is not None:
            estimator.fuse_baro(baro)
        mag = self._mag_sub.update()
        if mag is not None:
            estimator.fuse_mag(mag)
        if self._state_imu_us is not None and imu.timestamp_us <= self._state_imu_us:
            return  # a held sample: nothing new to fly on
        self._state_imu_us = imu.timestamp_us
        estimate = estimator.state(now_us)
        self.bus.publish("vehicle_state", estimate)
        feed = self.truth_feed
        self.bus.publish("control_state", feed.apply(self._truth.state) if feed.enabled else estimate)

    def _mass_properties(self, now_us: int) -> None:
        values = self._new_params(self._params_mass_sub)
        if values is not None:  # the first of the cascade's tasks in a frame
            self.cascade.set_params(values)
            self.arm_failure_detector.set_params(values)
        arm = self.bus.latest("arm_state")
        if arm is None:  # the encoders have never delivered
            return
        if self.commander.armed:
            self._detect_arm_failure(now_us, arm)
        self.bus.publish("mass_properties", self.cascade.update_mass_properties(arm))

    def _detect_arm_failure(self, now_us: int, arm) -> None:
        """The failure detector on the arm command last sent and the encoders; a failed servo
        latches conventional control (the rotors alone), told to the operator once."""
        command = self.bus.latest("actuator_command")
        if command is None:
            return
        failed = self.arm_failure_detector.update(now_us, command.arm_displacement_m, arm)
        if failed:
            plural = "s" if self.arm_failure_detector.failed == ArmFault.X | ArmFault.Y else ""
            self._emit(StatusText(Severity.CRITICAL, f"Arm servo{plural} {self.arm_failure_detector.failed.label()} "
                                                     "stuck: conventional control"))
            if not self.cascade.fallback:
                self.cascade.fall_back_to_conventional()
                self._publish_status(now_us)

    def _commander(self, now_us: int) -> None:
        status = self.estimator.status(now_us)
        self.bus.publish("estimator_status", status)
        state = self.bus.latest("vehicle_state")
        if state is not None:
            self.commander.note_estimate(now_us, state, status)
        values = self._new_params(self._params_commander_sub)
        if values is not None:
            self.commander.set_params(values)
        battery = self.bus.latest("battery")
        self.commander.note_battery(math.nan if battery is None else battery.remaining_fraction)
        self.commander.check_failsafes(now_us)
        for event in self.commander.pop_events():
            if isinstance(event, ActuatorSet):
                self.set_actuators(event.values, event.index)
            self._emit(event)
        self._note_arming(now_us)

    def _position_control(self, now_us: int) -> None:
        values = self._new_params(self._params_position_sub)
        if values is not None:
            self.land_detector.set_params(values)
        state = self._position_sub.update()
        if state is None:  # no new state since the last cycle: the last setpoint stands
            return
        commander = self.commander
        status = self.bus.latest("estimator_status")
        aided = self.horizontal_aiding.update(now_us, status is not None and status.velocity_valid)
        commander.note_horizontal_aiding(aided)
        landed = self.land_detector.update(now_us, state, commander.armed, self.cascade.attitude_setpoint.thrust_n,
                                           self._weight_n, aided)
        setpoint = commander.update(now_us, state, landed)
        if setpoint is None:  # disarmed
            return
        if self.setpoint_source is not None:
            setpoint = self.setpoint_source(now_us, state)
        if not aided and isinstance(setpoint, TrajectorySetpoint):  # no horizontal velocity to fly on: level
            setpoint = level_horizontally(setpoint, state)
        if isinstance(setpoint, AttitudeSetpoint):  # an attitude target: the position loop stands aside
            self.bus.publish("attitude_setpoint", self.cascade.fly_attitude(setpoint))
            return
        self.bus.publish("trajectory_setpoint", setpoint)
        self.bus.publish("attitude_setpoint", self.cascade.update_position(setpoint, state, 1.0 / POSITION_RATE_HZ))

    def _attitude_control(self, now_us: int) -> None:
        state = self._attitude_sub.update()
        if state is not None and self.commander.armed:
            self.cascade.update_attitude(state, 1.0 / ATTITUDE_RATE_HZ)

    def _arm_control(self, now_us: int) -> None:
        state = self._arm_sub.update()
        if state is not None and self.commander.armed:
            self.cascade.update_arms(state, 1.0 / ARM_RATE_HZ)

    def _actuator_output(self, now_us: int) -> None:
        values = self._new_params(self._params_output_sub)
        if values is not None:  # the output driver, and the plant's actuator faults behind the HAL
            self.outputs.set_params(values)
            self.hal.set_faults(values)
        # SAFETY: disarmed means rotors stopped and arms centred, whatever the controller last said
        command = self.cascade.command if self.commander.armed else ActuatorCommand(now_us, (0.0,) * 4, (0.0, 0.0),
                                                                          (0.0, 0.0, 0.0))
        self.bus.publish("actuator_command", command)
        self.hal.write_actuators(self.outputs.drive(command))  # only what an output carries reaches an actuator

    def set_actuators(self, values: tuple[float, ...], index: int) -> None:
        """MAV_CMD_DO_SET_ACTUATOR (command or mission item): the values of actuator set `index`
        (-1..1, NaN unchanged) to the outputs of the "actuator set" functions; PX4 has set 0 only,
        another index changes nothing."""
        if index == 0:
            self.outputs.set_actuators(values)

    def output_pulse_widths_us(self) -> tuple[float, ...] | None:
        """Each output's pulse width [us] now (None before the first output cycle)."""
        command = self.bus.latest("actuator_command")
        if command is None:
            return None
        return self.outputs.pulse_widths_us(command, self.commander.armed, self.fault_injector.motors_off)

    def _battery(self, now_us: int) -> None:
        values = self._new_params(self._params_battery_sub)
        if values is not None:
            self.battery.set_params(values)
        truth = self._truth
        self.bus.publish("battery", self.battery.update(truth.rotor_speed_radps, 1.0 / BATTERY_RATE_HZ, now_us))

    def _health(self, now_us: int) -> None:
        self.bus.publish("health_report", self.assess_health(now_us))

    def _publish_status(self, now_us: int) -> None:
        self.bus.publish("vehicle_status", VehicleStatus(now_us, self.commander.armed, self.cascade.attitude.mode,
                                                         self.truth_feed.enabled))

