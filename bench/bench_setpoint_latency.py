"""Setpoint latency and the 1 m offboard position step, in simulated time, per control mode.

    python bench/bench_setpoint_latency.py [--modes 0 1 2] [--phases 8] [--seed 3]

A lockstep vehicle flies PX4 OFFBOARD on a stream of SET_POSITION_TARGET_LOCAL_NED from a ground
station on a loopback UDP socket; the station is a task of the vehicle's own schedule (1 kHz, after
the MAVLink receive task), so every datagram leaves at an exact simulated time, and the vehicle's
housekeeping clock is the simulated clock. Every run boots, switches to OFFBOARD, arms, climbs to
2 m and holds; then the station sends a target 1 m north.

Latency, by twin runs: the same seed and the same datagrams give the same flight to the bit, so
a reference run that never gets the step and a run that gets it at time t issue identical motor
commands until the step has an effect. The first actuator command (four rotor speeds, two arm
displacements) that differs is the first that reflects the setpoint; its time less the setpoint's
arrival (the commander handed the decoded target) is the latency. The step is sent at `--phases`
successive milliseconds, which covers every phase of the receive task (4 ms) against the position
loop (8 ms). Also printed: the link's part, from the datagram leaving the station to its arrival.

Step response, from the run stepped first, on the plant's truth: rise time (10 % to 90 % of the
1 m), overshoot past 1 m, and the time to settle within 5 cm, for each SQ_CTRL_MODE (0 conventional,
1 arm-only, 2 combined). Prints the load average at the start and at the end.
"""

from __future__ import annotations

import argparse
import socket
import statistics

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.firmware import POSITION_RATE_HZ
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig

US = 1_000_000
STATION_RATE_HZ = 1000
STATION_PRIORITY = 30  # after mavlink_rx (20) and mavlink_tx (21): a datagram is read at the next receive tick
PROBE_PRIORITY = 90
STREAM_PERIOD_US = 20_000  # the station streams at 50 Hz
MODE_AT_US, ARM_AT_US = 7_000_000, 7_500_000
STEP_AT_US = 16_000_000  # after 8.5 s of climbing to and holding 2 m
HOLD_NED_M = (0.0, 0.0, -2.0)
STEP_NED_M = (1.0, 0.0, -2.0)
COMPARE_AFTER_US = 60_000  # how long past the step a twin is compared
RESPONSE_S = 8.0
SETTLE_BAND_M = 0.05
POSITION_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


class Station:
    """The ground station task: heartbeat, the setpoint stream (the step target from `step_at_us`),
    the mode switch and the arming, each at its simulated time."""

    def __init__(self, step_at_us: int | None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._mav = mavlink.MAVLink(None, 255, 190)
        self.vehicle_address = None
        self.step_at_us = step_at_us
        self.step_sent_us: int | None = None
        self._next_stream_us = 500_000
        self._next_beat_us = 0
        self._commands = [(MODE_AT_US, mavlink.MAVLink_command_long_message(
                               1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0,
                               0, 0, 0, 0)),
                          (ARM_AT_US, mavlink.MAVLink_command_long_message(
                               1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))]
        self.acks: list = []
        self._parser = mavlink.MAVLink(None)

    def _send(self, message) -> None:
        self.sock.sendto(message.pack(self._mav), self.vehicle_address)

    def pump(self, now_us: int) -> None:
        while True:
            try:
                data, self.vehicle_address = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            self.acks += [m for m in self._parser.parse_buffer(data) or () if m.get_type() == "COMMAND_ACK"]
        if self.vehicle_address is None:
            return
        if now_us >= self._next_beat_us:
            self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                         0, 0, 0, 3))
            self._next_beat_us = now_us + US
        stepping = self.step_at_us is not None and now_us >= self.step_at_us
        if stepping and self.step_sent_us is None:
            self.step_sent_us = now_us
            self._next_stream_us = now_us  # the step leaves now, then the stream carries it on
        if now_us >= self._next_stream_us:
            x, y, z = STEP_NED_M if stepping else HOLD_NED_M
            self._send(mavlink.MAVLink_set_position_target_local_ned_message(
                now_us // 1000, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY, x, y, z, 0, 0, 0, 0, 0, 0, 0.0, 0.0))
            self._next_stream_us += STREAM_PERIOD_US
        while self._commands and now_us >= self._commands[0][0]:
            self._send(self._commands.pop(0)[1])


class Run:
    """One lockstep flight with its station, recording every actuator command, the arrivals of
    position targets and the plant's north position."""

    def __init__(self, ctrl_mode: int, seed: int, step_at_us: int | None):
        self.station = Station(step_at_us)
        self.sitl = Sitl(SitlConfig(timing=LOCKSTEP, seed=seed, params={"SQ_CTRL_MODE": ctrl_mode}))
        link = Link([UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=self.station.address)])
        self.vehicle = MavlinkVehicle(self.sitl.firmware, link, dict.fromkeys(link.endpoints, "gcs"), PROFILES["px4"],
                                      1, housekeeping_clock_us=self.sitl.now_us)
        for task in self.vehicle.tasks():
            self.sitl.add_task(task)
        self.sitl.add_task(Task("ground_station", self.station.pump, STATION_RATE_HZ, 1000, STATION_PRIORITY))
        self.sitl.add_task(Task("probe", self._probe, STATION_RATE_HZ, 1000, PROBE_PRIORITY))
        self.commands: list[tuple[int, tuple]] = []
        self.north: list[tuple[int, float]] = []
        self.arrivals: list[tuple[int, tuple]] = []
        commander = self.sitl.firmware.commander
        take = commander.position_target

        def noted(now_us, target):
            self.arrivals.append((now_us, target.position_ned_m))
            take(now_us, target)
        commander.position_target = noted  # the setpoint server hands targets to this instance attribute

    def _probe(self, now_us: int) -> None:
        command = self.sitl.firmware.bus.latest("actuator_command")
        if command is not None and (not self.commands or self.commands[-1][0] != command.timestamp_us):
            self.commands.append((command.timestamp_us, (*command.rotor_speed_radps, *command.arm_displacement_m)))
        if now_us % 10_000 == 0:
            self.north.append((now_us, self.sitl.plant.vehicle_state().position_ned_m[0]))

    def run_until(self, until_us: int) -> None:
        self.sitl.run_until(until_us)

    def step_arrival_us(self) -> int | None:
        return next((t for t, p in self.arrivals if tuple(p) == STEP_NED_M), None)

    def close(self) -> None:
        self.vehicle.close()
        self.sitl.close()
        self.station.sock.close()


def _check_flying(run: Run) -> None:
    firmware = run.sitl.firmware
    state = firmware.commander.nav_state.name
    if not firmware.armed or state != "OFFBOARD":
        answers = [(a.command, a.result) for a in run.station.acks]
        raise SystemExit(f"the vehicle is not flying OFFBOARD before the step (armed {firmware.armed}, {state}); "
                         f"answers {answers}")


def latency_samples(ctrl_mode: int, seed: int, phases: int) -> tuple[list[dict], Run]:
    """(one entry per phase, the first stepped run left open for its step response)."""
    reference = Run(ctrl_mode, seed, None)
    reference.run_until(STEP_AT_US + phases * 1000 + COMPARE_AFTER_US)
    _check_flying(reference)
    expected = dict(reference.commands)
    reference.close()
    samples, first = [], None
    for phase in range(phases):
        run = Run(ctrl_mode, seed, STEP_AT_US + phase * 1000)
        run.run_until(STEP_AT_US + phase * 1000 + COMPARE_AFTER_US)
        arrival = run.step_arrival_us()
        differing = [t for t, c in run.commands if expected.get(t) != c]
        same_before = all(t >= arrival for t in differing) if arrival is not None else False
        samples.append({"phase_ms": phase, "sent_us": run.station.step_sent_us, "arrival_us": arrival,
                        "first_reflecting_us": differing[0] if differing else None, "identical_before": same_before})
        if phase == 0:
            first = run
        else:
            run.close()
    return samples, first


def step_response(run: Run) -> dict:
    """Rise time, overshoot and settling of the north position after the step (truth)."""
    start_us = run.station.step_sent_us
    run.run_until(start_us + int(RESPONSE_S * US))
    trace = [(t - start_us, n) for t, n in run.north if t >= start_us]
    run.close()
    north0 = trace[0][1]
    moved = [(t, n - north0) for t, n in trace]
    step_m = STEP_NED_M[0] - north0
    t10 = next(t for t, d in moved if d >= 0.1 * step_m)
    t90 = next(t for t, d in moved if d >= 0.9 * step_m)
    peak = max(d for _, d in moved)
    outside = [t for t, d in moved if abs(d - step_m) > SETTLE_BAND_M]
    return {"rise_s": (t90 - t10) / US, "overshoot_pct": max(0.0, (peak - step_m) / step_m * 100.0),
            "settle_s": outside[-1] / US if outside else 0.0, "final_error_m": abs(moved[-1][1] - step_m)}


def _load_average() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modes", type=int, nargs="+", default=[0, 1, 2], choices=(0, 1, 2))
    parser.add_argument("--phases", type=int, default=8, help="step times, one millisecond apart")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    control_period_us = US // POSITION_RATE_HZ
    print(f"load average at start {_load_average()}; position loop {POSITION_RATE_HZ} Hz "
          f"(one control period = {control_period_us / 1000:g} ms), setpoints at {US // STREAM_PERIOD_US} Hz, "
          f"seed {args.seed}, {args.phases} step phases per mode")
    print(f"{'SQ_CTRL_MODE':>12s} {'link ms (median)':>17s} {'latency ms: median':>19s} {'min':>5s} {'max':>5s} "
          f"{'within 1 period':>15s} {'rise s':>7s} {'overshoot %':>11s} {'settle 5 cm s':>13s}")
    for mode in args.modes:
        samples, first = latency_samples(mode, args.seed, args.phases)
        if not all(s["identical_before"] and s["first_reflecting_us"] is not None for s in samples):
            raise SystemExit(f"mode {mode}: a twin run diverged before its step arrived, or never: {samples}")
        latencies = [(s["first_reflecting_us"] - s["arrival_us"]) / 1000 for s in samples]
        links = [(s["arrival_us"] - s["sent_us"]) / 1000 for s in samples]
        within = sum(lat * 1000 <= control_period_us for lat in latencies)
        response = step_response(first)
        print(f"{mode:12d} {statistics.median(links):17.1f} {statistics.median(latencies):19.1f} "
              f"{min(latencies):5.1f} {max(latencies):5.1f} {f'{within}/{len(latencies)}':>15s} "
              f"{response['rise_s']:7.2f} {response['overshoot_pct']:11.1f} {response['settle_s']:13.2f}")
        print(f"{'':12s} latencies by phase [ms]: {' '.join(f'{lat:g}' for lat in latencies)}; "
              f"final error {response['final_error_m'] * 100:.1f} cm after {RESPONSE_S:g} s")
    print(f"(simulated time throughout; load average at end {_load_average()})")


if __name__ == "__main__":
    main()
