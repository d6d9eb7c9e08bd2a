"""The EKF's compiled backend (slidequad_fc.estimator_kernel.CompiledEstimator) against the reference.

The kernels repeat the reference's scalar code in its floating-point order, but the matrix
arithmetic runs as loops where the reference calls BLAS, which sums in another order: the backends
agree to rounding, not to the last bit. Measured on the flights below: the states within 7e-15,
the covariance within 1.6e-14 of sd_i sd_j; the tolerances leave a factor of sixty.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest


pytest.importorskip("numba", reason="numba is not installed: the compiled estimator backend is not available "
                                    "(pip install 'numba>=0.59', the 'fast' extra)")

from firmware_sim.runtime.pacing import LOCKSTEP  # noqa: E402
from firmware_sim.sitl import Sitl, SitlConfig  # noqa: E402
from firmware_sim.sim.sensors import SensorSuite  # noqa: E402
from slidequad_fc import estimator as ekf  # noqa: E402
from slidequad_fc import estimator_kernel as kernel  # noqa: E402
from slidequad_fc.atmosphere import altitude_from_pressure_m, pressure_from_altitude_pa  # noqa: E402
from slidequad_fc.estimator import Estimator  # noqa: E402
from slidequad_fc.messages import SensorMag, TrajectorySetpoint  # noqa: E402
from slidequad_fc.trajectories import FigureEight  # noqa: E402
from tests.fc.estimator_flights import (EKF_DEFAULTS, HOME, SENSOR_DEFAULTS, THRUST_MPS2, accelerating, fly,  # noqa: E402
                            shift_east, starting_at, wrong_start)

STATE_ATOL = 5e-13       # m, m/s, rad, rad/s: the estimate's values are of order one
COVARIANCE_RTOL = 1e-12  # of sd_i sd_j
STATUS_RTOL = 1e-9       # test ratios and accuracies: from the covariance, filtered
N = ekf.N_STATES


@pytest.fixture(scope="module")
def flight_events():
    # on the ground, take-off, 6 s of hover, one lap of the figure-eight (T = 20 s)
    return fly(6.0, laps=1)["default"].events


class _Recorder:
    """Stands in for the firmware's estimator: records each call, then makes it."""

    def __init__(self, estimator: Estimator, calls: list):
        self._estimator, self._calls = estimator, calls

    def __getattr__(self, name):
        method = getattr(self._estimator, name)
        if name not in ("update_imu", "fuse_gps", "fuse_baro", "fuse_mag", "state", "status"):
            return method

        def recorded(argument):
            self._calls.append((name, argument))
            return method(argument)
        return recorded


@pytest.fixture(scope="module")
def firmware_calls():
    """The calls of the firmware's own estimator task (update_imu, the fusions of new samples,
    state: 250 Hz; status: 25 Hz) on a closed-loop lockstep flight: 3 s on the ground, armed,
    4 s climbing to 1 m, then the figure-eight to 32 s."""
    calls = []
    trajectory = FigureEight()
    with Sitl(SitlConfig(timing=LOCKSTEP, seed=1)) as sitl:
        sitl.firmware.estimator = _Recorder(sitl.firmware.estimator, calls)
        sitl.run_for(3.0)
        armed_us = sitl.now_us()

        def setpoint(now_us, state):
            flying_s = (now_us - armed_us) * 1e-6
            if flying_s < 4.0:
                return TrajectorySetpoint(now_us, (0.3, 0.0, -1.0))
            return trajectory.setpoint(flying_s - 4.0, now_us)
        sitl.firmware.setpoint_source = setpoint
        assert sitl.firmware.arm(sitl.now_us()).accepted
        sitl.run_for(29.0)
    return calls


def _with_lasting_faults(calls, from_us: int = 15_000_000):
    """From `from_us` on: every fix 20 m east and 30 m up, the baro 30 m up with it, the
    magnetometer's field turned 60 deg about body z. Each is gated out, then reset after EKF_RESET_S."""
    c, s = math.cos(math.radians(60.0)), math.sin(math.radians(60.0))
    out = []
    for name, m in calls:
        if name in ("fuse_gps", "fuse_baro", "fuse_mag") and m.timestamp_us >= from_us:
            if name == "fuse_gps":
                m = replace(shift_east(m, 20.0), alt_amsl_m=m.alt_amsl_m + 30.0)
            elif name == "fuse_baro":
                m = replace(m, pressure_pa=pressure_from_altitude_pa(altitude_from_pressure_m(m.pressure_pa) + 30.0))
            else:
                x, y, z = m.field_frd_gauss
                m = SensorMag(m.timestamp_us, (c * x + s * y, -s * x + c * y, z))
        out.append((name, m))
    return out


def _assert_same_status(a, b) -> None:
    """The flags equal; the test ratios and accuracies equal to rounding, or both NaN."""
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, float):
            # (abs: a ratio is a fraction of its gate, and one far inside a wide gate, 3e-5 of the 30 SD
            # velocity gate, carries its innovation's rounding at 1e-9 relative)
            assert (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y, rel=STATUS_RTOL, abs=1e-12), field.name
        else:
            assert x == y, field.name


def _state_values(state) -> np.ndarray:
    return np.array((*state.position_ned_m, *state.velocity_ned_mps, *state.q, *state.rate_frd_radps,
                     state.roll_rad, state.pitch_rad, state.yaw_rad))


def _covariance_difference(a: Estimator, b: Estimator) -> float:
    """The largest |P_a - P_b| in units of sd_i sd_j (of a)."""
    sd = np.sqrt(np.maximum(np.diag(a._P), 0.0))
    scale = np.outer(sd, sd)
    scaled = np.abs(a._P - b._P)[scale > 0] / scale[scale > 0]
    return float(scaled.max()) if scaled.size else 0.0


def _both(params=EKF_DEFAULTS, **estimator_args) -> tuple[Estimator, Estimator]:
    ref = Estimator(params, HOME, backend="python", **estimator_args)
    fast = Estimator(params, HOME, backend="numba", **estimator_args)
    assert (ref.backend, fast.backend) == ("python", "numba")
    assert type(fast) is kernel.CompiledEstimator and isinstance(fast, Estimator)
    return ref, fast


def _replay_calls(calls, params=EKF_DEFAULTS) -> tuple[float, float, Estimator, list]:
    """Make the same calls on a reference and a compiled estimator; compare every state and
    status they return, and the covariance and biases (and the height reference and height
    sensor biases) at every status call. Returns (worst state difference, worst scaled
    covariance difference, the reference, its statuses)."""
    ref, fast = _both(params)
    worst_state = worst_p = 0.0
    statuses = []
    for name, argument in calls:
        a, b = getattr(ref, name)(argument), getattr(fast, name)(argument)
        if name == "state":
            assert a.timestamp_us == b.timestamp_us
            worst_state = max(worst_state, float(np.abs(_state_values(a) - _state_values(b)).max()))
        elif name == "status":
            _assert_same_status(a, b)
            statuses.append(a)
            (gyro_a, accel_a), (gyro_b, accel_b) = ref.bias_estimates(), fast.bias_estimates()
            worst_state = max(worst_state, abs(accel_a - accel_b), *(abs(x - y) for x, y in zip(gyro_a, gyro_b)))
            worst_p = max(worst_p, _covariance_difference(ref, fast))
            assert ref.height_reference == fast.height_reference
            worst_state = max(worst_state,
                              *(abs(ref.height_bias_m(h) - fast.height_bias_m(h)) for h in ekf.HEIGHT_SENSORS))
    return worst_state, worst_p, ref, statuses


def _replay_events(events, edit=None, **estimator_args) -> tuple[float, float, Estimator, Estimator]:
    """Feed recorded sensor messages to both backends; after each one compare the states at
    the last IMU sample and 1.5 ms later (carried forward), and at each truth message the
    status, biases and covariance. Returns (worst state difference, worst scaled covariance
    difference, the reference, the compiled estimator)."""
    ref, fast = _both(**estimator_args)
    calls = [{"imu": e.update_imu, "gps": e.fuse_gps, "baro": e.fuse_baro, "mag": e.fuse_mag} for e in (ref, fast)]
    worst_state = worst_p = 0.0
    last_imu_us = 0
    for kind, message in events:
        if kind == "truth":
            t = message.timestamp_us
            _assert_same_status(ref.status(t), fast.status(t))
            (gyro_a, accel_a), (gyro_b, accel_b) = ref.bias_estimates(), fast.bias_estimates()
            worst_state = max(worst_state, abs(accel_a - accel_b), *(abs(x - y) for x, y in zip(gyro_a, gyro_b)))
            worst_p = max(worst_p, _covariance_difference(ref, fast))
            continue
        if edit is not None:
            message = edit(kind, message)
        if kind == "imu":
            last_imu_us = message.timestamp_us
        for fuse in calls:
            fuse[kind](message)
        for t in (last_imu_us, last_imu_us + 1500):
            difference = np.abs(_state_values(ref.state(t)) - _state_values(fast.state(t)))
            worst_state = max(worst_state, float(difference.max()))
    return worst_state, worst_p, ref, fast


def test_backends_agree_on_the_firmwares_calls_through_a_flight(firmware_calls):
    # GIVEN the firmware's own calls, at its rates, through alignment, arming, take-off and the
    # figure-eight (every fusion, every state and status the firmware asked for)
    worst_state, worst_p, ref, statuses = _replay_calls(firmware_calls)
    # THEN the compiled backend returns what the reference returns, to rounding, all the way
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    last_status_us = next(t for name, t in reversed(firmware_calls) if name == "status")
    assert ref.status(last_status_us).position_valid  # a healthy filter was compared
    # ... with its test ratios (NaN only until the fix after the one that set the position)
    ratios = [s.pos_horiz_ratio for s in statuses if s.position_valid]
    measured = ratios[next(k for k, r in enumerate(ratios) if not math.isnan(r)):]
    assert not any(map(math.isnan, measured)) and max(measured) < 0.5


def test_backends_agree_through_gps_baro_and_yaw_resets(firmware_calls):
    # GIVEN the same calls with lasting faults of the fixes, the baro and the magnetometer from 15 s
    faulty = _with_lasting_faults(firmware_calls)
    worst_state, worst_p, ref, statuses = _replay_calls(faulty)
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    # (the test ratios compared include the rejections: past the gate, with the glitch flag)
    assert any(s.gps_glitch and s.pos_horiz_ratio > 1.0 and s.pos_vert_ratio > 1.0 and s.mag_ratio > 1.0
               for s in statuses)
    # (the resets did happen: the estimate sits on the faulty sensors at the end)
    last_state_us = next(t for name, t in reversed(faulty) if name == "state")
    honest = Estimator(EKF_DEFAULTS, HOME, backend="python")
    for name, argument in firmware_calls:
        getattr(honest, name)(argument)
    faulty_state, honest_state = ref.state(last_state_us), honest.state(last_state_us)
    assert faulty_state.position_ned_m[1] - honest_state.position_ned_m[1] == pytest.approx(20.0, abs=0.5)
    assert faulty_state.position_ned_m[2] - honest_state.position_ned_m[2] == pytest.approx(-30.0, abs=0.5)
    assert abs(math.remainder(faulty_state.yaw_rad - honest_state.yaw_rad, math.tau)) > math.radians(50.0)


def test_backends_agree_through_height_reference_starts_fallbacks_biases_and_a_live_switch(firmware_calls):
    # GIVEN the firmware's calls with the baro as height reference (the first fix's altitude taken
    # as the GPS's bias), every fix 6 m high from 12 s, EKF2_HGT_REF set to 1 at 16 s (the GPS the
    # reference while it is rejected: at 17 s the height falls back to the baro, the GPS re-biased),
    # the baro drifting up at 0.3 m/s from 18 to 21 s (the reference: the GPS's bias learns it),
    # then 5 m higher (rejected: at 26 s the height falls back to the GPS, the baro re-biased), and
    # EKF2_HGT_REF back to 0 at 29 s (the baro the reference again, with its bias)
    baro_ref = {**EKF_DEFAULTS, "EKF2_HGT_REF": 0.0}
    calls, switches = [], [(16_000_000, 1.0), (29_000_000, 0.0)]
    for name, m in firmware_calls:
        if name == "fuse_gps" and m.timestamp_us >= 12_000_000:
            m = replace(m, alt_amsl_m=m.alt_amsl_m + 6.0)
        elif name == "fuse_baro" and m.timestamp_us >= 18_000_000:
            t_s = m.timestamp_us * 1e-6
            up_m = 0.3 * (min(t_s, 21.0) - 18.0) + (5.0 if t_s >= 21.0 else 0.0)
            m = replace(m, pressure_pa=pressure_from_altitude_pa(altitude_from_pressure_m(m.pressure_pa) + up_m))
        elif name == "status" and switches and m >= switches[0][0]:
            calls.append(("set_params", {**EKF_DEFAULTS, "EKF2_HGT_REF": switches.pop(0)[1]}))
        calls.append((name, m))
    assert not switches
    worst_state, worst_p, ref, _ = _replay_calls(calls, baro_ref)
    # THEN the compiled backend follows the reference through all of it, to rounding
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    # (the branches were taken: both sensors carried off by their faults, the baro the reference)
    assert -6.5 < ref.height_bias_m("gps_vertical") < -4.5 and ref.height_bias_m("baro") == pytest.approx(-5.0, abs=0.5)
    assert ref.height_reference == "baro"


def test_backends_agree_on_recorded_sensors_between_and_on_the_imu_ticks(flight_events):
    # GIVEN a recorded flight: alignment, the first fix, hover, the figure-eight (all fusions)
    worst_state, worst_p, ref, _ = _replay_events(flight_events)
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    assert ref.status(flight_events[-1][1].timestamp_us).position_valid


def test_backends_agree_through_a_yaw_reset_after_a_wrong_start(flight_events):
    # GIVEN a filter switched on in flight 40 deg off in heading and over-confident: the
    # magnetometer is gated out until its states are reset to it
    events = starting_at(flight_events, 12.0)
    worst_state, worst_p, ref, _ = _replay_events(events, initial_attitude=wrong_start(events))
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    last_truth = next(m for k, m in reversed(events) if k == "truth")
    assert abs(ref.state(last_truth.timestamp_us).yaw_rad - last_truth.yaw_rad) < math.radians(2.0)


def test_a_fast_imu_grows_the_history_and_repeated_samples_are_ignored():
    # GIVEN a 4 kHz IMU (2001 past states in the 0.5 s history: more than the initial rows), GPS
    # 100 ms late, and every tenth sample delivered twice and one stale sample after it
    quiet = {name: 0.0 for name in SENSOR_DEFAULTS if name != "SIM_GPS_LAG_MS"}
    suite = SensorSuite({**SENSOR_DEFAULTS, **quiet}, HOME, 1)
    events, previous = [], None
    for t_us in range(0, 2_000_001, 250):
        truth = accelerating(t_us)
        sample = suite.imu.sample(truth, (0.0, 0.0, -THRUST_MPS2), t_us)
        events.append(("imu", sample))
        if t_us % 2500 == 0 and previous is not None:
            events += [("imu", sample), ("imu", previous)]
        previous = sample
        if t_us % 20_000 == 0:
            events += [("baro", suite.baro.sample(truth, t_us)), ("mag", suite.mag.sample(truth, t_us))]
        if t_us % 100_000 == 0:
            fix = suite.gps.sample(truth, t_us)
            if fix is not None:
                events.append(("gps", fix))
        if t_us % 20_000 == 0:
            events.append(("truth", truth))
    worst_state, worst_p, ref, fast = _replay_events(events, initial_attitude=accelerating(0).q)
    assert worst_state < STATE_ATOL and worst_p < COVARIANCE_RTOL
    # (the history did outgrow its initial rows, and kept what the reference's deque keeps)
    assert len(ref._history) == 2001
    assert fast._history.shape[0] > kernel.HISTORY_ROWS
    start, end = fast._x[kernel.X_HISTORY_START], fast._x[kernel.X_HISTORY_END]
    assert end - start == 2001


def test_no_kernel_compiles_after_the_warm_up(flight_events):
    # GIVEN the kernels warmed up by the first estimator, then a whole flight
    _replay_events(starting_at(flight_events, 20.0))
    # THEN each kernel still has the one compiled signature of the warm-up
    assert all(len(k.signatures) == 1 for k in kernel.KERNELS), [k.signatures for k in kernel.KERNELS]


def test_the_kernels_layouts_are_the_reference_ones():
    assert (kernel.ATT, kernel.VEL, kernel.POS, kernel.GYRO_BIAS, kernel.ACCEL_BIAS_Z, kernel.N_STATES) == \
        (ekf.ATT, ekf.VEL, ekf.POS, ekf.GYRO_BIAS, ekf.ACCEL_BIAS_Z, ekf.N_STATES)
    assert kernel.HEADING_STATES.tolist() == ekf.HEADING_STATES
    assert np.array_equal(kernel.F_ROWS, ekf._F_ROWS) and np.array_equal(kernel.F_COLS, ekf._F_COLS)
    assert (kernel.RATIO_GPS_VELOCITY, kernel.RATIO_GPS_HORIZONTAL, kernel.RATIO_GPS_VERTICAL, kernel.RATIO_BARO,
            kernel.RATIO_MAG, kernel.N_RATIOS) == (ekf.RATIO_GPS_VELOCITY, ekf.RATIO_GPS_HORIZONTAL,
                                                   ekf.RATIO_GPS_VERTICAL, ekf.RATIO_BARO, ekf.RATIO_MAG,
                                                   ekf.N_RATIOS)


# ----------------------------------------------------------------------------- each matrix kernel alone
def _random_covariance(rng) -> np.ndarray:
    a = rng.standard_normal((N, N)) * rng.uniform(0.01, 3.0, N)
    return a @ a.T + np.diag(rng.uniform(1e-6, 1.0, N))


@pytest.mark.slow
def test_prediction_kernel_matches_the_dense_product():
    rng = np.random.default_rng(1)
    for _ in range(20):
        P = _random_covariance(rng)
        f = rng.standard_normal(ekf._F_INDEX.size)
        F = np.eye(N)
        F.flat[ekf._F_INDEX] = f
        q = rng.uniform(0.0, 1e-3, N)
        expected = F @ P @ F.T + np.diag(q)
        kernel.predict_covariance(P, kernel.F_ROWS, kernel.F_COLS, f, q, np.empty((N, N)))
        np.testing.assert_allclose(P, 0.5 * (expected + expected.T), rtol=1e-13, atol=1e-13 * np.abs(expected).max())
        assert np.array_equal(P, P.T)


@pytest.mark.parametrize("indices", [(8,), (6, 7), (3, 4, 5), (3, 4, 5, 8), (3, 4, 5, 6, 7, 8), (0, 9, 12)])
def test_direct_update_kernel_matches_the_kalman_formula(indices):
    rng = np.random.default_rng(len(indices))
    P = _random_covariance(rng)
    innovations, variances = rng.standard_normal(len(indices)), rng.uniform(0.01, 1.0, len(indices))
    H = np.eye(N)[list(indices)]
    gain = P @ H.T @ np.linalg.inv(H @ P @ H.T + np.diag(variances))
    expected_P, expected_dx = P - gain @ H @ P, gain @ innovations
    dx = np.empty(N)
    kernel.update_direct(P, np.array(indices), innovations, variances, dx)
    np.testing.assert_allclose(P, expected_P, rtol=1e-11, atol=1e-13 * np.abs(expected_P).max())
    np.testing.assert_allclose(dx, expected_dx, rtol=1e-11, atol=1e-13 * np.abs(expected_dx).max())


def test_restricted_update_kernels_match_the_joseph_form():
    rng = np.random.default_rng(7)
    P = _random_covariance(rng)
    h = np.zeros(N)
    h[:3] = rng.standard_normal(3)
    ph = np.empty(N)
    s = kernel.project(P, h, ph) + 0.01
    assert s == pytest.approx(h @ P @ h + 0.01, rel=1e-13)
    gain = np.zeros(N)
    gain[ekf.HEADING_STATES] = (P @ h)[ekf.HEADING_STATES] / s
    joseph = (np.eye(N) - np.outer(gain, h)) @ P @ (np.eye(N) - np.outer(gain, h)).T + 0.01 * np.outer(gain, gain)
    dx = np.empty(N)
    kernel.update_restricted(P, ph, s, kernel.HEADING_STATES, 0.3, dx)
    np.testing.assert_allclose(P, joseph, rtol=1e-11, atol=1e-13 * np.abs(joseph).max())
    np.testing.assert_allclose(dx, 0.3 * gain, rtol=1e-13)


# ----------------------------------------------------------------------------- choosing the backend
def test_auto_picks_numba_and_python_forces_the_reference():
    assert Estimator(EKF_DEFAULTS, HOME).backend == "numba"
    assert type(Estimator(EKF_DEFAULTS, HOME, backend="python")) is Estimator
    assert Estimator(EKF_DEFAULTS, HOME, backend="python").backend == "python"
    with pytest.raises(ValueError, match="backend"):
        Estimator(EKF_DEFAULTS, HOME, backend="fortran")


def test_without_numba_auto_falls_back_and_numba_raises(monkeypatch):
    monkeypatch.setattr(kernel, "NUMBA_AVAILABLE", False)
    assert Estimator(EKF_DEFAULTS, HOME).backend == "python"
    with pytest.raises(RuntimeError, match="needs numba"):
        Estimator(EKF_DEFAULTS, HOME, backend="numba")


def test_kernel_module_imports_without_numba():
    # GIVEN a fresh interpreter in which `import numba` fails
    code = ("import sys; sys.modules['numba'] = None\n"
            "from slidequad_fc import estimator_kernel\n"
            "from slidequad_fc.estimator import Estimator, PARAMS\n"
            "from slidequad_fc.geodesy import GeodeticPoint\n"
            "from slidequad_fc.params import ParamStore\n"
            "assert estimator_kernel.NUMBA_AVAILABLE is False\n"
            "values, home = ParamStore(PARAMS).values(), GeodeticPoint(47.4, 8.5, 488.0)\n"
            "assert Estimator(values, home).backend == 'python'\n"
            "try:\n    Estimator(values, home, backend='numba')\nexcept RuntimeError as e:\n    print('ok', e)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    # THEN the estimator runs the numpy reference, and asking for numba says what is missing
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok") and "pip install" in result.stdout
