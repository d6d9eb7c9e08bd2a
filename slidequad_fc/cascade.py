"""The paper's cascade, one method per loop rate: mass properties, position, attitude, arms.

The runtime calls each method from its own scheduled task; all state between the loops is a typed
message held here (the latest of each), so the loops can run at different rates.
"""

from __future__ import annotations

from slidequad_fc.airframe import Airframe, QuadraticMassModel
from slidequad_fc.attitude_control import AttitudeControl, AttitudeGains
from slidequad_fc.backends import load_kernel
from slidequad_fc.messages import (ActuatorCommand, ArmState, AttitudeSetpoint, ControlMode, MassProperties,
                                   TrajectorySetpoint, VehicleState)
from slidequad_fc.mixer import ActuatorLimits, Mixer
from slidequad_fc.params import ParamDef
from slidequad_fc.position_control import PositionControl, PositionGains

PARAMS = (
    ParamDef("CA_KF", 2.2e-4, 1e-6, 1e-2, "N/(rad/s)^2", "Thrust coefficient the allocation assumes"),
    ParamDef("CA_KM", 5.4e-6, 1e-8, 1e-3, "N m/(rad/s)^2", "Drag-torque coefficient the allocation assumes"),
    ParamDef("CA_W_MIN", 20.0, 0.0, 200.0, "rad/s", "Lowest rotor speed commanded in flight"),
    ParamDef("CA_W_MAX", 264.0, 50.0, 2000.0, "rad/s", "Highest rotor speed commanded"),
    ParamDef("CA_ARM_STROKE", 0.06, 0.0, 0.2, "m", "Arm travel the allocation may use"),
)



class Cascade:
    """Position -> attitude -> mixer and arm allocation, driven by the live mass properties.

    `backend`: "python" runs the loop objects (`position`, `attitude`, `mixer`, the mass model),
    the reference; "numba" runs the same arithmetic compiled (`slidequad_fc.cascade_kernel`, the
    same results to the last bit, several times cheaper; an error if numba is missing); "auto" is
    numba when installed. With numba the loop objects still hold the gains, limits and the mode
    (`attitude.mode`), but the integrators run in the kernel's buffer.
    `attitude_setpoint`, `command` and `mass` are the latest outputs (read-only).

    `fall_back_to_conventional` (a failed arm servo) flies on the rotors alone whatever
    SQ_CTRL_MODE says, until `clear_fallback` (on disarming); the mass properties still come from
    the measured arm positions, so a stuck arm's CoG offset is in the inertia and lever arms.
    """

    def __init__(self, params: dict[str, float], airframe: Airframe, backend: str = "auto"):
        self.airframe = airframe
        self._mass_model = QuadraticMassModel(airframe)  # exact, and fast enough for 125 Hz
        self._mass_kg = self._mass_model.mass_kg
        self._arm_mass_fraction = self._mass_model.arm_mass_fraction
        self.position = PositionControl(PositionGains.from_params(params), params["CA_KF"])
        self._requested_mode = ControlMode(int(params["SQ_CTRL_MODE"]))
        self.fallback = False  # conventional control forced by a failed arm servo
        self.attitude = AttitudeControl(AttitudeGains.from_params(params), self._requested_mode)
        self.mixer = _mixer(params, airframe)
        self._mass = airframe.mass_properties(0.0, 0.0)
        self._attitude_setpoint = AttitudeSetpoint(0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._command = ActuatorCommand(0, (0.0,) * 4, (0.0, 0.0), (0.0, 0.0, 0.0))
        self._kernel = kernel = load_kernel("Cascade", backend, "slidequad_fc.cascade_kernel")
        self._buf = None
        if kernel is not None:
            self._buf = kernel.new_buffer()
            self._buf[kernel.INERTIA:kernel.INERTIA + 6] = self._mass.inertia_kg_m2
            self._load_buffer()
            # compiled (or loaded from numba's cache) now, not in the first control cycle
            self._k_mass, self._k_position, self._k_attitude, self._k_arms = kernel.entry_points()

    @property
    def backend(self) -> str:
        """The arithmetic actually in use: "python" or "numba"."""
        return "python" if self._buf is None else "numba"

    @property
    def attitude_setpoint(self) -> AttitudeSetpoint:
        return self._attitude_setpoint

    @property
    def command(self) -> ActuatorCommand:
        return self._command

    @property
    def mass(self) -> MassProperties:
        return self._mass

    @property
    def max_thrust_n(self) -> float:
        """The collective thrust of every rotor at the highest speed commanded (CA_KF, CA_W_MAX)."""
        return 4.0 * self.mixer.kf * self.mixer.limits.rotor_speed_max_radps ** 2

    def set_params(self, params: dict[str, float]) -> None:
        """Re-read gains, allocation constants and limits, and the control mode (in flight)."""
        self.position.kf = params["CA_KF"]
        self.mixer = _mixer(params, self.airframe)
        self.position.set_gains(PositionGains.from_params(params))
        self.attitude.set_gains(AttitudeGains.from_params(params))
        self._requested_mode = ControlMode(int(params["SQ_CTRL_MODE"]))
        self._apply_mode()

    def fall_back_to_conventional(self) -> None:
        """Rotors only from now on (an arm servo failed), whatever SQ_CTRL_MODE asks."""
        self.fallback = True
        self._apply_mode()

    def clear_fallback(self) -> None:
        """Back to the mode SQ_CTRL_MODE asks (on disarming)."""
        self.fallback = False
        self._apply_mode()

    def _apply_mode(self) -> None:
        """The mode in force (conventional under a fallback) to the loops, and with the gains and
        limits to the kernel's buffer; a channel that comes on starts with an empty integrator."""
        mode_before = self.attitude.mode
        self.attitude.set_mode(ControlMode.CONVENTIONAL if self.fallback else self._requested_mode)
        if self._buf is not None:
            self._load_buffer()  # the mode, and whether the mixer balances the arms' offset
            if self.attitude.mode != mode_before:  # as AttitudeControl.set_mode does to its PIDs
                k = self._kernel
                k.reset_integrals(self._buf, (k.ROLL, k.PITCH, k.ARM_ROLL, k.ARM_PITCH))

    def reset(self) -> None:
        """Empty every integrator (on arming, or while resting on the ground)."""
        self.position.reset()
        self.attitude.reset()
        if self._buf is not None:
            self._kernel.reset_integrals(self._buf)

    def _load_buffer(self) -> None:
        self._kernel.load(self._buf, self.position, self.attitude, self.mixer, self._mass_model, self.fallback)

    def update_mass_properties(self, arm: ArmState) -> MassProperties:
        """The paper's parameter-estimation module: CoG and J from the measured arm positions."""
        if self._buf is None:
            dx, dy = arm.displacement_m
            mass = self._mass_model.mass_properties(dx, dy, arm.timestamp_us)
        else:
            cog, inertia, lever_arms = self._k_mass(self._buf, arm.displacement_m)
            mass = MassProperties(arm.timestamp_us, self._mass_kg, cog, inertia, lever_arms, self._arm_mass_fraction)
        self._mass = mass
        return mass

    def update_position(self, setpoint: TrajectorySetpoint, state: VehicleState, dt_s: float) -> AttitudeSetpoint:
        if self._buf is None:
            sp = self.position.update(setpoint, state, self._mass.mass_kg, dt_s)
        else:
            yaw = setpoint.yaw_rad
            roll, pitch, thrust, hover_speed = self._k_position(
                self._buf, setpoint.position_ned_m, state.position_ned_m, setpoint.velocity_ned_mps,
                state.velocity_ned_mps, setpoint.acceleration_ned_mps2, yaw, self._mass.mass_kg, dt_s)
            sp = AttitudeSetpoint(state.timestamp_us, roll, pitch, yaw, thrust, hover_speed)
        self._attitude_setpoint = sp
        return sp

    def fly_attitude(self, setpoint: AttitudeSetpoint) -> AttitudeSetpoint:
        """Take an attitude setpoint from outside the position loop (an attitude target, a pilot's
        stabilized sticks): the attitude and arm loops fly it from their next cycle, and the
        position loop's integrators empty, so position control starts afresh when it comes back."""
        self.position.reset()
        if self._buf is not None:
            k, buf = self._kernel, self._buf
            k.reset_integrals(buf, (k.POS_N, k.POS_E, k.POS_D))
            sp = k.SETPOINT
            buf[sp], buf[sp + 1], buf[sp + 2], buf[sp + 3] = (setpoint.roll_rad, setpoint.pitch_rad, setpoint.yaw_rad,
                                                              setpoint.hover_speed_radps)
        self._attitude_setpoint = setpoint
        return setpoint

    def update_attitude(self, state: VehicleState, dt_s: float) -> ActuatorCommand:
        """Rotor loop and mixer; the arm command is the latest from `update_arms`."""
        if self._buf is None:
            sp, attitude = self._attitude_setpoint, self.attitude
            alpha = attitude.update_rotor(sp, state.roll_rad, state.pitch_rad, state.yaw_rad,
                                          state.rate_frd_radps, dt_s)
            speeds, deltas = self.mixer.rotor_speeds(sp.hover_speed_radps, alpha, self._mass,
                                                     attitude.rotors_steer_roll_pitch, self.fallback)
        else:
            speeds, deltas = self._k_attitude(self._buf, state.roll_rad, state.pitch_rad, state.yaw_rad,
                                              state.rate_frd_radps, dt_s)
        self._command = command = ActuatorCommand(state.timestamp_us, speeds, self._command.arm_displacement_m,
                                                  deltas)
        return command

    def update_arms(self, state: VehicleState, dt_s: float) -> ActuatorCommand:
        """Arm loop: roll/pitch error -> arm displacement commands through the arm authority."""
        c = self._command
        if self._buf is None:
            mixer, mass, speeds = self.mixer, self._mass, c.rotor_speed_radps
            alpha_roll, alpha_pitch = self.attitude.update_arm(self._attitude_setpoint, state.roll_rad, state.pitch_rad,
                                                               state.rate_frd_radps,
                                                               mixer.arm_acc_limits(mass, speeds), dt_s)
            arms = mixer.arm_displacements(alpha_roll, alpha_pitch, mass, speeds)
        else:
            arms = self._k_arms(self._buf, state.roll_rad, state.pitch_rad, state.rate_frd_radps, dt_s)
            if arms is None:  # the arm command `command` holds, to the last bit: that is the new command
                return c
        self._command = command = ActuatorCommand(c.timestamp_us, c.rotor_speed_radps, arms, c.rotor_delta_radps)
        return command


def _mixer(params: dict[str, float], airframe: Airframe) -> Mixer:
    return Mixer(params["CA_KF"], params["CA_KM"], _arm_length_m(airframe),
                 ActuatorLimits(params["CA_W_MIN"], params["CA_W_MAX"], params["CA_ARM_STROKE"]))


def _arm_length_m(airframe: Airframe) -> float:
    """Half the spacing of a rotor pair (the paper's l)."""
    p1, _, p3, _ = airframe.rotor_points_m
    return 0.5 * (p1[0] - p3[0])
