"""The numba plant kernel (firmware_sim.sim.plant_kernel) against the pure-Python reference step.

Both backends are run side by side from identical starts with identical command sequences, and
their state lists, rotor speeds and ground flags are compared after every step. The kernel repeats
the reference's floating-point operations in the same order without fastmath, so the two agree to
the last bit on this machine; the tolerance (1e-12 relative) leaves room for a platform whose
libm or code generation differs in the last place.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import astuple, replace

import numpy as np
import pytest

pytest.importorskip("numba", reason="numba is not installed: the compiled plant backend is not available "
                                    "(pip install 'numba>=0.59', the 'fast' extra)")

from firmware_sim.sim import plant_kernel  # noqa: E402
from firmware_sim.sim.plant import Plant, PlantConfig  # noqa: E402

RTOL = 1e-12
ATOL = 1e-15  # for elements that cross zero (quaternion parts, rates): far below any physical meaning
G = 9.80665
KF = 2.2e-4
W_H = math.sqrt(1.56 * G / (4 * KF))


def _pair(config: PlantConfig) -> tuple[Plant, Plant]:
    ref = Plant(replace(config, backend="python"))
    fast = Plant(replace(config, backend="numba"))
    assert (ref.backend, fast.backend) == ("python", "numba")
    return ref, fast


def _compare(ref: Plant, fast: Plant, worst: list[float]) -> None:
    a = ref.state + ref.rotors
    b = fast.state + fast.rotors
    assert type(fast.state) is list and len(fast.state) == 17 and len(fast.rotors) == 4
    assert all(type(v) is float for v in b)
    for x, y in zip(a, b):
        d = abs(x - y)
        scale = max(abs(x), abs(y))
        assert d <= RTOL * scale + ATOL, (a, b)
        worst[0] = max(worst[0], d)
        if scale > 1e-9:
            worst[1] = max(worst[1], d / scale)
    assert ref.on_ground == fast.on_ground
    assert ref.time_us == fast.time_us


def _run(name, config, setup, commands, steps):
    """Step both backends `steps` times; commands(k, ref) -> (rotor speeds, arm displacements)."""
    ref, fast = _pair(config)
    for p in (ref, fast):
        setup(p)
    worst = [0.0, 0.0]
    _compare(ref, fast, worst)
    history = []
    for k in range(steps):
        rotors, arms = commands(k, ref)
        for p in (ref, fast):
            p.set_actuators(rotors, arms)
            p.step()
        _compare(ref, fast, worst)
        history.append((ref.on_ground, ref.state[13], ref.state[14], ref.state[15], ref.state[16]))
    # the derived outputs agree too
    _assert_close_fields(fast.vehicle_state(), ref.vehicle_state())
    np.testing.assert_allclose(fast.angular_momentum_ned(), ref.angular_momentum_ned(), rtol=RTOL, atol=ATOL)
    print(f"\n{name}: max |python - numba| = {worst[0]:.3g}, max relative = {worst[1]:.3g}")
    return ref, fast, history


def _assert_close_fields(a, b) -> None:
    for x, y in zip(astuple(a), astuple(b)):
        np.testing.assert_allclose(x, y, rtol=RTOL, atol=ATOL)


# ----------------------------------------------------------------------------- scenarios
def test_hover_with_perturbed_commands():
    # GIVEN both backends hovering 50 m up (ground on but far away)
    def setup(p):
        p.reset((1.0, -2.0, -50.0), yaw_rad=0.4, rotor_speed_radps=(W_H,) * 4)

    # WHEN the rotors get small differential commands and the arms creep, for 3 s
    def commands(k, _):
        t = k * 1e-3
        d = 2.0 * math.sin(2 * math.pi * 1.3 * t)
        return ((W_H + d, W_H - 0.5 * d, W_H - d, W_H + 0.5 * d + 0.3),
                (0.01 * math.sin(2 * math.pi * 0.7 * t), -0.008 * math.cos(2 * math.pi * 0.5 * t)))

    ref, _, _ = _run("hover", PlantConfig(), setup, commands, 3000)
    # THEN (checked at every step) they agree; and the vehicle really moved
    assert not ref.on_ground
    assert np.linalg.norm(ref.state[10:13]) > 1e-3


@pytest.mark.parametrize("moving_mass_terms", [False, True])
def test_tumbling_with_products_of_inertia_and_moving_arms(moving_mass_terms):
    # GIVEN a free-falling vehicle tumbling at (3, -2, 5) rad/s with the arms off-centre (J has
    # products of inertia) and the moving-mass terms off or on
    def setup(p):
        p.reset((0.0, 0.0, -100.0), roll_rad=0.3, pitch_rad=-0.2, yaw_rad=1.0, rate_frd_radps=(3.0, -2.0, 5.0),
                arm_displacement_m=(0.04, -0.03), rotor_speed_radps=(80.0, 90.0, 100.0, 110.0))

    # WHEN both arms are driven sinusoidally and the rotors spin unevenly, for 3 s
    def commands(k, _):
        t = k * 1e-3
        return ((80.0 + 40.0 * math.sin(3.0 * t), 90.0, 100.0 + 30.0 * math.cos(2.0 * t), 110.0),
                (0.04 + 0.015 * math.sin(2 * math.pi * t), -0.03 + 0.025 * math.cos(2 * math.pi * 1.5 * t)))

    ref, fast, history = _run(f"tumbling, moving_mass_terms={moving_mass_terms}",
                              PlantConfig(ground_enabled=False, moving_mass_terms=moving_mass_terms),
                              setup, commands, 3000)
    # THEN they agree at every step, with the arms really moving and the body tumbling
    assert fast.config.moving_mass_terms is moving_mass_terms
    assert max(abs(h[2]) for h in history) > 0.05
    assert np.linalg.norm(ref.state[10:13]) > 1.0


def test_moving_mass_flag_changes_the_result():
    # GIVEN the same tumbling run with the moving-mass terms off and on (numba both times)
    finals = []
    for flag in (False, True):
        p = Plant(PlantConfig(ground_enabled=False, moving_mass_terms=flag, backend="numba"))
        p.reset((0.0, 0.0, -100.0), rate_frd_radps=(3.0, -2.0, 5.0), arm_displacement_m=(0.0, 0.04))
        for k in range(500):
            p.set_actuators((0.0,) * 4, (0.05 * math.sin(2 * math.pi * k * 1e-3), 0.04))
            p.step()
        finals.append(p.state[10:13])
    # THEN the flag reaches the kernel (the rates differ)
    assert np.linalg.norm(np.subtract(*finals)) > 1e-6


def test_servo_steps_hit_the_rate_and_stroke_limits():
    # GIVEN both backends, free, with the arms at rest
    def setup(p):
        p.reset((0.0, 0.0, -100.0), rotor_speed_radps=(W_H,) * 4)

    # WHEN the arms are commanded far past the stroke, alternately each way, every 0.4 s (X) and
    # 0.3 s (Y), for 3 s: the servo saturates at the slew rate, then stops at the stroke
    def commands(k, _):
        x = 0.5 if (k // 400) % 2 == 0 else -0.5
        y = -0.5 if (k // 300) % 2 == 0 else 0.5
        return (W_H,) * 4, (x, y)

    ref, _, history = _run("servo limits", PlantConfig(ground_enabled=False), setup, commands, 3000)
    # THEN they agree at every step, and both limits were really active
    stroke, vmax = ref.config.arm_stroke_m, ref.config.arm_rate_max_mps
    xs = np.array([h[1] for h in history])
    vxs = np.array([h[2] for h in history])
    ys = np.array([h[3] for h in history])
    vys = np.array([h[4] for h in history])
    assert np.sum(np.abs(vxs) == vmax) > 50 and np.sum(np.abs(vys) == vmax) > 50
    assert np.sum(np.abs(xs) == stroke) > 50 and np.sum(np.abs(ys) == stroke) > 50


def test_ground_takeoff_and_landing():
    # GIVEN both backends at rest on the ground, heading 30 deg
    def setup(p):
        p.reset((0.0, 0.0, 0.0), yaw_rad=math.radians(30.0))

    # WHEN they take off at 110 % hover speed (slightly uneven, arms offset), climb for 1.2 s, then
    # cut the rotors, fall and land tilted, and sit for a second
    def commands(k, _):
        if k < 1200:
            return (1.1 * W_H + 1.0, 1.1 * W_H, 1.1 * W_H - 1.0, 1.1 * W_H), (0.01, -0.02)
        if k < 1500:
            return (0.7 * W_H, 0.72 * W_H, 0.7 * W_H, 0.68 * W_H), (0.01, -0.02)
        return (0.0,) * 4, (0.0, 0.0)

    ref, fast, history = _run("takeoff and landing", PlantConfig(), setup, commands, 4000)
    # THEN they agree at every step; it left the ground, came back and rests on it
    grounded = [h[0] for h in history]
    assert not all(grounded)
    first_air = grounded.index(False)
    assert any(grounded[first_air:])
    assert ref.on_ground and fast.on_ground
    assert fast.vehicle_state().position_ned_m[2] == pytest.approx(0.0, abs=1e-9)


def test_state_edited_between_steps_is_used():
    # GIVEN both backends in flight
    ref, fast = _pair(PlantConfig(ground_enabled=False))
    worst = [0.0, 0.0]
    for p in (ref, fast):
        p.reset((0.0, 0.0, -20.0), rotor_speed_radps=(W_H,) * 4)
        p.set_actuators((W_H + 3.0, W_H, W_H, W_H), (0.02, 0.0))
    for k in range(600):
        # WHEN the state list is edited in place, replaced, or the plant reset, between steps
        for p in (ref, fast):
            if k == 100:
                p.state[11] += 0.5
            elif k == 200:
                p.state = tuple(p.state)
            elif k == 300:
                p.reset((5.0, 0.0, -30.0), roll_rad=0.2, rate_frd_radps=(0.0, 1.0, 0.0),
                        rotor_speed_radps=(W_H,) * 4, arm_displacement_m=(-0.02, 0.03))
            p.step()
        # THEN the kernel starts from the edited state just as the reference does
        _compare(ref, fast, worst)
    assert worst[0] == 0.0 or worst[1] < RTOL


# ----------------------------------------------------------------------------- the derivative itself
def test_derivative_kernel_matches_reference_closure():
    # GIVEN random states (including arm rates at and beyond the slew limit) and rotor speeds
    rng = np.random.default_rng(7)
    for flag in (False, True):
        plant = Plant(PlantConfig(ground_enabled=False, moving_mass_terms=flag, backend="numba"))
        vmax = plant.config.arm_rate_max_mps
        buf = plant._k_buf
        for trial in range(200):
            s = rng.normal(size=17)
            s[6:10] /= np.linalg.norm(s[6:10])
            s[13] *= 0.03
            s[15] *= 0.03
            if trial % 4 == 0:
                s[14] = vmax * (1 if trial % 8 == 0 else -1)
                s[16] = -s[14]
            r = rng.uniform(0.0, 264.0, size=4)
            cmd = rng.uniform(-0.06, 0.06, size=2)
            plant._arm_cmd_cell[:] = cmd.tolist()
            # WHEN both derivatives are evaluated
            expected = plant._derivative(s.tolist(), *r.tolist())
            out = np.zeros(17)
            plant_kernel.derivative(s, *r, *cmd, buf, flag, out)
            # THEN they agree
            np.testing.assert_allclose(out, expected, rtol=RTOL, atol=ATOL)


# ----------------------------------------------------------------------------- backend selection
def test_auto_picks_numba_and_python_forces_python():
    assert plant_kernel.NUMBA_AVAILABLE
    assert PlantConfig().backend == "auto"
    assert Plant().backend == "numba"
    assert Plant(PlantConfig(backend="auto")).backend == "numba"
    assert Plant(PlantConfig(backend="numba")).backend == "numba"
    assert Plant(PlantConfig(backend="python")).backend == "python"
    with pytest.raises(ValueError, match="backend"):
        PlantConfig(backend="cython")


def test_from_params_passes_the_backend():
    from firmware_sim.emulator_params import default_store
    values = default_store().values()
    assert Plant(PlantConfig.from_params(values)).backend == "numba"
    assert Plant(PlantConfig.from_params(values, backend="python")).backend == "python"


def test_without_numba_auto_falls_back_and_numba_raises(monkeypatch):
    # GIVEN numba reported missing
    monkeypatch.setattr(plant_kernel, "NUMBA_AVAILABLE", False)
    # THEN "auto" gives the Python step and "numba" a clear error
    assert Plant().backend == "python"
    with pytest.raises(RuntimeError, match="needs numba"):
        Plant(PlantConfig(backend="numba"))


def test_kernel_module_imports_without_numba():
    # GIVEN a fresh interpreter in which `import numba` fails
    code = ("import sys; sys.modules['numba'] = None\n"
            "from firmware_sim.sim import plant_kernel\n"
            "from firmware_sim.sim.plant import Plant, PlantConfig\n"
            "assert plant_kernel.NUMBA_AVAILABLE is False\n"
            "p = Plant(); p.step(); assert p.backend == 'python'\n"
            "try:\n    Plant(PlantConfig(backend='numba'))\nexcept RuntimeError as e:\n    print('ok', e)\n")
    # WHEN the kernel module and a plant are used there
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    # THEN nothing breaks: auto runs the Python step, and asking for numba says what is missing
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok") and "pip install" in result.stdout


# ----------------------------------------------------------------------------- multi-step advances
def _compare_all(ref: Plant, fast: Plant, worst: list[float]) -> None:
    """Every truth output (read by the kernel first: reading `state` makes a Python copy, which
    the reference code reads), then `_compare` and the ground's summed impulses."""
    b, a = fast.truth(), ref.truth()
    _compare(ref, fast, worst)
    np.testing.assert_allclose(fast.contact_dv_total_ned, ref.contact_dv_total_ned, rtol=RTOL, atol=ATOL)
    assert (a[0], a[5]) == (b[0], b[5])
    for x, y in zip((a[1], a[3]), (b[1], b[3])):
        _assert_close_fields(y, x)
    np.testing.assert_allclose(b[2] + b[4] + b[6], a[2] + a[4] + a[6], rtol=RTOL, atol=ATOL)


def _flight_command(k: int):
    """Take off (uneven rotors, arms offset), climb, cut to a descent and land tilted, rest,
    then lift off again: the ground's every branch."""
    if k < 1000:
        return (1.1 * W_H + 1.0, 1.1 * W_H, 1.1 * W_H - 1.0, 1.1 * W_H), (0.01, -0.02)
    if k < 1300:
        return (0.7 * W_H, 0.72 * W_H, 0.7 * W_H, 0.68 * W_H), (0.02, -0.02)
    if k < 2600:
        return (0.3 * W_H,) * 4, (0.0, 0.0)
    return (1.05 * W_H, W_H, 1.05 * W_H, W_H), (-0.01, 0.03)


@pytest.mark.parametrize("moving_mass_terms", [False, True])
def test_multi_step_advances_agree_through_takeoff_flight_touchdown_and_rest(moving_mass_terms):
    # GIVEN both backends at rest on the ground, heading 30 deg
    ref, fast = _pair(PlantConfig(moving_mass_terms=moving_mass_terms))
    for p in (ref, fast):
        p.reset((0.0, 0.0, 0.0), yaw_rad=math.radians(30.0))
    worst = [0.0, 0.0]
    rng = np.random.default_rng(3)
    grounded, k = [], 0
    # WHEN both advance in chunks of 1 to 9 steps (the kernel: one call each), a new command
    # latched before each chunk, through take-off, flight, touchdown, rest and a second take-off
    while k < 3200:
        steps = int(rng.integers(1, 10))
        rotors, arms = _flight_command(k)
        for p in (ref, fast):
            p.set_actuators(rotors, arms)
            p.advance(steps)
        k += steps
        # THEN they agree after every advance, the ground's impulses and truth outputs included
        _compare_all(ref, fast, worst)
        grounded.append(fast.on_ground)
    # and every phase really happened: off the ground, back on it, resting, off again
    first_air = grounded.index(False)
    landed = grounded.index(True, first_air)
    assert grounded[landed:landed + 50] == [True] * 50
    assert not grounded[-1]
    assert fast.contact_dv_total_ned[2] < -1.0  # touchdown and resting: many impulses up
    print(f"\nadvances, moving_mass_terms={moving_mass_terms}: max |python - numba| = {worst[0]:.3g}")


def test_ground_contact_kernel_matches_reference():
    # GIVEN random states near the ground (some above 1 m, some above the plane, some in it, with
    # thrust below and above the weight) in both backends
    ref, fast = _pair(PlantConfig())
    rng = np.random.default_rng(11)
    branches = {"high": 0, "clear": 0, "lifting": 0, "settled": 0}
    for trial in range(400):
        s = rng.normal(size=17) * 0.3
        s[2] = rng.uniform(-1.3, -1.0) if trial % 5 == 0 else rng.uniform(-0.2, 0.2)
        s[6:10] = [1.0, *rng.normal(size=3) * 0.15]
        s[6:10] /= np.linalg.norm(s[6:10])
        s[13] *= 0.1
        s[15] *= 0.1
        rotors = rng.uniform(0.6 * W_H, 1.3 * W_H, size=4).tolist()
        dv = rng.normal(size=3).tolist()
        for p in (ref, fast):
            p.state, p.rotors = s.tolist(), list(rotors)
            p.contact_dv_total_ned[:] = dv
            p.on_ground = None
        # WHEN the ground acts once
        ref._ground_contact()
        fast._sync_kernel()
        on_ground = plant_kernel.ground_contact(fast._k_buf)
        # THEN the kernel's state, impulses and flag are the reference's
        np.testing.assert_allclose(fast._k_state, ref.state, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(fast._k_contact_dv, ref.contact_dv_total_ned, rtol=RTOL, atol=ATOL)
        assert on_ground is (ref.on_ground is True)
        if s[2] < -1.0:
            branches["high"] += 1
        elif ref.contact_dv_total_ned == dv and ref.state == s.tolist():
            branches["clear"] += 1
        else:
            branches["settled" if on_ground else "lifting"] += 1
    assert min(branches.values()) > 20, branches


def test_outputs_kernel_matches_reference():
    # GIVEN random states, rotor speeds and ground impulses (arms off-centre and moving)
    ref, fast = _pair(PlantConfig(ground_enabled=False))
    rng = np.random.default_rng(5)
    for _ in range(200):
        s = rng.normal(size=17)
        s[6:10] /= np.linalg.norm(s[6:10])
        s[13] *= 0.05
        s[15] *= 0.05
        rotors = rng.uniform(0.0, 264.0, size=4).tolist()
        dv = rng.normal(size=3).tolist()
        for p in (ref, fast):
            p.state, p.rotors = s.tolist(), list(rotors)
            p.contact_dv_total_ned[:] = dv
        # WHEN both read the truth (the kernel from its buffer)
        fast._sync_kernel()
        expected, got = ref._outputs_reference(), plant_kernel.outputs(fast._k_buf)
        # THEN the compiled read is the reference's
        assert len(got) == plant_kernel.OUTPUT_SIZE and all(type(v) is float for v in got)
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


def test_python_copies_of_the_state_are_written_back_before_the_kernel_runs():
    # GIVEN both backends in flight, advanced in chunks
    ref, fast = _pair(PlantConfig(ground_enabled=False))
    worst = [0.0, 0.0]
    for p in (ref, fast):
        p.reset((0.0, 0.0, -20.0), rotor_speed_radps=(W_H,) * 4)
        p.set_actuators((W_H + 3.0, W_H, W_H, W_H), (0.02, 0.0))
    for k in range(200):
        for p in (ref, fast):
            # WHEN the truth is read, then the state, then the truth again (now from the Python copy),
            # and only then the copy is edited in place; or the rotors replaced; or the state replaced
            p.truth()
            s = p.state
            p.truth()
            if k == 50:
                s[11] += 0.5
            elif k == 100:
                p.rotors = [W_H + 20.0, W_H, W_H, W_H]
            elif k == 150:
                p.state = tuple(s[:12]) + (0.3,) + tuple(s[13:])
            p.advance(3)
        # THEN the kernel starts from the edited values just as the reference does
        _compare_all(ref, fast, worst)
    assert fast.state[12] != 0.0


def test_advance_runs_no_compilation():
    # GIVEN a numba plant (its construction warmed the kernel up)
    plant = Plant(PlantConfig(backend="numba"))
    compiled = (plant_kernel.advance.signatures, plant_kernel.outputs.signatures)
    assert all(len(sigs) >= 1 for sigs in compiled)
    # WHEN it advances by various step counts and is read
    for steps in (1, 4, 50):
        plant.set_actuators((W_H,) * 4, (0.01, 0.0))
        plant.advance(steps)
        plant.truth()
    # THEN nothing new was compiled
    assert (plant_kernel.advance.signatures, plant_kernel.outputs.signatures) == compiled
