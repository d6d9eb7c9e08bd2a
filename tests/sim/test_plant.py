"""Physics tests of the truth model (firmware_sim.sim.plant).

Frames: NED world, FRD body, thrust along -z body, Hamilton quaternion (w, x, y, z) body -> NED.
Expected values are computed independently of the plant: mass properties from the component list
with our own parallel-axis sum, rotations with scipy, Euler's equations with solve_ivp, and the
closed-form responses of first- and second-order linear systems.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from firmware_sim.sim.plant import Plant, PlantConfig
from slidequad_fc.airframe import Airframe, Carrier, Cuboid, Cylinder

G = 9.80665
KF = 2.2e-4
KM = 5.4e-6
DT = 1e-3


# ----------------------------------------------------------------------------- independent helpers
def _own_inertia(shape, m):
    if isinstance(shape, Cuboid):
        a, b, c = shape.size_m
        return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * m / 12.0
    if isinstance(shape, Cylinder):
        r, h = shape.radius_m, shape.height_m
        t = m * (3 * r * r + h * h) / 12.0
        return np.diag([t, t, 0.5 * m * r * r])
    raise TypeError(type(shape))


def _placed(airframe, dx, dy):
    """[(mass, position, shape, carrier)] with the arms displaced, positions built here (not position_at)."""
    out = []
    for c in airframe.components:
        p = np.array(c.position_m, dtype=float)
        if c.carrier is Carrier.ARM_X:
            p[0] += dx
        elif c.carrier is Carrier.ARM_Y:
            p[1] += dy
        out.append((c.mass_kg, p, c.shape, c.carrier))
    return out


def mass_props(airframe, dx, dy):
    """(M, cog, J about cog) by our own Huygens-Steiner sum."""
    parts = _placed(airframe, dx, dy)
    M = sum(m for m, *_ in parts)
    cog = sum(m * p for m, p, *_ in parts) / M
    J = np.zeros((3, 3))
    for m, p, shape, _ in parts:
        d = p - cog
        J += _own_inertia(shape, m) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return M, cog, J


def relative_momentum(airframe, dx, dy, vx, vy):
    """h = sum m_k (r_k - cog) x r_k' (body), the sliding parts' momentum relative to the body."""
    parts = _placed(airframe, dx, dy)
    _, cog, _ = mass_props(airframe, dx, dy)
    h = np.zeros(3)
    for m, p, _, carrier in parts:
        v = {Carrier.ARM_X: (vx, 0.0, 0.0), Carrier.ARM_Y: (0.0, vy, 0.0)}.get(carrier, (0.0, 0.0, 0.0))
        h += m * np.cross(p - cog, v)
    return h


def rot(q):
    """Body -> NED rotation matrix of a (w, x, y, z) quaternion, via scipy (scalar last)."""
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def tensor_from_truth(mp9):
    _, _, _, xx, yy, zz, xy, xz, yz = mp9
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def k_fraction(airframe, carrier):
    return sum(c.mass_kg for c in airframe.components if c.carrier is carrier) / \
        sum(c.mass_kg for c in airframe.components)


def free_plant(**kw):
    return Plant(PlantConfig(ground_enabled=False, **kw))


def one_step_accel(plant, rotors, arms=(0.0, 0.0), **reset_kw):
    """Reset with the given rotor speeds and arms (commanded too), step 1 ms; return (w'/s, v'/s, plant)."""
    plant.reset(position_ned_m=(0.0, 0.0, -50.0), rotor_speed_radps=rotors, arm_displacement_m=arms, **reset_kw)
    plant.set_actuators(rotors, arms)
    w0 = np.array(plant.state[10:13])
    v0 = np.array(plant.state[3:6])
    plant.step()
    return (np.array(plant.state[10:13]) - w0) / DT, (np.array(plant.state[3:6]) - v0) / DT, plant


@pytest.fixture(scope="module")
def airframe():
    return Airframe.from_geometry()


def test_independent_mass_props_agree_with_plant_truth(airframe):
    # GIVEN our own CoG/J sum and the plant's quadratic model
    plant = free_plant()
    for dx, dy in [(0.0, 0.0), (0.04, -0.03), (-0.06, 0.05)]:
        plant.reset(arm_displacement_m=(dx, dy))
        # WHEN both are evaluated at the same arm position
        M, cog, J = mass_props(airframe, dx, dy)
        truth = plant.mass_properties_truth()
        # THEN they agree (so J used below is not taken on trust from the plant)
        np.testing.assert_allclose(truth[:3], cog, atol=1e-14)
        np.testing.assert_allclose(tensor_from_truth(truth), J, atol=1e-13)
        assert M == pytest.approx(1.56, abs=1e-12)


# ----------------------------------------------------------------------------- 1. torque-free tumbling
def test_torque_free_tumbling_conserves_momentum_and_energy(airframe):
    # GIVEN a free-falling plant (gravity, no rotors, no ground) with the arms fixed off-centre so J
    # has products of inertia, tumbling at (3, -2, 5) rad/s
    plant = free_plant()
    w0 = np.array([3.0, -2.0, 5.0])
    arms = (0.04, -0.03)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), roll_rad=0.3, pitch_rad=-0.2, yaw_rad=1.0,
                rate_frd_radps=tuple(w0), arm_displacement_m=arms)
    plant.set_actuators((0.0,) * 4, arms)
    cog_velocity_down0 = plant.state[5]  # the CoG circles O's start velocity: R (w x c)
    J = tensor_from_truth(plant.mass_properties_truth())
    _, _, J_own = mass_props(airframe, *arms)
    np.testing.assert_allclose(J, J_own, atol=1e-13)
    assert abs(J[0, 1]) > 1e-5 and abs(J[0, 2]) > 1e-5 and abs(J[1, 2]) > 1e-5
    L0 = np.array(plant.angular_momentum_ned())
    L0_own = rot(plant.state[6:10]) @ J @ w0
    np.testing.assert_allclose(L0, L0_own, rtol=1e-12)
    E0 = 0.5 * w0 @ J @ w0
    # AND Euler's equations J w' = -w x J w integrated independently with solve_ivp
    Jinv = np.linalg.inv(J)
    ref = solve_ivp(lambda t, w: Jinv @ (-np.cross(w, J @ w)), (0.0, 0.5), w0, method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    L_err = E_err = 0.0
    w_half = None
    # WHEN it is integrated for 2 s
    for k in range(1, 2001):
        plant.step()
        w = np.array(plant.state[10:13])
        L_err = max(L_err, np.linalg.norm(np.array(plant.angular_momentum_ned()) - L0) / np.linalg.norm(L0))
        L_own = rot(plant.state[6:10]) @ J @ w
        L_err = max(L_err, np.linalg.norm(L_own - L0) / np.linalg.norm(L0))
        E_err = max(E_err, abs(0.5 * w @ J @ w - E0) / E0)
        if k == 500:
            w_half = w
    # THEN the world-frame angular momentum and the rotational energy stay constant
    assert L_err < 1e-6
    assert E_err < 1e-6
    # AND the body rates after 0.5 s match the independent integration
    np.testing.assert_allclose(w_half, ref.sol(0.5), rtol=0, atol=1e-7)
    # AND the rates did change (the test is not trivially satisfied by a frozen state)
    assert np.linalg.norm(w_half - w0) > 0.1
    # AND the arms did not move, and the CoG falls freely at g
    assert plant.arm_state().displacement_m == pytest.approx(arms, abs=1e-15)
    assert plant.state[5] == pytest.approx(cog_velocity_down0 + G * 2.0, rel=1e-9)


# ----------------------------------------------------------------------------- 2. moving-mass terms
def _run_moving_arms(airframe, moving_mass_terms):
    plant = free_plant(moving_mass_terms=moving_mass_terms)
    w0 = (3.0, -2.0, 5.0)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), rate_frd_radps=w0, arm_displacement_m=(0.0, 0.04))
    L0 = np.array(plant.angular_momentum_ned())
    L_err = L_err_own = v_max = d_max = 0.0
    f = 1.0
    for k in range(2000):
        t = k * DT
        plant.set_actuators((0.0,) * 4, (0.05 * math.sin(2 * math.pi * f * t), 0.04 * math.cos(2 * math.pi * f * t)))
        plant.step()
        s = plant.state
        ax, avx, ay, avy = s[13:17]
        v_max = max(v_max, abs(avx), abs(avy))
        d_max = max(d_max, abs(ax), abs(ay))
        L = np.array(plant.angular_momentum_ned())
        _, _, J = mass_props(airframe, ax, ay) if k % 50 == 0 else (None, None, None)
        L_err = max(L_err, np.linalg.norm(L - L0) / np.linalg.norm(L0))
        if J is not None:  # our own J w + h, rotated with scipy, every 50 ms
            L_own = rot(s[6:10]) @ (J @ np.array(s[10:13]) + relative_momentum(airframe, ax, ay, avx, avy))
            L_err_own = max(L_err_own, np.linalg.norm(L_own - L0) / np.linalg.norm(L0))
    return plant, L_err, L_err_own, v_max, d_max


def test_moving_mass_terms_conserve_total_angular_momentum(airframe):
    # GIVEN a tumbling free-falling plant with the moving-mass terms on and both arms driven
    # sinusoidally (1 Hz, 50 mm / 40 mm), inside the stroke and below the slew limit
    plant, L_err, L_err_own, v_max, d_max = _run_moving_arms(airframe, True)
    assert v_max < plant.config.arm_rate_max_mps and d_max < plant.config.arm_stroke_m
    assert d_max > 0.03  # the arms really moved
    # WHEN the total angular momentum J w + h (NED) is tracked for 2 s
    # THEN it is conserved, by the plant's own accounting and by ours
    assert L_err < 1e-6
    assert L_err_own < 1e-6


def test_without_moving_mass_terms_momentum_drifts(airframe):
    # GIVEN the same scenario with the paper's quasi-static model (moving_mass_terms=False)
    _, L_err, L_err_own, _, _ = _run_moving_arms(airframe, False)
    # WHEN / THEN the total angular momentum drifts far above the conservation tolerance
    assert L_err > 1e-3
    assert L_err_own > 1e-3


# ----------------------------------------------------------------------------- reference point O vs CoG
def test_arm_motion_moves_reference_point_not_cog(airframe):
    # GIVEN a level vehicle in free fall (no rotors, no ground, quasi-static model: no torque at all)
    plant = free_plant()
    p0 = (3.0, 4.0, -100.0)
    plant.reset(position_ned_m=p0)
    cog0 = np.array(plant.state[0:3])
    kx, ky = k_fraction(airframe, Carrier.ARM_X), k_fraction(airframe, Carrier.ARM_Y)
    # WHEN the arms slide to (30 mm, -20 mm) over 1 s
    plant.set_actuators((0.0,) * 4, (0.03, -0.02))
    for _ in range(1000):
        plant.step()
    dx, dy = plant.arm_state().displacement_m
    assert (dx, dy) == pytest.approx((0.03, -0.02), abs=1e-5)
    # THEN the CoG did not move horizontally and the frame centre O moved the other way by k * d
    vs = plant.vehicle_state()
    np.testing.assert_allclose(plant.state[0:2], cog0[:2], rtol=0, atol=1e-12)
    assert vs.position_ned_m[0] == pytest.approx(p0[0] - kx * dx, abs=1e-12)
    assert vs.position_ned_m[1] == pytest.approx(p0[1] - ky * dy, abs=1e-12)
    assert vs.roll_rad == vs.pitch_rad == 0.0


def test_reported_velocity_is_derivative_of_reported_position():
    # GIVEN a tumbling vehicle with moving arms (O moves relative to the CoG by rotation and sliding)
    plant = free_plant(moving_mass_terms=True)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), rate_frd_radps=(2.0, -1.0, 3.0), arm_displacement_m=(0.0, 0.04))
    pos, vel = [], []
    for k in range(600):
        t = k * DT
        plant.set_actuators((0.0,) * 4, (0.05 * math.sin(2 * math.pi * t), 0.04 * math.cos(2 * math.pi * t)))
        plant.step()
        vs = plant.vehicle_state()
        pos.append(vs.position_ned_m)
        vel.append(vs.velocity_ned_mps)
    pos, vel = np.array(pos), np.array(vel)
    # WHEN the position of O is differentiated numerically (central differences)
    fd = (pos[2:] - pos[:-2]) / (2 * DT)
    # THEN it matches the reported velocity of O (including the w x c and c' terms)
    np.testing.assert_allclose(vel[1:-1], fd, rtol=0, atol=1e-5)
    assert np.abs(vel[1:-1, :2]).max() > 1e-2  # O really moves horizontally relative to the CoG


def test_reset_round_trips_through_vehicle_state():
    # GIVEN a reset with an explicit position, velocity, attitude and body rate
    plant = free_plant()
    plant.reset(position_ned_m=(1.0, 2.0, -10.0), velocity_ned_mps=(1.0, 0.0, 0.0), rate_frd_radps=(3.0, 0.0, 0.0))
    # WHEN the state is read back at the same reference point O
    vs = plant.vehicle_state()
    # THEN position and velocity are those given to reset
    assert vs.position_ned_m == pytest.approx((1.0, 2.0, -10.0), abs=1e-12)
    assert vs.velocity_ned_mps == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)


# ----------------------------------------------------------------------------- 3. hover
def test_hover_equilibrium():
    # GIVEN the hover speed from our own formula w_h = sqrt(m g / (4 k_f))
    w_h = math.sqrt(1.56 * G / (4 * KF))
    assert w_h == pytest.approx(131.85, abs=0.01)
    plant = free_plant()
    assert plant.hover_speed_radps() == pytest.approx(w_h, rel=1e-12)
    # WHEN the plant starts level at 10 m with the rotors at w_h and the same command for 2 s
    p0 = (1.0, -2.0, -10.0)
    plant.reset(position_ned_m=p0, yaw_rad=0.7, rotor_speed_radps=(w_h,) * 4)
    plant.set_actuators((w_h,) * 4, (0.0, 0.0))
    for _ in range(2000):
        plant.step()
    vs = plant.vehicle_state()
    # THEN nothing moved
    assert np.allclose(vs.position_ned_m, p0, rtol=0, atol=1e-9)
    assert np.linalg.norm(vs.velocity_ned_mps) < 1e-9
    assert np.linalg.norm(vs.rate_frd_radps) < 1e-12
    assert (vs.roll_rad, vs.pitch_rad, vs.yaw_rad) == pytest.approx((0.0, 0.0, 0.7), abs=1e-12)
    assert plant.rotor_speeds() == pytest.approx((w_h,) * 4, rel=1e-12)


# ----------------------------------------------------------------------------- 4. arm torque
@pytest.mark.parametrize("d", [0.05, -0.03])
def test_pitch_torque_from_arm_x_displacement(airframe, d):
    # GIVEN hover thrust F = k_f w_h^2 on every rotor and arm X displaced by d
    w_h = math.sqrt(1.56 * G / (4 * KF))
    F = KF * w_h ** 2
    k = k_fraction(airframe, Carrier.ARM_X)
    _, cog, J = mass_props(airframe, d, 0.0)
    assert cog[0] == pytest.approx(k * d, rel=1e-12)
    # rho_x of rotors 1..4 from our CoG; tau_y = sum rho_x F (FRD, thrust -z) = (2 - 4k) F d
    rho_x = np.array([0.25 + d, 0.0, -0.25 + d, 0.0]) - cog[0]
    tau_y = rho_x.sum() * F
    assert tau_y == pytest.approx((2 - 4 * k) * F * d, rel=1e-12)
    expected = np.linalg.solve(J, [0.0, tau_y, 0.0])
    # WHEN the plant is released from hover for one 1 ms step
    wdot, _, _ = one_step_accel(free_plant(), (w_h,) * 4, arms=(d, 0.0))
    # THEN the pitch acceleration is tau_y / Jyy (J_xy = J_yz = 0 here), sign of d (nose up for d > 0)
    assert expected[1] == pytest.approx(tau_y / J[1, 1], rel=1e-12)
    assert np.sign(wdot[1]) == np.sign(d)
    assert wdot[1] == pytest.approx(expected[1], rel=0.01)
    assert abs(wdot[0]) < 1e-6 * abs(wdot[1])
    # sanity on magnitude: about 12 rad/s^2 at 5 cm (physics-anchors section 1.7)
    assert abs(wdot[1]) / abs(d) == pytest.approx(4.7 / J[1, 1], rel=0.05)


@pytest.mark.parametrize("d", [0.05, -0.04])
def test_roll_torque_from_arm_y_displacement(airframe, d):
    # GIVEN hover thrust on every rotor and arm Y displaced by d
    w_h = math.sqrt(1.56 * G / (4 * KF))
    F = KF * w_h ** 2
    k = k_fraction(airframe, Carrier.ARM_Y)
    _, cog, J = mass_props(airframe, 0.0, d)
    rho_y = np.array([0.0, 0.25 + d, 0.0, -0.25 + d]) - cog[1]
    tau_x = -rho_y.sum() * F  # (rho x (0, 0, -F))_x = -rho_y F
    assert tau_x == pytest.approx(-(2 - 4 * k) * F * d, rel=1e-12)
    expected = np.linalg.solve(J, [tau_x, 0.0, 0.0])
    # WHEN released from hover for one step
    wdot, _, _ = one_step_accel(free_plant(), (w_h,) * 4, arms=(0.0, d))
    # THEN the roll acceleration is tau_x / Jxx, opposite in sign to d
    assert expected[0] == pytest.approx(tau_x / J[0, 0], rel=1e-12)
    assert np.sign(wdot[0]) == -np.sign(d)
    assert wdot[0] == pytest.approx(expected[0], rel=0.01)
    assert abs(wdot[1]) < 1e-6 * abs(wdot[0])


# ----------------------------------------------------------------------------- 5. servo
def _servo_run(plant, cmd, n):
    plant.set_actuators((0.0,) * 4, cmd)
    xs, vs = [plant.state[13]], [plant.state[14]]
    for _ in range(n):
        plant.step()
        xs.append(plant.state[13])
        vs.append(plant.state[14])
    return np.array(xs), np.array(vs)


def test_servo_step_response_overshoot_and_settling():
    # GIVEN the servo G(s) = wn^2/(s^2 + 2 zeta wn s + wn^2), zeta = 0.7, wn = 15, at rest at 0
    zeta, wn, A = 0.7, 15.0, 0.02
    plant = free_plant()
    assert (plant.config.servo_zeta, plant.config.servo_wn_radps) == (zeta, wn)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0))
    # WHEN arm X is commanded a 20 mm step and recorded for 2 s
    xs, vs = _servo_run(plant, (A, 0.0), 2000)
    t = np.arange(len(xs)) * DT
    # THEN the slew-rate limit never engaged (so the linear model applies)
    assert np.abs(vs).max() < plant.config.arm_rate_max_mps
    # AND the overshoot matches exp(-pi zeta / sqrt(1 - zeta^2)) within 2 % of the step
    overshoot = xs.max() / A - 1.0
    expected = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))
    assert expected == pytest.approx(0.0460, abs=1e-4)
    assert overshoot == pytest.approx(expected, abs=0.02)
    # AND the peak comes at t_p = pi / w_d
    wd = wn * math.sqrt(1 - zeta ** 2)
    assert t[xs.argmax()] == pytest.approx(math.pi / wd, abs=2e-3)
    # AND the whole trajectory follows the closed-form step response
    phi = math.acos(zeta)
    exact = A * (1.0 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(wd * t + phi))
    np.testing.assert_allclose(xs, exact, rtol=0, atol=1e-4 * A)
    # AND it settles to the command; arm Y stayed put
    assert xs[-1] == pytest.approx(A, abs=1e-6 * A)
    assert plant.state[15] == 0.0


@pytest.mark.parametrize("cmd", [0.5, -0.5])
def test_servo_stroke_limit(cmd):
    # GIVEN a command far beyond the stroke
    plant = free_plant()
    plant.reset(position_ned_m=(0.0, 0.0, -100.0))
    stroke = plant.config.arm_stroke_m
    # WHEN it is applied for 1 s
    xs, _ = _servo_run(plant, (cmd, 0.0), 1000)
    # THEN the arm never passes the stroke, and reaches it
    assert np.abs(xs).max() <= stroke
    assert abs(xs[-1]) == pytest.approx(stroke, abs=1e-9)
    assert np.sign(xs[-1]) == np.sign(cmd)


def test_servo_slew_rate_limit():
    # GIVEN arm X at one end of the stroke, commanded to the other end (unlimited peak speed ~0.8 m/s)
    plant = free_plant()
    vmax = plant.config.arm_rate_max_mps
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), arm_displacement_m=(-0.06, 0.0))
    # WHEN the step is applied
    xs, vs = _servo_run(plant, (0.06, 0.0), 1000)
    # THEN the velocity never exceeds the limit and the limit is actually reached
    assert np.abs(vs).max() <= vmax
    assert np.sum(vs >= vmax * (1 - 1e-9)) > 20
    # AND the displacement rate (finite difference) respects it up to the in-step RK4 overshoot on
    # entering the limit, and while the limit holds the arm moves at exactly vmax (no in-step overshoot)
    rate = np.diff(xs) / DT
    assert np.abs(rate).max() <= vmax * 1.01
    held = (vs[:-1] >= vmax) & (vs[1:] >= vmax)
    assert held.sum() > 20
    np.testing.assert_allclose(rate[held], vmax, rtol=1e-9)
    # AND the arm still gets there
    assert xs[-1] == pytest.approx(0.06, abs=1e-6)


# ----------------------------------------------------------------------------- 6. rotor lag
def test_rotor_first_order_lag():
    # GIVEN rotors at w0 and a step command c (one channel clamped at w_max)
    plant = free_plant()
    tau = plant.config.motor_tau_s
    w0 = np.array([130.0, 130.0, 100.0, 200.0])
    cmd = np.array([200.0, 50.0, 0.0, 400.0])
    target = np.minimum(cmd, plant.config.rotor_speed_max_radps)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), rotor_speed_radps=tuple(w0))
    plant.set_actuators(tuple(cmd), (0.0, 0.0))
    # WHEN it is stepped for 0.2 s
    for k in range(1, 201):
        plant.step()
        # THEN every rotor follows w(t) = c + (w0 - c) exp(-t / tau) exactly
        exact = target + (w0 - target) * math.exp(-k * DT / tau)
        np.testing.assert_allclose(plant.rotor_speeds(), exact, rtol=1e-11)
    assert plant.rotor_speeds()[3] <= 264.0


def test_rotor_lag_is_used_inside_the_rk4_stages():
    # GIVEN a level free-falling vehicle with all four rotors stepping together from 100 to 200 rad/s
    plant = free_plant()
    w0, c = 100.0, 200.0
    tau = plant.config.motor_tau_s
    plant.reset(position_ned_m=(0.0, 0.0, -100.0), rotor_speed_radps=(w0,) * 4)
    plant.set_actuators((c,) * 4, (0.0, 0.0))
    # WHEN it is stepped for 0.1 s
    n = 100
    for _ in range(n):
        plant.step()
    # THEN the vertical velocity equals the exact integral of g - 4 k_f w(t)^2 / m with
    # w(t) = c + d exp(-t / tau): int w^2 = c^2 T + 2 c d tau (1 - e^{-T/tau}) + d^2 tau / 2 (1 - e^{-2T/tau})
    T, d = n * DT, w0 - c
    int_w2 = c * c * T + 2 * c * d * tau * (1 - math.exp(-T / tau)) + 0.5 * d * d * tau * (1 - math.exp(-2 * T / tau))
    vd_exact = G * T - 4 * KF / 1.56 * int_w2
    assert plant.state[5] == pytest.approx(vd_exact, rel=1e-9)
    assert np.linalg.norm(plant.state[10:13]) < 1e-12


# ----------------------------------------------------------------------------- 7. ground
def test_rests_on_ground_without_sinking():
    # GIVEN a new plant (ground on)
    plant = Plant()
    # THEN it starts at rest on the ground
    vs = plant.vehicle_state()
    assert vs.position_ned_m[2] == 0.0
    assert plant.on_ground
    # WHEN it sits with rotors off for 1 s
    plant.set_actuators((0.0,) * 4, (0.0, 0.0))
    for _ in range(1000):
        plant.step()
        # THEN it neither sinks nor moves
        assert plant.vehicle_state().position_ned_m[2] == pytest.approx(0.0, abs=1e-12)
    vs = plant.vehicle_state()
    assert plant.on_ground
    assert np.linalg.norm(vs.velocity_ned_mps) == 0.0


def test_drop_lands_without_bounce():
    # GIVEN the vehicle released from 2 m, slightly tilted, rotors off
    plant = Plant()
    plant.reset(position_ned_m=(0.5, -0.5, -2.0), roll_rad=0.1, pitch_rad=-0.05, yaw_rad=0.3)
    assert not plant.on_ground
    plant.set_actuators((0.0,) * 4, (0.0, 0.0))
    downs, contact_step = [], None
    # WHEN it falls for 1.5 s (free fall from 2 m takes sqrt(2 h / g) = 0.64 s)
    for k in range(1500):
        plant.step()
        d = plant.vehicle_state().position_ned_m[2]
        downs.append(d)
        if contact_step is None and plant.on_ground:
            contact_step = k
    downs = np.array(downs)
    # THEN it lands at about the free-fall time and never penetrates the ground
    assert contact_step is not None
    assert contact_step * DT == pytest.approx(math.sqrt(2 * 2.0 / G), abs=5e-3)
    assert downs.max() <= 1e-9
    # AND never bounces back up after first contact
    assert downs[contact_step:].min() >= -1e-12
    # AND ends at rest, level, heading kept, on the ground
    vs = plant.vehicle_state()
    assert plant.on_ground
    assert vs.position_ned_m[2] == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(vs.velocity_ned_mps) == 0.0
    assert np.linalg.norm(vs.rate_frd_radps) == 0.0
    assert (vs.roll_rad, vs.pitch_rad) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert vs.yaw_rad == pytest.approx(0.3, abs=1e-9)


def test_lifts_off_above_hover_speed():
    # GIVEN the vehicle at rest on the ground
    plant = Plant()
    # WHEN the rotors are commanded 10 % above hover speed for 1 s
    w = 1.1 * math.sqrt(1.56 * G / (4 * KF))
    plant.set_actuators((w,) * 4, (0.0, 0.0))
    for _ in range(1000):
        plant.step()
    # THEN it has left the ground and climbs
    vs = plant.vehicle_state()
    assert not plant.on_ground
    assert vs.position_ned_m[2] < -0.1
    assert vs.velocity_ned_mps[2] < 0.0


# ----------------------------------------------------------------------------- 8. signs (FRD)
W_H = math.sqrt(1.56 * G / (4 * KF))


def test_more_thrust_on_right_rotor_rolls_left(airframe):
    # GIVEN hover with rotor 2 (right, +y) 10 rad/s faster
    rotors = (W_H, W_H + 10.0, W_H, W_H)
    _, cog, J = mass_props(airframe, 0.0, 0.0)
    F = KF * np.array(rotors) ** 2
    tau = np.array([-(0.25 - cog[1]) * (F[1] - F[3]), 0.0, KM * (rotors[1] ** 2 - W_H ** 2)])
    # WHEN released for one step
    wdot, _, _ = one_step_accel(free_plant(), rotors)
    # THEN roll acceleration is negative (right side rises), size tau_x / Jxx
    assert wdot[0] < 0.0
    # (atol: the gyroscopic term w x J w couples ~1e-6 rad/s^2 into the other axis within the 1 ms step)
    np.testing.assert_allclose(wdot, np.linalg.solve(J, tau), rtol=0.01, atol=1e-5)


def test_more_thrust_on_front_rotor_pitches_nose_up(airframe):
    # GIVEN hover with rotor 1 (front, +x) 10 rad/s faster
    rotors = (W_H + 10.0, W_H, W_H, W_H)
    _, cog, J = mass_props(airframe, 0.0, 0.0)
    F = KF * np.array(rotors) ** 2
    tau = np.array([0.0, 0.25 * (F[0] - F[2]), -KM * (rotors[0] ** 2 - W_H ** 2)])
    # WHEN released for one step
    wdot, _, _ = one_step_accel(free_plant(), rotors)
    # THEN pitch acceleration is positive (nose up)
    assert wdot[1] > 0.0
    # (atol: the gyroscopic term w x J w couples ~1e-6 rad/s^2 into the other axis within the 1 ms step)
    np.testing.assert_allclose(wdot, np.linalg.solve(J, tau), rtol=0.01, atol=1e-5)


def test_rotors_2_and_4_faster_yaw_positive(airframe):
    # GIVEN rotors 2 and 4 (counter-clockwise from above, reaction +z FRD) faster than 1 and 3, same total thrust
    dw = 10.0
    lo = math.sqrt(W_H ** 2 - (2 * W_H * dw + dw * dw))  # keeps sum w^2 = 4 w_h^2
    rotors = (lo, W_H + dw, lo, W_H + dw)
    assert sum(w * w for w in rotors) == pytest.approx(4 * W_H ** 2, rel=1e-12)
    _, _, J = mass_props(airframe, 0.0, 0.0)
    tau_z = KM * (-rotors[0] ** 2 + rotors[1] ** 2 - rotors[2] ** 2 + rotors[3] ** 2)
    # WHEN released for one step
    wdot, vdot, _ = one_step_accel(free_plant(), rotors)
    # THEN yaw acceleration is positive and equal to tau_z / Jzz; no roll/pitch; hover force balance
    assert wdot[2] > 0.0
    assert wdot[2] == pytest.approx(tau_z / J[2, 2], rel=0.01)
    assert np.abs(wdot[:2]).max() < 1e-9
    assert np.abs(vdot).max() < 1e-9


def test_positive_roll_accelerates_east():
    # GIVEN hover thrust with the body rolled +0.2 rad (right side down)
    phi = 0.2
    # WHEN released for one step
    _, vdot, _ = one_step_accel(free_plant(), (W_H,) * 4, roll_rad=phi)
    # THEN the CoG accelerates east at g sin(phi) and down at g (1 - cos(phi)), not north
    np.testing.assert_allclose(vdot, [0.0, G * math.sin(phi), G * (1 - math.cos(phi))], rtol=1e-6, atol=1e-9)


def test_positive_pitch_accelerates_south():
    # GIVEN hover thrust with the nose raised +0.2 rad
    theta = 0.2
    # WHEN released for one step
    _, vdot, _ = one_step_accel(free_plant(), (W_H,) * 4, pitch_rad=theta)
    # THEN the CoG accelerates toward -north (south) at g sin(theta)
    np.testing.assert_allclose(vdot, [-G * math.sin(theta), 0.0, G * (1 - math.cos(theta))], rtol=1e-6, atol=1e-9)


def test_tilt_direction_follows_yaw():
    # GIVEN hover thrust, yaw +90 deg (nose east) and +0.2 rad roll (right side, i.e. south, down)
    phi = 0.2
    # WHEN released for one step
    _, vdot, _ = one_step_accel(free_plant(), (W_H,) * 4, roll_rad=phi, yaw_rad=math.pi / 2)
    # THEN the body-right direction is south: the CoG accelerates toward -north
    np.testing.assert_allclose(vdot, [-G * math.sin(phi), 0.0, G * (1 - math.cos(phi))], rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- 9. multi-step advances
def _numba_installed() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


BACKENDS = ["python", pytest.param("numba", marks=pytest.mark.skipif(not _numba_installed(),
                                                                      reason="numba is not installed"))]


def _snapshot(plant):
    truth = plant.truth()  # first: with the kernel, from its buffer (reading `state` copies it out)
    return (truth, list(plant.state), list(plant.rotors), plant.on_ground, plant.time_us,
            list(plant.contact_dv_total_ned), plant.truth())


@pytest.mark.parametrize("backend", BACKENDS)
def test_advance_is_exactly_that_many_steps(backend):
    # GIVEN two identical plants at rest on the ground, one to be stepped and one advanced
    stepped, advanced = Plant(PlantConfig(backend=backend)), Plant(PlantConfig(backend=backend))
    schedule = [((1.1 * W_H,) * 4, (0.01, 0.0), 700),             # take off and climb
                ((0.6 * W_H, 0.62 * W_H, 0.6 * W_H, 0.58 * W_H), (0.0, -0.02), 600),  # fall, land tilted
                ((0.0,) * 4, (0.0, 0.0), 300),                     # rest
                ((1.2 * W_H,) * 4, (0.0, 0.0), 0)]                 # a command with no step: nothing moves
    seen_ground = []
    for rotors, arms, steps in schedule:
        # WHEN one takes the steps one by one and the other in 4-step advances (and the remainder)
        for p in (stepped, advanced):
            p.set_actuators(rotors, arms)
        for _ in range(steps):
            stepped.step()
        for _ in range(steps // 4):
            advanced.advance(4)
        advanced.advance(steps % 4)
        # THEN they are identical to the last bit, the truth read from them included
        assert _snapshot(advanced) == _snapshot(stepped)
        seen_ground.append(advanced.on_ground)
    assert seen_ground == [False, True, True, True]
    assert advanced.time_us == 1_600_000
