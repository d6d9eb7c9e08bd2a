"""The truth model: 6-DOF rigid body with two sliding arms, four rotors and two arm servos.

Frames are those of `slidequad_fc.frames` (NED world, FRD body). The translational state is the
position and velocity of the vehicle's centre of mass, so an arm sliding inside the frame does not
move it (paper eqs. 1-2) but does move the body reference point O (the frame centre) the other way.

Rotational dynamics about the CoG (paper eq. 3, corrected as docs/paper_errata.md E3-E6 say):
    J w' = tau - w x (J w)                                    (moving_mass_terms = False, the paper)
    J w' = tau - w x (J w + h) - J' w - h'                    (moving_mass_terms = True)
where tau = sum rho_i x (0, 0, -F_i) + yaw reaction, rho_i is rotor i's thrust point relative to the
*current* CoG, J is the full tensor about the CoG, and h = sum m_k rho_k x rho_k' is the angular
momentum of the sliding masses relative to the body. With the moving-mass terms on, the total
angular momentum J w + h is conserved in torque-free motion even while the arms move.

Rotors: F_i = k_f w_i^2, yaw reaction (-1)^i k_m w_i^2 (rotors 1, 3 spin clockwise seen from
above, 2 and 4 counter-clockwise), first-order speed lag clamped to [w_min, w_max].
Servos: G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2) with a slew-rate limit and a hard stroke.
Ground: a flat plane at NED down = 0 under O; contact is inelastic, and while thrust is below the
weight the vehicle rests level (no sinking, no bouncing).

Actuator faults (`set_faults`, from SIM_ARM_STUCK, SIM_MOT_FAIL, SIM_MOT_LOSS; changeable between
steps, so PARAM_SET injects and clears them in flight; docs/actuator_faults.md):
- a stuck arm servo freezes where the arm is when the fault is set: its rate is zeroed and its
  acceleration held at zero, whatever it is commanded (a jammed lead screw). The sliding mass
  stops at once; with the moving-mass terms on, that stop is an impulse the model does not apply.
- a rotor losing a fraction f (a damaged propeller, ArduPilot SITL's SIM_ENGINE_MUL = 1 - f):
  F_i = (1 - f) k_f w_i^2 and its drag torque (1 - f) k_m w_i^2; the motor still turns at the
  commanded speed. With no fault every gain is exactly 1.0, so a healthy flight is bit for bit
  the flight without fault code.
- a stopped motor (`set_motors_off`, an injected failure: PX4's "motor off"): its ESC ignores the
  command and the rotor spins down with the motor's lag to standstill. An injected stuck servo
  (`set_arms_stuck`) is the SIM_ARM_STUCK fault from a second source: stuck if either says so.

Integration is fixed-step RK4 on 17 scalar states (`STATE_SIZE`), written as plain float code: this
runs at 1 kHz and small numpy arrays cost ten times more here than float arithmetic.
That code is the reference. `PlantConfig.backend` may instead select `firmware_sim.sim.plant_kernel`,
the same steps, ground and outputs compiled with numba, many times faster; "auto", the default,
uses it whenever numba is installed. With the kernel the state lives in its buffer: `advance(n)`
is one call whatever n, and `state`, `rotors` and `contact_dv_total_ned` become Python lists only
when read (see `Plant.state`).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from functools import partial

from slidequad_fc.airframe import Airframe, Carrier, QuadraticMassModel
from slidequad_fc.backends import BACKENDS, load_kernel
from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, quat_from_euler, rotate_body_to_ned
from slidequad_fc.messages import ArmState, VehicleState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    # the physical vehicle, built once at start (PlantConfig.from_params)
    ParamDef("SIM_KF", 2.2e-4, 1e-6, 1e-2, "N/(rad/s)^2", "Rotor thrust coefficient: F = k_f w^2",
             reboot_required=True),
    ParamDef("SIM_KM", 5.4e-6, 1e-8, 1e-3, "N m/(rad/s)^2", "Rotor drag-torque coefficient: M = k_m w^2",
             reboot_required=True),
    ParamDef("SIM_MOT_TAU", 0.03, 0.001, 0.5, "s", "Motor speed first-order time constant", reboot_required=True),
    ParamDef("SIM_MOT_WMIN", 0.0, 0.0, 200.0, "rad/s", "Lowest rotor speed the ESC holds", reboot_required=True),
    ParamDef("SIM_MOT_WMAX", 264.0, 50.0, 2000.0, "rad/s", "Highest rotor speed (about 2 w_h)", reboot_required=True),
    ParamDef("SIM_ARM_WN", 15.0, 1.0, 200.0, "rad/s", "Arm servo natural frequency", reboot_required=True),
    ParamDef("SIM_ARM_ZETA", 0.7, 0.05, 2.0, "", "Arm servo damping ratio", reboot_required=True),
    ParamDef("SIM_ARM_STROKE", 0.06, 0.0, 0.2, "m", "Arm travel either side of centre (prop clearance)",
             reboot_required=True),
    ParamDef("SIM_ARM_VMAX", 0.5, 0.01, 5.0, "m/s", "Arm servo slew-rate limit", reboot_required=True),
    ParamDef("SIM_MOVING_MASS", 0, 0, 1, "bool", "1: add -J'w and the sliding-mass momentum terms",
             kind=ParamKind.INT32, reboot_required=True),
    # the actuator faults, applied live behind the HAL (Hal.set_faults)
    ParamDef("SIM_ARM_STUCK", 0, 0, 3, "enum", "Arm servo stuck where it is: 0 none, 1 arm X, 2 arm Y, 3 both",
             kind=ParamKind.INT32),
    ParamDef("SIM_MOT_FAIL", 0, 0, 4, "enum", "Rotor that loses thrust: 0 none, 1-4", kind=ParamKind.INT32),
    ParamDef("SIM_MOT_LOSS", 0.0, 0.0, 1.0, "", "Fraction of that rotor's thrust and drag torque lost"),
)

ARM_STUCK_X, ARM_STUCK_Y = 1, 2  # SIM_ARM_STUCK bits

STATE_SIZE = 17


def _packer(buf, index: int, count: int):
    """f(*values) writing `count` floats into buf[index:index + count]: a struct pack, several times
    cheaper than assigning a list to a numpy slice."""
    return partial(struct.Struct(f"{count}d").pack_into, buf, 8 * index)


@dataclass(frozen=True)
class PlantConfig:
    """Physical constants of the truth model (the SIM_ parameters plus the airframe)."""

    airframe: Airframe = field(default_factory=Airframe.from_geometry)
    kf: float = 2.2e-4
    km: float = 5.4e-6
    motor_tau_s: float = 0.03
    rotor_speed_min_radps: float = 0.0
    rotor_speed_max_radps: float = 264.0
    servo_wn_radps: float = 15.0
    servo_zeta: float = 0.7
    arm_stroke_m: float = 0.06
    arm_rate_max_mps: float = 0.5
    moving_mass_terms: bool = False
    ground_enabled: bool = True
    gravity_mps2: float = GRAVITY_MPS2
    step_us: int = 1000
    # integrator of `Plant.advance`: "python" (the reference code below), "numba" (the compiled copy
    # in firmware_sim.sim.plant_kernel; an error if numba is missing) or "auto" (numba when installed)
    backend: str = "auto"

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"PlantConfig.backend must be one of {BACKENDS}, not {self.backend!r}")

    @classmethod
    def from_params(cls, values: dict[str, float], **kwargs) -> "PlantConfig":
        return cls(kf=values["SIM_KF"], km=values["SIM_KM"], motor_tau_s=values["SIM_MOT_TAU"],
                   rotor_speed_min_radps=values["SIM_MOT_WMIN"], rotor_speed_max_radps=values["SIM_MOT_WMAX"],
                   servo_wn_radps=values["SIM_ARM_WN"], servo_zeta=values["SIM_ARM_ZETA"],
                   arm_stroke_m=values["SIM_ARM_STROKE"], arm_rate_max_mps=values["SIM_ARM_VMAX"],
                   moving_mass_terms=values["SIM_MOVING_MASS"] >= 0.5, **kwargs)


class Plant:
    """Integrates the vehicle with fixed-step RK4; `step()` advances `config.step_us`, `advance(n)`
    n of them.

    State layout (floats): p_ned(3) v_ned(3) of the CoG, q(4) body->NED, w_frd(3), arm X displacement
    and rate, arm Y displacement and rate. Rotor speeds are kept apart in `rotors`: their first-order
    lag has an exact solution over a step, used at the RK4 stage times.
    """

    def __init__(self, config: PlantConfig | None = None):
        self.config = config = config or PlantConfig()
        model = QuadraticMassModel(config.airframe)
        self.mass_model = model
        self._mass = model.mass_kg
        self._inv_mass = 1.0 / model.mass_kg
        self._arm_mass = model.arm_mass_kg
        self._cog = [model.coefficients[n] for n in ("cog_x", "cog_y", "cog_z")]
        self._cog_affine = tuple(c[:3] for c in self._cog)  # (c_1, c_dx, c_dy) of cog_x, cog_y, cog_z
        self._j = [model.coefficients[n] for n in ("j_xx", "j_yy", "j_zz", "j_xy", "j_xz", "j_yz")]
        self._rotor_points = config.airframe.rotor_points_m
        self._group_mean = [self._group_mean_position(config.airframe, c) for c in (Carrier.ARM_X, Carrier.ARM_Y)]
        self._step_s = config.step_us * 1e-6
        self._motor_decay = (math.exp(-0.5 * self._step_s / config.motor_tau_s),
                             math.exp(-self._step_s / config.motor_tau_s))
        self._arm_cmd_cell = [0.0, 0.0]  # read by the derivative closure
        # actuator faults (`set_faults`): which arm servos are stuck, each rotor's thrust/drag gain
        self._arm_stuck = (False, False)
        self._param_arm_stuck = self._injected_arm_stuck = (False, False)  # the two sources of _arm_stuck
        self._rotor_gain = (1.0, 1.0, 1.0, 1.0)
        self._motors_off = (False, False, False, False)
        self._motor_off_any = False
        self._derivative = self._make_derivative()
        self._kernel = kernel = load_kernel("PlantConfig", config.backend, "firmware_sim.sim.plant_kernel")
        if kernel is not None:
            self._k_buf = kernel.make_buffer(
                config.kf, config.km, config.gravity_mps2, self._mass, self._inv_mass, config.servo_wn_radps,
                config.servo_zeta, config.arm_rate_max_mps, config.arm_stroke_m, self._step_s,
                self._motor_decay, config.moving_mass_terms, self._arm_mass, self._group_mean,
                self._rotor_points, self._cog, self._j, config.ground_enabled)
            # views of the buffer read back as lists, and packers writing lists into it (fast)
            self._k_state = self._k_buf[kernel.IO_STATE:kernel.IO_STATE + STATE_SIZE]
            self._k_rotors = self._k_buf[kernel.IO_ROTORS:kernel.IO_ROTORS + 4]
            self._k_contact_dv = self._k_buf[kernel.IO_CONTACT_DV:kernel.IO_CONTACT_DV + 3]
            self._k_pack_state = _packer(self._k_buf, kernel.IO_STATE, STATE_SIZE)
            self._k_pack_rotors = _packer(self._k_buf, kernel.IO_ROTORS, 4)
            self._k_pack_command = _packer(self._k_buf, kernel.IO_ROTOR_CMD, 6)  # the rotors', then the arms'
            self._k_pack_contact_dv = _packer(self._k_buf, kernel.IO_CONTACT_DV, 3)
            self._k_advance = kernel.advance
            self._k_outputs = kernel.outputs
            kernel.warm_up()  # compile or load the cached kernel now, not inside the first step
        self.time_us = 0
        # the Python lists behind `state`, `rotors`, `contact_dv_total_ned`; with the kernel, None
        # while its buffer holds the newest values (see `state`)
        self._state = [0.0] * STATE_SIZE
        self._state[6] = 1.0
        self._rotors = [0.0, 0.0, 0.0, 0.0]
        # every velocity change the ground has imposed, summed since boot [m/s, NED]: contact is an
        # instantaneous inelastic stop that no single instant shows, but an accelerometer integrating
        # over its sample interval does see it (imu_truth.ImuReader turns it into specific force)
        self._contact_dv = [0.0, 0.0, 0.0]
        self._rotor_cmd = self._rotor_cmd_asked = (0.0, 0.0, 0.0, 0.0)  # applied; as commanded
        self.on_ground = config.ground_enabled
        self._settle_on_ground()

    @staticmethod
    def _group_mean_position(airframe: Airframe, carrier: Carrier) -> tuple[float, float, float]:
        parts = [c for c in airframe.components if c.carrier is carrier]
        mass = sum(c.mass_kg for c in parts)
        return tuple(sum(c.mass_kg * c.position_m[k] for c in parts) / mass for k in range(3))

    # ------------------------------------------------------------------ inputs and state
    @property
    def state(self) -> list[float]:
        """The 17 states as a list, which may be edited in place or replaced between steps.

        With the kernel the buffer holds the state after a step, and this list is made on the first
        read; once read (or assigned) it is the newest copy, written back when the kernel next
        runs. The same goes for `rotors` and `contact_dv_total_ned`."""
        if self._state is None:
            self._state = self._k_state.tolist()
        return self._state

    @state.setter
    def state(self, value) -> None:
        self._state = value

    @property
    def rotors(self) -> list[float]:
        """The four rotor speeds [rad/s] (see `state`)."""
        if self._rotors is None:
            self._rotors = self._k_rotors.tolist()
        return self._rotors

    @rotors.setter
    def rotors(self, value) -> None:
        self._rotors = value

    @property
    def contact_dv_total_ned(self) -> list[float]:
        """Every velocity change the ground has imposed, summed since boot [m/s, NED] (see `state`)."""
        if self._contact_dv is None:
            self._contact_dv = self._k_contact_dv.tolist()
        return self._contact_dv

    def _sync_kernel(self) -> None:
        """Write the lists Python holds, the newest copy, into the kernel's buffer."""
        if self._state is not None:
            self._k_pack_state(*self._state)
        if self._rotors is not None:
            self._k_pack_rotors(*self._rotors)
        if self._contact_dv is not None:
            self._k_pack_contact_dv(*self._contact_dv)

    def set_faults(self, values: dict[str, float]) -> None:
        """Inject or clear the actuator faults the SIM_ARM_STUCK, SIM_MOT_FAIL and SIM_MOT_LOSS values
        say (between steps). A servo that becomes stuck stops where its arm is now."""
        stuck_bits = int(values["SIM_ARM_STUCK"])
        self._param_arm_stuck = (bool(stuck_bits & ARM_STUCK_X), bool(stuck_bits & ARM_STUCK_Y))
        rotor, loss = int(values["SIM_MOT_FAIL"]), values["SIM_MOT_LOSS"]
        self._apply_faults(tuple(1.0 - loss if rotor == i else 1.0 for i in (1, 2, 3, 4)))

    def set_arms_stuck(self, stuck: tuple[bool, bool]) -> None:
        """Stick (True) or release each arm servo by an injected failure, between steps; a servo
        stuck by SIM_ARM_STUCK stays stuck whatever this says (the two are separate states)."""
        self._injected_arm_stuck = (bool(stuck[0]), bool(stuck[1]))
        self._apply_faults(self._rotor_gain)

    def _apply_faults(self, gains) -> None:
        """The servos stuck by the parameter or an injection, and the rotor gains, into the model."""
        stuck = tuple(a or b for a, b in zip(self._param_arm_stuck, self._injected_arm_stuck))
        if stuck == self._arm_stuck and gains == self._rotor_gain:
            return
        s = self.state  # the newest copy, written back to the kernel's buffer on its next step
        for rate_index, now_stuck, was_stuck in zip((14, 16), stuck, self._arm_stuck):
            if now_stuck and not was_stuck:
                s[rate_index] = 0.0
        self._arm_stuck, self._rotor_gain = stuck, gains
        self._derivative = self._make_derivative()
        if self._kernel is not None:
            kernel = self._kernel
            self._k_buf[kernel.P_ARM_STUCK:kernel.P_ARM_STUCK + 2] = [1.0 if v else 0.0 for v in stuck]
            self._k_buf[kernel.P_ROTOR_GAIN:kernel.P_ROTOR_GAIN + 4] = gains

    def set_motors_off(self, off: tuple[bool, bool, bool, bool]) -> None:
        """Stop (True) or release each motor, between steps: a stopped one is commanded to standstill
        from now on, whatever the actuator command says."""
        self._motors_off = tuple(bool(v) for v in off)
        self._motor_off_any = any(self._motors_off)
        self._latch_rotor_command(self._rotor_cmd_asked)

    @property
    def motors_off(self) -> tuple[bool, bool, bool, bool]:
        return self._motors_off

    @property
    def faults(self) -> tuple[tuple[bool, bool], tuple[float, float, float, float]]:
        """(arm X stuck, arm Y stuck), and each rotor's thrust and drag gain (1.0 healthy)."""
        return self._arm_stuck, self._rotor_gain

    def set_actuators(self, rotor_speed_radps, arm_displacement_m) -> None:
        """Latch the commands applied over the following steps (clamped to what the hardware does)."""
        lo, hi = self.config.rotor_speed_min_radps, self.config.rotor_speed_max_radps
        w1, w2, w3, w4 = rotor_speed_radps
        rotor_cmd = (lo if w1 < lo else hi if w1 > hi else w1,
                     lo if w2 < lo else hi if w2 > hi else w2,
                     lo if w3 < lo else hi if w3 > hi else w3,
                     lo if w4 < lo else hi if w4 > hi else w4)
        stroke = self.config.arm_stroke_m
        dx, dy = arm_displacement_m
        arm_cmd = self._arm_cmd_cell
        arm_cmd[0] = -stroke if dx < -stroke else stroke if dx > stroke else dx
        arm_cmd[1] = -stroke if dy < -stroke else stroke if dy > stroke else dy
        self._latch_rotor_command(rotor_cmd)

    def _latch_rotor_command(self, rotor_cmd) -> None:
        """The clamped rotor command, with any stopped motor's at standstill, for the next steps."""
        self._rotor_cmd_asked = rotor_cmd
        if self._motor_off_any:
            rotor_cmd = tuple(0.0 if off else w for w, off in zip(rotor_cmd, self._motors_off))
        self._rotor_cmd = rotor_cmd
        if self._kernel is not None:
            self._k_pack_command(*rotor_cmd, *self._arm_cmd_cell)

    def reset(self, position_ned_m=(0.0, 0.0, 0.0), roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0,
              velocity_ned_mps=(0.0, 0.0, 0.0), rate_frd_radps=(0.0, 0.0, 0.0), rotor_speed_radps=None,
              arm_displacement_m=(0.0, 0.0)) -> None:
        """Place the body reference point O at `position_ned_m` with the given attitude and arms."""
        q = quat_from_euler(roll_rad, pitch_rad, yaw_rad)
        s = [0.0] * STATE_SIZE
        s[3:6] = velocity_ned_mps
        s[6:10] = q
        s[10:13] = rate_frd_radps
        s[13], s[15] = arm_displacement_m
        self.state = s
        cog_ned = self._cog_offset_ned(s)
        s[0:3] = [position_ned_m[k] + cog_ned[k] for k in range(3)]
        # the CoG moves with O plus R (w x c): the given velocity is that of O
        cog = [co[0] + co[1] * s[13] + co[2] * s[15] for co in self._cog]
        wx, wy, wz = rate_frd_radps
        swirl = rotate_body_to_ned(*q, wy * cog[2] - wz * cog[1], wz * cog[0] - wx * cog[2], wx * cog[1] - wy * cog[0])
        s[3:6] = [velocity_ned_mps[k] + swirl[k] for k in range(3)]
        rotors = rotor_speed_radps if rotor_speed_radps is not None else (0.0,) * 4
        self.set_actuators(rotors, arm_displacement_m)
        self.rotors = list(self._rotor_cmd)
        self.on_ground = False
        if self.config.ground_enabled:
            self._ground_contact()

    def hover_speed_radps(self) -> float:
        return math.sqrt(self._mass * self.config.gravity_mps2 / (4.0 * self.config.kf))

    # ------------------------------------------------------------------ dynamics
    def _make_derivative(self):
        """Build the right-hand side as a closure over local constants (the hot path).

        It takes the 17 rigid-body and servo states (rotor speeds are integrated exactly outside
        RK4) and the four rotor speeds at the stage time, and returns the 17 derivatives.
        """
        cfg = self.config
        kf, km, g = cfg.kf, cfg.km, cfg.gravity_mps2
        inv_mass = self._inv_mass
        (cx0, cxx, cxy), (cy0, cyx, cyy), (cz0, czx, czy) = (c[:3] for c in self._cog)
        jc = self._j
        (p1, p2, p3, p4) = self._rotor_points
        p1x, p1y, p2x, p2y, p3x, p3y, p4x, p4y = p1[0], p1[1], p2[0], p2[1], p3[0], p3[1], p4[0], p4[1]
        wn2, two_zeta_wn = cfg.servo_wn_radps ** 2, 2.0 * cfg.servo_zeta * cfg.servo_wn_radps
        vmax = cfg.arm_rate_max_mps
        moving_mass = cfg.moving_mass_terms
        mxa, mya = self._arm_mass
        gx, gy = self._group_mean
        arm_cmd = self._arm_cmd_cell
        stuck_x, stuck_y = self._arm_stuck
        g1, g2, g3, g4 = self._rotor_gain
        kf1, kf2, kf3, kf4 = kf * g1, kf * g2, kf * g3, kf * g4

        def derivative(s, r1, r2, r3, r4):
            (_pn, _pe, _pd, vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, ax, avx, ay, avy) = s
            f1, f2, f3, f4 = kf1 * r1 * r1, kf2 * r2 * r2, kf3 * r3 * r3, kf4 * r4 * r4
            cx = cx0 + cxx * ax + cxy * ay
            cy = cy0 + cyx * ax + cyy * ay
            cz = cz0 + czx * ax + czy * ay
            thrust = f1 + f2 + f3 + f4
            # tau = sum rho_i x (0, 0, -F_i) = (-rho_y F, rho_x F, 0), rho = r_i(dX, dY) - CoG
            bx = cy * thrust - (p1y * f1 + p2y * f2 + p3y * f3 + p4y * f4) - ay * (f2 + f4)
            by = (p1x * f1 + p2x * f2 + p3x * f3 + p4x * f4) + ax * (f1 + f3) - cx * thrust
            bz = km * (-g1 * r1 * r1 + g2 * r2 * r2 - g3 * r3 * r3 + g4 * r4 * r4)
            axx, ayy, axy = ax * ax, ay * ay, ax * ay
            c = jc[0]
            jxx = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            c = jc[1]
            jyy = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            c = jc[2]
            jzz = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            c = jc[3]
            jxy = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            c = jc[4]
            jxz = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            c = jc[5]
            jyz = c[0] + c[1] * ax + c[2] * ay + c[3] * axx + c[4] * ayy + c[5] * axy
            hx = jxx * wx + jxy * wy + jxz * wz
            hy = jxy * wx + jyy * wy + jyz * wz
            hz = jxz * wx + jyz * wy + jzz * wz

            aax = wn2 * (arm_cmd[0] - ax) - two_zeta_wn * avx
            aay = wn2 * (arm_cmd[1] - ay) - two_zeta_wn * avy
            if (avx >= vmax and aax > 0.0) or (avx <= -vmax and aax < 0.0):
                aax = 0.0
            if (avy >= vmax and aay > 0.0) or (avy <= -vmax and aay < 0.0):
                aay = 0.0
            if stuck_x:  # its rate was zeroed when it stuck: the arm stays where it is
                aax = 0.0
            if stuck_y:
                aay = 0.0

            if moving_mass:
                # J' w, from the analytic derivative of the quadratic model
                dj = [(c[1] + 2.0 * c[3] * ax + c[5] * ay) * avx + (c[2] + 2.0 * c[4] * ay + c[5] * ax) * avy
                      for c in jc]
                bx -= dj[0] * wx + dj[3] * wy + dj[4] * wz
                by -= dj[3] * wx + dj[1] * wy + dj[5] * wz
                bz -= dj[4] * wx + dj[5] * wy + dj[2] * wz
                # sliding-mass momentum h = m_X rho_X x (vx, 0, 0) + m_Y rho_Y x (0, vy, 0), and h'
                rxy, rxz = gx[1] - cy, gx[2] - cz
                ryx, ryz = gy[0] - cx, gy[2] - cz
                hx -= mya * ryz * avy
                hy += mxa * rxz * avx
                hz += mya * ryx * avy - mxa * rxy * avx
                bx += mya * ryz * aay
                by -= mxa * rxz * aax
                bz -= mya * ryx * aay - mxa * rxy * aax
            # gyroscopic term w x H
            bx -= wy * hz - wz * hy
            by -= wz * hx - wx * hz
            bz -= wx * hy - wy * hx
            # J w' = b, solved with the adjugate of the symmetric tensor
            i00 = jyy * jzz - jyz * jyz
            i01 = jxz * jyz - jxy * jzz
            i02 = jxy * jyz - jxz * jyy
            i11 = jxx * jzz - jxz * jxz
            i12 = jxy * jxz - jxx * jyz
            i22 = jxx * jyy - jxy * jxy
            inv_det = 1.0 / (jxx * i00 + jxy * i01 + jxz * i02)
            # translational: R (0, 0, -T) / m + g
            a_scale = -thrust * inv_mass
            return (vn, ve, vd,
                    a_scale * 2.0 * (qx * qz + qw * qy),
                    a_scale * 2.0 * (qy * qz - qw * qx),
                    a_scale * (1.0 - 2.0 * (qx * qx + qy * qy)) + g,
                    -0.5 * (qx * wx + qy * wy + qz * wz),
                    0.5 * (qw * wx + qy * wz - qz * wy),
                    0.5 * (qw * wy + qz * wx - qx * wz),
                    0.5 * (qw * wz + qx * wy - qy * wx),
                    (i00 * bx + i01 * by + i02 * bz) * inv_det,
                    (i01 * bx + i11 * by + i12 * bz) * inv_det,
                    (i02 * bx + i12 * by + i22 * bz) * inv_det,
                    avx, aax, avy, aay)

        return derivative

    @property
    def backend(self) -> str:
        """The integrator actually in use: "python" or "numba"."""
        return "python" if self._kernel is None else "numba"

    def step(self) -> None:
        """Advance one fixed step: exact motor lag, RK4 for the rest, then limits and the ground."""
        self.advance(1)

    def advance(self, steps: int) -> None:
        """Take `steps` fixed steps with the latched command, exactly as that many `step()` calls;
        with the kernel, in one call, and nothing converted between Python and the buffer unless
        Python holds a copy of the state."""
        if steps < 1:
            return
        if self._kernel is None:
            for _ in range(steps):
                self._step_reference()
            return
        if self._state is not None or self._rotors is not None or self._contact_dv is not None:
            self._sync_kernel()
        on_ground = self._k_advance(self._k_buf, steps)
        # dropped after the call (which holds the GIL), so a copy read meanwhile cannot outlive it
        self._state = self._rotors = self._contact_dv = None
        self.time_us += steps * self.config.step_us
        if self.config.ground_enabled:
            self.on_ground = on_ground

    def _step_reference(self) -> None:
        """One step in plain Python: the reference the kernel repeats."""
        h = self._step_s
        h2 = 0.5 * h
        s = self.state
        r1, r2, r3, r4 = self.rotors
        c1, c2, c3, c4 = self._rotor_cmd
        dh, df = self._motor_decay
        f = self._derivative
        k1 = f(s, r1, r2, r3, r4)
        m1, m2, m3, m4 = c1 + (r1 - c1) * dh, c2 + (r2 - c2) * dh, c3 + (r3 - c3) * dh, c4 + (r4 - c4) * dh
        k2 = f([a + h2 * b for a, b in zip(s, k1)], m1, m2, m3, m4)
        k3 = f([a + h2 * b for a, b in zip(s, k2)], m1, m2, m3, m4)
        end = [c1 + (r1 - c1) * df, c2 + (r2 - c2) * df, c3 + (r3 - c3) * df, c4 + (r4 - c4) * df]
        k4 = f([a + h * b for a, b in zip(s, k3)], *end)
        h6 = h / 6.0
        s = [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]
        qn = 1.0 / math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
        s[6] *= qn
        s[7] *= qn
        s[8] *= qn
        s[9] *= qn
        self._apply_arm_limits(s)
        self.state = s
        self.rotors = end
        self.time_us += self.config.step_us
        if self.config.ground_enabled:
            self._ground_contact()

    def _apply_arm_limits(self, s) -> None:
        stroke, vmax = self.config.arm_stroke_m, self.config.arm_rate_max_mps
        for k in (13, 15):
            if s[k] > stroke:
                s[k], s[k + 1] = stroke, min(s[k + 1], 0.0)
            elif s[k] < -stroke:
                s[k], s[k + 1] = -stroke, max(s[k + 1], 0.0)
            if s[k + 1] > vmax:
                s[k + 1] = vmax
            elif s[k + 1] < -vmax:
                s[k + 1] = -vmax

    # ------------------------------------------------------------------ ground
    def _cog_offset_ned(self, s) -> tuple[float, float, float]:
        """R c: the CoG relative to O, in NED."""
        ax, ay = s[13], s[15]
        c = [co[0] + co[1] * ax + co[2] * ay for co in self._cog]
        qw, qx, qy, qz = s[6:10]
        return rotate_body_to_ned(qw, qx, qy, qz, c[0], c[1], c[2])

    def _ground_contact(self) -> None:
        s = self.state
        if s[2] < -1.0:  # CoG more than a metre up: O cannot touch the ground
            self.on_ground = False
            return
        offset = self._cog_offset_ned(s)
        depth = s[2] - offset[2]  # NED down of O; the ground is at 0
        if depth < 0.0:
            self.on_ground = False
            return
        s[2] -= depth
        before = s[3:6]
        if s[5] > 0.0:
            s[5] = 0.0
        qx, qy = s[7], s[8]
        r1, r2, r3, r4 = self.rotors
        g1, g2, g3, g4 = self._rotor_gain
        thrust_up = self.config.kf * (g1 * r1 * r1 + g2 * r2 * r2 + g3 * r3 * r3 + g4 * r4 * r4) \
            * (1.0 - 2.0 * (qx * qx + qy * qy))
        if thrust_up < self._mass * self.config.gravity_mps2:
            self._settle_on_ground()
        else:
            self.on_ground = False
        total = self.contact_dv_total_ned
        for k in range(3):
            total[k] += s[3 + k] - before[k]

    def _settle_on_ground(self) -> None:
        """Rest level on the ground: no motion, roll and pitch zero, heading kept."""
        s = self.state
        _, _, yaw = euler_from_quat(*s[6:10])
        s[6:10] = quat_from_euler(0.0, 0.0, yaw)
        s[3] = s[4] = s[5] = 0.0
        s[10] = s[11] = s[12] = 0.0
        offset = self._cog_offset_ned(s)
        s[2] = offset[2]
        self.on_ground = True

    # ------------------------------------------------------------------ outputs
    def mass_properties_truth(self) -> tuple[float, ...]:
        """(cog_x, cog_y, cog_z, j_xx, j_yy, j_zz, j_xy, j_xz, j_yz) at the current arm position."""
        return self.mass_model.evaluate(self.state[13], self.state[15])

    def angular_momentum_ned(self) -> tuple[float, float, float]:
        """Total angular momentum about the CoG in NED, including the sliding masses' own."""
        s = self.state
        ax, avx, ay, avy = s[13:17]
        cx, cy, cz, jxx, jyy, jzz, jxy, jxz, jyz = self.mass_model.evaluate(ax, ay)
        wx, wy, wz = s[10:13]
        hx = jxx * wx + jxy * wy + jxz * wz
        hy = jxy * wx + jyy * wy + jyz * wz
        hz = jxz * wx + jyz * wy + jzz * wz
        mxa, mya = self._arm_mass
        gx, gy = self._group_mean
        hx += -mya * (gy[2] - cz) * avy
        hy += mxa * (gx[2] - cz) * avx
        hz += -mxa * (gx[1] - cy) * avx + mya * (gy[0] - cx) * avy
        return rotate_body_to_ned(*s[6:10], hx, hy, hz)

    def _outputs(self) -> tuple[float, ...]:
        """What every truth reader is built from, in one read (the layout of `_outputs_reference`).

        While Python holds a copy of the state it is newer than the buffer and is read by the
        reference code (the same bits): readers never write the buffer, only `advance` does."""
        if self._kernel is None or self._state is not None or self._rotors is not None \
                or self._contact_dv is not None:
            return self._outputs_reference()
        return self._k_outputs(self._k_buf)

    def _outputs_reference(self) -> tuple[float, ...]:
        """O's position and velocity (NED), q, the body rates, roll, pitch, yaw, the rotors' specific
        force along z (FRD), arm X displacement and rate, arm Y displacement and rate, the rotor
        speeds and `contact_dv_total_ned`: 28 floats.

        Straight-line float code; the CoG c is affine in the arm displacements, so
        c' = c_dx dX' + c_dy dY', and O moves with the CoG minus d/dt (R c) = R (w x c + c')."""
        pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, ax, avx, ay, avy = self.state
        (cx0, cxx, cxy), (cy0, cyx, cyy), (cz0, czx, czy) = self._cog_affine
        cx, cy, cz = cx0 + cxx * ax + cxy * ay, cy0 + cyx * ax + cyy * ay, cz0 + czx * ax + czy * ay
        on, oe, od = rotate_body_to_ned(qw, qx, qy, qz, cx, cy, cz)
        # d/dt (R c) = R (w x c + c')
        rn, re, rd = rotate_body_to_ned(qw, qx, qy, qz,
                                        wy * cz - wz * cy + (cxx * avx + cxy * avy),
                                        wz * cx - wx * cz + (cyx * avx + cyy * avy),
                                        wx * cy - wy * cx + (czx * avx + czy * avy))
        roll, pitch, yaw = euler_from_quat(qw, qx, qy, qz)
        r1, r2, r3, r4 = self.rotors
        g1, g2, g3, g4 = self._rotor_gain
        # thrust / m (no drag in this model); the ground's part comes as impulses, see `truth`
        specific_force_z = -self.config.kf * (g1 * r1 * r1 + g2 * r2 * r2 + g3 * r3 * r3 + g4 * r4 * r4) \
            * self._inv_mass
        dvn, dve, dvd = self.contact_dv_total_ned
        return (pn - on, pe - oe, pd - od, vn - rn, ve - re, vd - rd, qw, qx, qy, qz, wx, wy, wz,
                roll, pitch, yaw, specific_force_z, ax, avx, ay, avy, r1, r2, r3, r4, dvn, dve, dvd)

    def truth(self) -> tuple:
        """Everything a truth sample holds, from one read of the state: (time_us, `vehicle_state()`,
        `specific_force_frd()`, `arm_state()`, `rotor_speeds()`, on_ground, `contact_dv_total_ned`
        as a tuple). `imu_truth.ImuReader` calls this at every IMU sample, `Hal.sample_truth` when asked."""
        (pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, roll, pitch, yaw, fz,
         ax, avx, ay, avy, r1, r2, r3, r4, dvn, dve, dvd) = self._outputs()
        t = self.time_us
        return (t, VehicleState(t, (pn, pe, pd), (vn, ve, vd), (qw, qx, qy, qz), (wx, wy, wz), roll, pitch, yaw),
                (0.0, 0.0, fz), ArmState(t, (ax, ay), (avx, avy)), (r1, r2, r3, r4), self.on_ground,
                (dvn, dve, dvd))

    def vehicle_state(self) -> VehicleState:
        """Ground truth at the body reference point O."""
        o = self._outputs()
        return VehicleState(self.time_us, o[0:3], o[3:6], o[6:10], o[10:13], o[13], o[14], o[15])

    def specific_force_frd(self) -> tuple[float, float, float]:
        """The rotors' part of what an accelerometer at the CoG reads [m/s^2], FRD: thrust / m (no drag
        in this model). The ground's part comes as impulses (`contact_dv_total_ned`): resting, they
        average to -g up, and a touchdown shows as the deceleration it is."""
        return 0.0, 0.0, self._outputs()[16]

    def arm_state(self) -> ArmState:
        o = self._outputs()
        return ArmState(self.time_us, (o[17], o[19]), (o[18], o[20]))

    def rotor_speeds(self) -> tuple[float, float, float, float]:
        return self._outputs()[21:25]
