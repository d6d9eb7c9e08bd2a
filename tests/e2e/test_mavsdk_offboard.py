"""MAVSDK's Offboard plugin (the real C++ client, through mavsdk >= 4's asyncio API) flying
`slidequad-sitl` (PX4 profile) in its own process, as MAVSDK's offboard examples do.

One vehicle for the module, handed to each test airborne and in Hold (`Vehicle.ready`: armed and
taken off with `action.takeoff()` when on the ground; `action.hold()` otherwise; started again
if neither works). Each test makes its own `OffboardAsync` (a fresh MAVSDK offboard state):
a setpoint first, then `start()`, the flight, and `stop()`, which MAVSDK makes a switch to Hold.

What MAVSDK puts on the wire (its offboard_impl.cpp): every `set_*` sends the setpoint at once and
then at 20 Hz until `stop()`; `start()` is DO_SET_MODE (custom, PX4 main mode 6) and answers
NO_SETPOINT_SET by itself when no setpoint was set. A heartbeat that does not show Offboard
ends MAVSDK's stream (unless `start()` was called in the last 3 s), so `set_*` and `start()` come
together, as in the examples. The vehicle's own refusal of Offboard without a stream is read
from a pymavlink ground station on the same port.

Every wait is bounded on the wall clock; positions are the vehicle's LOCAL_POSITION_NED
(telemetry.position_velocity_ned), attitudes its ATTITUDE. The hover thrust of the attitude
setpoint comes from CA_KF and CA_W_MAX (read with MAVSDK's param plugin) and the airframe's mass
(slidequad_fc.airframe: the one figure no parameter gives). Tolerances are the largest figures
measured over runs of this file (printed, pytest -rP), about doubled, each said where it is used.
"""

from __future__ import annotations

import asyncio
import math
import socket
import time

import pytest

pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkError  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import (Attitude, OffboardAsync, OffboardError, OffboardResult,  # noqa: E402
                                             PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw)
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.logging import log_subscribe, log_unsubscribe  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402
from slidequad_fc.airframe import Airframe  # noqa: E402
from slidequad_fc.frames import GRAVITY_MPS2  # noqa: E402

WAIT_S = 60.0             # wall-clock bound of any one wait (a loaded machine runs the vehicle slower)
POLL_S = 0.05
SAMPLES = 20              # telemetry polls a settled figure is the worst of
STEP_NORTH_M, STEP_UP_M = 5.0, 3.0
# Tolerances (largest measured, about doubled)
ARRIVED_M = 0.3           # a position setpoint is reached once within this and stopped ...
SETTLED_M = 0.2           # ... and stays within this after (measured 0.098 m)
SPEED_TOL_MPS = 0.1       # a velocity setpoint's ground speed, once reached (measured 0.034 m/s)
TILT_TOL_DEG = 1.0        # roll / pitch flown about an attitude setpoint's (measured 0.47 deg)
HOVER_SINK_MPS = 0.4      # vertical speed under the hover thrust tilted 6 deg (measured 0.18 m/s)


async def _until(read, done, what: str, timeout_s: float = WAIT_S):
    """Poll `read()` until `done(value)`; the last value goes into the error."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = await read()
        if done(value):
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s:g} s; last {value}")
        await asyncio.sleep(POLL_S)


async def _samples(read, count: int = SAMPLES) -> list:
    values = []
    for _ in range(count):
        values.append(await read())
        await asyncio.sleep(POLL_S)
    return values


def _ned(pv) -> tuple[float, float, float]:
    p = pv.position
    return p.north_m, p.east_m, p.down_m


def _velocity(pv) -> tuple[float, float, float]:
    v = pv.velocity
    return v.north_m_s, v.east_m_s, v.down_m_s


class Vehicle:
    """The module's emulator and one MAVSDK connected to it, on its own event loop."""

    def __init__(self, start):
        self._start = start
        self.loop = asyncio.new_event_loop()
        self.process = self.mavsdk = None
        self.texts: list[str] = []
        self._watchers: list[asyncio.Task] = []
        self.mavsdk_log: list[str] = []
        log_subscribe(lambda level, message, file, line: self.mavsdk_log.append(f"[{level.name}] {message}") or True)
        self.boot()

    def run(self, coroutine, timeout_s: float = 4 * WAIT_S):
        try:
            return self.loop.run_until_complete(asyncio.wait_for(coroutine, timeout_s))
        except (AssertionError, MavsdkError, asyncio.TimeoutError) as error:
            raise AssertionError(f"{type(error).__name__}: {error}\n--- texts: {self.texts[-20:]}\n"
                                 f"--- MAVSDK log (tail): {self.mavsdk_log[-30:]}\n"
                                 f"--- slidequad-sitl output (tail):\n{self.process.output[-3000:]}") from None

    def refusal(self, coroutine) -> MavsdkError | None:
        """What a request MAVSDK refuses raises (None: it was not refused)."""
        try:
            self.loop.run_until_complete(asyncio.wait_for(coroutine, WAIT_S))
        except MavsdkError as error:
            return error
        return None

    def boot(self) -> None:
        self.close_client()
        if self.process is not None:
            self.process.stop()
        self.port = free_port()
        self.process = self._start(["--speedup", E2E_SPEEDUP, "--no-default-links", "--no-log",
                                    "--listen", f"127.0.0.1:{self.port}"])
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.run(self._connect(f"udpout://127.0.0.1:{self.port}"))

    async def _connect(self, url: str) -> None:
        await self.mavsdk.add_any_connection(url)
        self.system = await self.mavsdk.first_autopilot(timeout_s=30.0)
        assert self.system is not None, f"no autopilot on {url}"
        self.telemetry, self.action, self.param = (TelemetryAsync(self.system), ActionAsync(self.system),
                                                   ParamAsync(self.system))
        self._watchers.append(asyncio.ensure_future(self._watch_texts()))
        await _until(self.telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok
                     and h.is_armable, "health ok")
        await self.telemetry.set_rate_position_velocity_ned(20.0)
        await self.telemetry.set_rate_attitude_euler(20.0)

    async def _watch_texts(self) -> None:
        async for status in self.telemetry.subscribe_status_text():
            self.texts.append(status.text)

    def ready(self) -> None:
        """Airborne and holding; booted again if it cannot be made so."""
        try:
            self.run(self._airborne_in_hold(), WAIT_S * 2)
        except AssertionError:
            self.boot()
            self.run(self._airborne_in_hold(), WAIT_S * 2)

    async def _airborne_in_hold(self) -> None:
        telemetry = self.telemetry
        if not await telemetry.in_air():
            await _until(telemetry.armed, lambda armed: not armed, "disarmed on the ground")  # after a landing
            await _until(telemetry.health, lambda h: h.is_armable, "armable")
            await self.action.arm()
            await self.action.takeoff()
            await _until(telemetry.in_air, bool, "in air")
            # at the take-off altitude: the HOLD and the stillness below are the ones after the climb,
            # not a HOLD heard before it began and the slow first instant of lift-off
            altitude_m = await self.action.get_takeoff_altitude()
            await _until(telemetry.position, lambda p: p.relative_altitude_m > altitude_m - 0.3, "take-off altitude")
        elif await telemetry.flight_mode() != FlightMode.HOLD:
            await self.action.hold()
        await _until(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, "flight mode HOLD")
        await _until(telemetry.position_velocity_ned, lambda pv: math.hypot(*_velocity(pv)) < 0.1, "stopped")

    def close_client(self) -> None:
        for task in self._watchers:
            task.cancel()
        if self._watchers:
            self.loop.run_until_complete(asyncio.gather(*self._watchers, return_exceptions=True))
        self._watchers.clear()
        if self.mavsdk is not None:
            for plugin in (self.param, self.action, self.telemetry):
                plugin.destroy()
            self.mavsdk.destroy()
            self.mavsdk = None

    def close(self) -> None:
        self.close_client()
        log_unsubscribe()
        self.loop.close()


@pytest.fixture(scope="module")
def vehicle(module_sitl_process):
    shared = Vehicle(module_sitl_process)
    yield shared
    shared.close()


@pytest.fixture
def ready(vehicle):
    vehicle.ready()
    return vehicle


async def _start(offboard: OffboardAsync, set_setpoint) -> None:
    """`set_setpoint()` then `start()`, as the examples do (a heartbeat between them may have ended
    MAVSDK's stream before Offboard is shown: then once more)."""
    for attempt in range(2):
        await set_setpoint()
        try:
            await offboard.start()
            return
        except OffboardError as error:
            if error.result != OffboardResult.NO_SETPOINT_SET or attempt:
                raise


async def _stop_in_hold(v: Vehicle, offboard: OffboardAsync) -> None:
    await offboard.stop()
    await _until(v.telemetry.flight_mode, lambda m: m == FlightMode.HOLD, "flight mode HOLD after stop()")
    assert not await offboard.is_active()


async def _fly_to(v: Vehicle, offboard: OffboardAsync, target, yaw_deg: float, within_m: float = ARRIVED_M) -> float:
    """Position setpoint `target` (NED); waits until within `within_m` and stopped; worst error after."""
    await offboard.set_position_ned(PositionNedYaw(*target, yaw_deg))
    await _until(v.telemetry.position_velocity_ned, lambda pv: math.dist(_ned(pv), target) < within_m
                 and math.hypot(*_velocity(pv)) < 0.1, f"at {target}")
    return max(math.dist(_ned(pv), target) for pv in await _samples(v.telemetry.position_velocity_ned))


# ---------------------------------------------------------------------------------------- tests

def test_start_without_a_setpoint_is_no_setpoint_set_and_changes_nothing(ready):
    v = ready
    offboard = OffboardAsync(v.system)
    try:
        refused = v.refusal(offboard.start())
        assert isinstance(refused, OffboardError) and refused.result == OffboardResult.NO_SETPOINT_SET, refused
        # (MAVSDK's own answer: nothing was sent)
        assert v.run(v.telemetry.flight_mode()) == FlightMode.HOLD
    finally:
        offboard.destroy()


@pytest.mark.parametrize("ctrl_mode", [0, 1, 2])  # SQ_CTRL_MODE: conventional, arm_only, combined
def test_a_position_step_5_m_north_3_m_up_is_flown_to_and_stop_holds(ready, ctrl_mode):
    v = ready
    offboard = OffboardAsync(v.system)

    async def fly() -> tuple[float, float]:
        await v.param.set_param_int("SQ_CTRL_MODE", ctrl_mode)  # an INT32, as PX4 types its enums
        start = _ned(await v.telemetry.position_velocity_ned())
        yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
        target = (start[0] + STEP_NORTH_M, start[1], start[2] - STEP_UP_M)
        await _start(offboard, lambda: offboard.set_position_ned(PositionNedYaw(*start, yaw_deg)))
        await _until(v.telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, "flight mode OFFBOARD")
        settled = await _fly_to(v, offboard, target, yaw_deg)
        back = await _fly_to(v, offboard, start, yaw_deg, within_m=0.5)
        await _stop_in_hold(v, offboard)
        return settled, back

    try:
        settled_m, back_m = v.run(fly())
    finally:
        v.run(v.param.set_param_int("SQ_CTRL_MODE", 2))
        offboard.destroy()
    print(f"\nSQ_CTRL_MODE {ctrl_mode}: step settled within {settled_m:.3f} m, back within {back_m:.3f} m")
    assert settled_m < SETTLED_M


def test_velocity_ned_and_velocity_body_are_flown_at_their_speed(ready):
    v = ready
    offboard = OffboardAsync(v.system)

    async def reached(velocity_ned) -> list:
        await _until(v.telemetry.position_velocity_ned,
                     lambda pv: math.dist(_velocity(pv), velocity_ned) < SPEED_TOL_MPS / 2, f"velocity {velocity_ned}")
        return [_velocity(pv) for pv in await _samples(v.telemetry.position_velocity_ned, 10)]

    async def fly():
        start = _ned(await v.telemetry.position_velocity_ned())
        yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
        ned = (1.0, -0.5, 0.0)
        await _start(offboard, lambda: offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, yaw_deg)))
        await offboard.set_velocity_ned(VelocityNedYaw(*ned, yaw_deg))
        flown_ned = await reached(ned)
        # body: 1.5 m/s forward along the heading held (yaw speed 0)
        yaw = math.radians((await v.telemetry.attitude_euler()).yaw_deg)
        body = (1.5 * math.cos(yaw), 1.5 * math.sin(yaw), 0.0)
        await offboard.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 0.0))
        flown_body = await reached(body)
        await _fly_to(v, offboard, start, yaw_deg, within_m=0.5)
        await _stop_in_hold(v, offboard)
        return ned, flown_ned, body, flown_body

    try:
        ned, flown_ned, body, flown_body = v.run(fly())
    finally:
        offboard.destroy()
    worst_ned = max(math.dist(f, ned) for f in flown_ned)
    worst_body = max(math.dist(f, body) for f in flown_body)
    print(f"\nvelocity NED within {worst_ned:.3f} m/s, body within {worst_body:.3f} m/s")
    assert worst_ned < SPEED_TOL_MPS
    assert worst_body < SPEED_TOL_MPS


def test_an_attitude_setpoint_at_hover_thrust_is_followed(ready):
    v = ready
    offboard = OffboardAsync(v.system)

    async def fly():
        # hover thrust, as the vehicle normalises it: m g over the full thrust 4 k_f w_max^2
        kf, w_max = await v.param.get_param_float("CA_KF"), await v.param.get_param_float("CA_W_MAX")
        hover = Airframe.from_geometry().mass_kg * GRAVITY_MPS2 / (4.0 * kf * w_max ** 2)
        start = _ned(await v.telemetry.position_velocity_ned())
        yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
        flown = {}
        await _start(offboard, lambda: offboard.set_attitude(Attitude(0.0, 0.0, yaw_deg, hover)))
        for roll_deg, pitch_deg in ((6.0, 0.0), (0.0, -6.0)):
            # the thrust tilted keeps its vertical part to cos 6 deg (0.5 % short): a slow sink
            await offboard.set_attitude(Attitude(roll_deg, pitch_deg, yaw_deg, hover))
            await _until(v.telemetry.attitude_euler, lambda a: abs(a.roll_deg - roll_deg) < TILT_TOL_DEG / 2
                         and abs(a.pitch_deg - pitch_deg) < TILT_TOL_DEG / 2, f"roll {roll_deg}, pitch {pitch_deg}")
            both = await _samples(lambda: asyncio.gather(v.telemetry.attitude_euler(),
                                                         v.telemetry.position_velocity_ned()), 6)
            flown[(roll_deg, pitch_deg)] = (max(abs(a.roll_deg - roll_deg) for a, _ in both),
                                            max(abs(a.pitch_deg - pitch_deg) for a, _ in both),
                                            max(abs(_velocity(pv)[2]) for _, pv in both))
        await _fly_to(v, offboard, start, yaw_deg, within_m=0.5)
        await _stop_in_hold(v, offboard)
        return hover, flown

    try:
        hover, flown = v.run(fly())
    finally:
        offboard.destroy()
    print(f"\nhover thrust {hover:.4f}; (roll err, pitch err, vertical speed) {flown}")
    assert 0.2 < hover < 0.3  # the default airframe: 1.56 kg, 2.2e-4 N/(rad/s)^2, 264 rad/s: 0.249
    for roll_err, pitch_err, sink in flown.values():
        assert roll_err < TILT_TOL_DEG and pitch_err < TILT_TOL_DEG
        assert sink < HOVER_SINK_MPS


def test_armed_on_the_ground_offboard_takes_off_to_its_setpoint_as_mavsdks_example_flies(ready):
    v = ready
    offboard = OffboardAsync(v.system)

    async def fly():
        await v.action.land()
        await _until(v.telemetry.armed, lambda armed: not armed, "disarmed after landing (COM_DISARM_LAND)")
        await _until(v.telemetry.health, lambda h: h.is_armable, "armable")
        # MAVSDK's offboard_position_ned example: arm, a setpoint where the vehicle stands, start
        await v.action.arm()
        ground = _ned(await v.telemetry.position_velocity_ned())
        yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
        await _start(offboard, lambda: offboard.set_position_ned(PositionNedYaw(*ground, yaw_deg)))
        await _until(v.telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, "flight mode OFFBOARD")
        on_ground = not await v.telemetry.in_air()  # a setpoint on the ground keeps it there
        # then 5 m up, flown from the ground
        settled = await _fly_to(v, offboard, (ground[0], ground[1], ground[2] - 5.0), yaw_deg)
        await _stop_in_hold(v, offboard)
        return on_ground, settled

    try:
        on_ground, settled_m = v.run(fly())
    finally:
        offboard.destroy()
    print(f"\ntaken off in Offboard, settled within {settled_m:.3f} m")
    assert on_ground
    assert settled_m < SETTLED_M


class RawGcs:
    """A pymavlink ground station (QGC's ids) on the vehicle's port, beside MAVSDK."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.vehicle = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 4))

    def _send(self, message) -> None:
        self.sock.sendto(message.pack(self.mav), self.vehicle)

    def _heard(self):
        try:
            return self.mav.parse_buffer(self.sock.recv(65535)) or ()
        except socket.timeout:
            return ()

    def vehicle_ms(self, timeout_s: float = 10.0) -> int:
        """The vehicle's time (time_boot_ms of the next message that has one)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in self._heard():
                if hasattr(msg, "time_boot_ms"):
                    return msg.time_boot_ms
        raise AssertionError(f"no message with time_boot_ms within {timeout_s:g} s")

    def command(self, command_id: int, *params: float, timeout_s: float = 10.0):
        """COMMAND_LONG; (ACK result, the STATUSTEXTs heard until a second after it)."""
        self._send(mavlink.MAVLink_command_long_message(1, 1, command_id, 0, *params, *[0.0] * (7 - len(params))))
        result, texts, deadline = None, [], time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in self._heard():
                if msg.get_type() == "COMMAND_ACK" and msg.command == command_id and result is None:
                    result, deadline = msg.result, time.monotonic() + 1.0
                elif msg.get_type() == "STATUSTEXT":
                    texts.append(msg.text)
        return result, texts

    def close(self) -> None:
        self.sock.close()


def test_once_the_stream_stopped_offboard_is_refused_as_px4_refuses_it(ready):
    v = ready
    offboard = OffboardAsync(v.system)
    gcs = None
    try:
        async def fly_and_stop():
            start = _ned(await v.telemetry.position_velocity_ned())
            yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
            await _start(offboard, lambda: offboard.set_position_ned(PositionNedYaw(*start, yaw_deg)))
            await _until(v.telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, "flight mode OFFBOARD")
            await _stop_in_hold(v, offboard)  # the stream ends with stop()
        v.run(fly_and_stop())
        # WHEN COM_OF_LOSS_T (PX4's 1 s) of vehicle time has passed since (a ground station that starts
        # listening now: what it hears is from after the stop)
        gcs = RawGcs(v.port)
        stopped_ms = gcs.vehicle_ms()
        while gcs.vehicle_ms() < stopped_ms + 1500:
            pass
        # THEN the vehicle refuses Offboard as PX4 does (commander's printRejectMode) ...
        result, texts = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
        assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED, (result, texts)
        assert "Switching to Offboard is currently not available" in texts
        # ... and MAVSDK, whose setpoint ended with stop(), answers start() itself
        refused = v.refusal(offboard.start())
        assert isinstance(refused, OffboardError) and refused.result == OffboardResult.NO_SETPOINT_SET, refused
        assert v.run(v.telemetry.flight_mode()) == FlightMode.HOLD
    finally:
        if gcs is not None:
            gcs.close()
        offboard.destroy()


def test_a_stream_that_ends_in_offboard_gives_px4s_failsafe(ready):
    v = ready
    offboard = OffboardAsync(v.system)

    async def start():
        here = _ned(await v.telemetry.position_velocity_ned())
        yaw_deg = (await v.telemetry.attitude_euler()).yaw_deg
        await _start(offboard, lambda: offboard.set_position_ned(PositionNedYaw(*here, yaw_deg)))
        await _until(v.telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, "flight mode OFFBOARD")
    v.run(start())
    seen = len(v.texts)
    offboard.destroy()  # MAVSDK's stream ends (its plugin's deinit) with no mode change asked for
    # THEN COM_OF_LOSS_T later, COM_OBL_RC_ACT's default: Return (no sticks for Position mode)
    v.run(_until(v.telemetry.flight_mode, lambda m: m == FlightMode.RETURN_TO_LAUNCH, "flight mode RETURN"))
    assert any(text.startswith("Failsafe activated") for text in v.texts[seen:]), v.texts[seen:]
