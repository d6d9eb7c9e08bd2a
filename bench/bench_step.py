"""Microseconds per 1 kHz plant + controller step, and per 4 ms firmware cycle of the simulated world.

    python bench/bench_step.py [--steps N] [--repeats R] [--backend {both,python,numba}]

Prints the median over R repeats (and the spread) for: the plant alone (the original case, which
ends up in ground contact, and one that stays in free flight), and the plant with the cascade at
its loop rates in hover and along the figure-eight, for the pure-Python plant and
the numba kernel (firmware_sim.sim.plant_kernel), with the speed-up of the plant backend. The loop
rates are the task table's, imported from firmware_sim.runtime.firmware (mass properties and
position at POSITION_RATE_HZ, attitude at ATTITUDE_RATE_HZ, arms at ARM_RATE_HZ, the plant at
BASE_RATE_HZ), and the loops run in the table's order within a tick.
Then, per firmware cycle (one IMU period, N / steps-per-cycle cycles), what the world costs the
firmware's IMU task: the plant advanced to the next IMU release through the HAL, the accelerometer
reader's truth sample, and the IMU model, in hover and resting on the ground. Prints the load
average at the start and at the end.
"""

from __future__ import annotations

import argparse
import statistics
import time

from firmware_sim.emulator_params import default_store
from firmware_sim.runtime.firmware import ARM_RATE_HZ, ATTITUDE_RATE_HZ, BASE_RATE_HZ, POSITION_RATE_HZ
from firmware_sim.sim.hal import Hal
from firmware_sim.sim.imu_truth import ImuReader
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.sim.sensors import SensorSuite
from slidequad_fc.airframe import Airframe
from slidequad_fc.cascade import Cascade
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.messages import ActuatorCommand, TrajectorySetpoint
from slidequad_fc.trajectories import FigureEight

# the firmware's loop periods, from its task table (firmware_sim.runtime.firmware)
US_PER_S = 1_000_000
ATTITUDE_PERIOD_US = US_PER_S // ATTITUDE_RATE_HZ
ARM_PERIOD_US = US_PER_S // ARM_RATE_HZ
POSITION_PERIOD_US = US_PER_S // POSITION_RATE_HZ  # mass properties run at this rate too
STEP_US = US_PER_S // BASE_RATE_HZ
CYCLE_STEPS = BASE_RATE_HZ // ATTITUDE_RATE_HZ  # plant steps per firmware cycle (one IMU period)


def _time_plant(steps: int, backend: str, ground: bool = True) -> float:
    plant = Plant(PlantConfig(backend=backend, ground_enabled=ground))
    w_h = plant.hover_speed_radps()
    plant.reset((0.0, 0.0, -5.0), rotor_speed_radps=(w_h,) * 4)
    plant.set_actuators((w_h * 1.01, w_h, w_h * 0.99, w_h), (0.01, -0.01))
    start = time.perf_counter()
    for _ in range(steps):
        plant.step()
    return (time.perf_counter() - start) / steps * 1e6


def _time_flight(steps: int, figure_eight: bool, backend: str) -> float:
    """The plant and the cascade alone, at the firmware's loop rates, on truth: the cost of the
    algorithms without the runtime around them (bench_runtime.py times the whole stack)."""
    values = default_store().values()
    airframe = Airframe.from_geometry()
    plant = Plant(PlantConfig.from_params(values, airframe=airframe, backend=backend))
    cascade = Cascade(values, airframe)
    trajectory = FigureEight()
    start_point = trajectory.setpoint(0.0, 0).position_ned_m
    plant.reset(start_point, rotor_speed_radps=(plant.hover_speed_radps(),) * 4)
    setpoint = TrajectorySetpoint(0, start_point)
    start = time.perf_counter()
    for _ in range(steps):
        now_us = plant.time_us
        # the tasks due at this tick, in the table's priority order: mass properties, position,
        # attitude, arms (one truth state for all of them, as the estimator publishes one per tick)
        due_position = now_us % POSITION_PERIOD_US == 0
        due_attitude = now_us % ATTITUDE_PERIOD_US == 0
        due_arms = now_us % ARM_PERIOD_US == 0
        if due_position or due_attitude or due_arms:
            state = plant.vehicle_state()
            if due_position:
                if figure_eight:
                    setpoint = trajectory.setpoint(now_us * 1e-6, now_us)
                cascade.update_mass_properties(plant.arm_state())
                cascade.update_position(setpoint, state, POSITION_PERIOD_US * 1e-6)
            if due_attitude:
                cascade.update_attitude(state, ATTITUDE_PERIOD_US * 1e-6)
            if due_arms:
                cascade.update_arms(state, ARM_PERIOD_US * 1e-6)
            command = cascade.command
            plant.set_actuators(command.rotor_speed_radps, command.arm_displacement_m)
        plant.step()
    return (time.perf_counter() - start) / steps * 1e6


def _time_cycle(cycles: int, backend: str, in_flight: bool) -> tuple[float, float, float]:
    """Microseconds per firmware cycle for (`Hal.advance_plant(CYCLE_STEPS)`, `ImuReader.sample()`,
    `ImuModel.sample(...)`), a fresh actuator command latched each cycle as the firmware writes one."""
    values = default_store().values()
    plant = Plant(PlantConfig.from_params(values, backend=backend))
    w_h = plant.hover_speed_radps()
    if in_flight:
        plant.reset((0.0, 0.0, -5.0), rotor_speed_radps=(w_h,) * 4)
        rotors = (w_h * 1.001, w_h, w_h * 0.999, w_h)
    else:
        rotors = (0.5 * w_h,) * 4  # idling on the ground: the contact acts at every step
    commands = [ActuatorCommand(0, rotors, (0.01 * (k % 2), 0.0), (0.0, 0.0, 0.0)) for k in range(2)]
    hal = Hal(plant)
    reader = ImuReader(hal)
    imu = SensorSuite(values, GeodeticPoint(47.397742, 8.545594, 488.0), 1).imu
    clock = time.perf_counter
    advance_s = read_s = imu_s = 0.0
    for k in range(cycles):
        hal.write_actuators(commands[k % 2])
        t0 = clock()
        hal.advance_plant(CYCLE_STEPS)
        t1 = clock()
        truth = reader.sample()
        t2 = clock()
        imu.sample(truth.state, truth.specific_force_frd_mps2, truth.timestamp_us)
        t3 = clock()
        advance_s += t1 - t0
        read_s += t2 - t1
        imu_s += t3 - t2
    return advance_s / cycles * 1e6, read_s / cycles * 1e6, imu_s / cycles * 1e6


def _kernel_load_s() -> float | None:
    """Seconds to import numba and compile (or load from numba's cache) the plant kernel; None
    when numba is missing."""
    start = time.perf_counter()
    from firmware_sim.sim import plant_kernel
    if not plant_kernel.NUMBA_AVAILABLE:
        return None
    plant_kernel.warm_up()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--backend", choices=("both", "python", "numba"), default="both")
    args = parser.parse_args()
    print(f"load average at start {_load_average()}; loop rates from the task table: plant {BASE_RATE_HZ} Hz, "
          f"attitude {ATTITUDE_RATE_HZ} Hz, arms {ARM_RATE_HZ} Hz, mass properties and position {POSITION_RATE_HZ} Hz")
    load_s = _kernel_load_s()
    if load_s is None:
        print("numba is not installed: timing the pure-Python plant only")
        backends = ["python"]
    else:
        print(f"numba kernel ready in {load_s:.2f} s (import numba + compile, or load from the cache)")
        backends = ["python", "numba"] if args.backend == "both" else [args.backend]
    n = args.steps
    cases = ((f"plant only (RK4, {BASE_RATE_HZ} Hz)", lambda b: _time_plant(n, b)),
             ("plant only, no ground contact", lambda b: _time_plant(n, b, ground=False)),
             ("plant + cascade, hover", lambda b: _time_flight(n, False, b)),
             ("plant + cascade, figure-eight", lambda b: _time_flight(n, True, b)))
    print(f"{'case':32s} {'backend':>7s} {'median us/step':>15s} {'min':>8s} {'max':>8s} {'real-time factor':>17s}")
    medians = {}
    for name, run in cases:
        samples = {b: [] for b in backends}
        for _ in range(args.repeats):  # interleaved, so drift of the machine hits both alike
            for b in backends:
                samples[b].append(run(b))
        for b in backends:
            median = medians[name, b] = statistics.median(samples[b])
            print(f"{name:32s} {b:>7s} {median:15.2f} {min(samples[b]):8.2f} {max(samples[b]):8.2f} "
                  f"{STEP_US / median:16.1f}x")
        if len(backends) == 2:
            print(f"{'':32s} {'ratio':>7s} {medians[name, 'python'] / medians[name, 'numba']:14.1f}x faster with numba")
    print(f"({args.repeats} repeats of {args.steps} steps; real-time factor = {STEP_US} us / median step time)")
    print()
    cycles = max(1, n // CYCLE_STEPS)
    cycle_ms = CYCLE_STEPS * STEP_US / 1000
    print(f"{f'per {cycle_ms:g} ms firmware cycle [us]':32s} {'backend':>7s} {f'advance({CYCLE_STEPS})':>11s} {'ImuReader':>10s} "
          f"{'ImuModel':>9s} {'total':>8s}")
    for name, in_flight in (("hover", True), ("resting on the ground", False)):
        samples = {b: [] for b in backends}
        for _ in range(args.repeats):
            for b in backends:
                samples[b].append(_time_cycle(cycles, b, in_flight))
        for b in backends:
            parts = [statistics.median(column) for column in zip(*samples[b])]
            total = statistics.median(sum(s) for s in samples[b])
            print(f"{name:32s} {b:>7s} {parts[0]:11.2f} {parts[1]:10.2f} {parts[2]:9.2f} {total:8.2f}")
    print(f"({args.repeats} repeats of {cycles} cycles, medians; load average at end {_load_average()})")


def _load_average() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "unknown"


if __name__ == "__main__":
    main()
