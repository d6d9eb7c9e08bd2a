"""MAVLink 2 signing over real UDP loopback: pymavlink clients (signed, unsigned, wrongly signed,
replaying) against a lockstep vehicle in-process, its housekeeping on a fake wall clock.

What a client sees is checked with pymavlink's own signature check (a client holding the key
verifies every packet); what the vehicle did is checked in its stores, not only in its replies.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import socket
import stat
import time

import pytest


os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from firmware_sim import sitl as sitl_module  # noqa: E402
from firmware_sim import sitl_cli  # noqa: E402
from firmware_sim.mavlink.signing import (EPOCH_2015_UNIX_S, SigningConfig, key_from_hex,  # noqa: E402
                                          key_from_passphrase, timestamp_of)
from firmware_sim.mavlink.vehicle import MavlinkVehicle  # noqa: E402
from firmware_sim.runtime.clock import FakeClock  # noqa: E402
from firmware_sim.runtime.state_file import VehicleStateFile  # noqa: E402
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig  # noqa: E402
from tests.mavlink.lockstep_gcs import free_udp_port

mavlink = mavutil.mavlink
KEY = key_from_passphrase("sliding arms")
OTHER_KEY = key_from_passphrase("not the key")
PARAM = "MPC_XY_VEL_MAX"
FORCE_ARM = 21196  # COMPONENT_ARM_DISARM param2: skip the pre-arm checks (the EKF needs seconds to align)


class Client:
    """A pymavlink GCS on its own UDP socket; `key` signs what it sends and checks what it gets."""

    def __init__(self, port: int, key: bytes | None = None, sysid: int = 255, link_id: int = 0):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, link_id=link_id)
        self.conn.target_system, self.conn.target_component = 1, 1
        self.inbox: list = []
        self._cursor = 0

    def pump(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() != "BAD_DATA":
                self.inbox.append(msg)

    def take(self, kind: str | None = None) -> list:
        """What arrived since the last take (of one type)."""
        new, self._cursor = self.inbox[self._cursor:], len(self.inbox)
        return [m for m in new if kind is None or m.get_type() == kind]

    def packed(self, message) -> bytes:
        """`message` as this client would send it (signed if it signs), to be sent or re-sent raw."""
        data = message.pack(self.conn.mav)
        self.conn.mav.seq = (self.conn.mav.seq + 1) % 256
        return data

    def send_raw(self, data: bytes) -> None:
        self.conn.write(data)

    def command(self, command_id: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command_id, 0, *p)

    def close(self) -> None:
        self.conn.close()


class Bench:
    """A lockstep vehicle with one listening endpoint and the clients talking to it."""

    def __init__(self, monkeypatch, signing: SigningConfig, state_dir=None):
        self.port = free_udp_port()
        self.wall = FakeClock()
        monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                            functools.partial(MavlinkVehicle, housekeeping_clock_us=self.wall.now_us))
        self.sitl = Sitl(SitlConfig(timing="lockstep", seed=1, state_dir=state_dir, link=LinkConfig(
            default_links=False, listen=(("127.0.0.1", self.port),), signing=signing)))
        self.clients: list[Client] = []

    @property
    def signing(self):
        return self.sitl.mavlink.signing

    def client(self, key: bytes | None = None, **kwargs) -> Client:
        client = Client(self.port, key, **kwargs)
        self.clients.append(client)
        client.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return client

    def run(self, seconds: float) -> None:
        for _ in range(max(1, int(round(seconds / 0.02)))):
            self.sitl.run_for(0.02)
            self.wall.advance_us(20_000)
            for client in self.clients:
                client.pump()

    def param(self) -> float:
        return self.sitl.store.get(PARAM)

    def close(self) -> None:
        for client in self.clients:
            client.close()
        self.sitl.close()


@pytest.fixture
def bench(monkeypatch, request):
    """A vehicle signing with KEY (`request.param`: the SigningConfig's other fields)."""
    options = getattr(request, "param", {})
    bench = Bench(monkeypatch, SigningConfig(KEY, **options))
    yield bench
    bench.close()


def upload(bench: Bench, client: Client, items: list) -> list:
    """MISSION_COUNT, then each MISSION_ITEM_INT the vehicle asks for; the MISSION_ACKs received."""
    client.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    for _ in range(50):
        bench.run(0.04)
        for msg in client.take():
            if msg.get_type() == "MISSION_REQUEST_INT":
                client.conn.mav.send(items[msg.seq])
            elif msg.get_type() == "MISSION_ACK":
                return [msg]
    return []


def waypoints(count: int) -> list:
    return [mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.5, 0.0, 0.0, 473977420 + 100 * seq, 85455940, 5.0, mavlink.MAV_MISSION_TYPE_MISSION)
        for seq in range(count)]


def signed_on_wire(msg) -> bool:
    buf = msg.get_msgbuf()
    return buf[0] == 0xFD and bool(buf[2] & 0x01)


def test_the_key_of_a_passphrase_is_mavproxys_and_hex_keys_are_64_digits():
    from MAVProxy.modules.mavproxy_signing import SigningModule
    assert key_from_passphrase("sliding arms") == SigningModule.passphrase_to_key(None, "sliding arms")
    assert key_from_hex("00" * 31 + "ff") == bytes(31) + b"\xff"
    with pytest.raises(ValueError):
        key_from_hex("abc")
    # the spec's timestamp: 10 us ticks since 2015-01-01 UTC
    assert timestamp_of(EPOCH_2015_UNIX_S * 10**9 + 1_000_000_000) == 100_000


def test_a_signed_client_uploads_a_mission_sets_a_parameter_and_arms(bench):
    gcs = bench.client(KEY)
    bench.run(0.2)
    # every packet the vehicle sent passed the client's signature check
    telemetry = gcs.take()
    assert telemetry and all(m.get_signed() for m in telemetry)
    assert {m.get_link_id() for m in telemetry} == {0}  # the only endpoint's index
    # and, checked without pymavlink: SHA-256 of the key and the packet up to the signature, 48 bits
    buf = bytes(telemetry[-1].get_msgbuf())
    assert hashlib.sha256(KEY + buf[:-6]).digest()[:6] == buf[-6:]
    # WHEN it uploads a mission, sets a parameter and arms
    assert [a.type for a in upload(bench, gcs, waypoints(3))] == [mavlink.MAV_MISSION_ACCEPTED]
    gcs.conn.mav.param_set_send(1, 1, PARAM.encode(), 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM)
    bench.run(0.3)
    # THEN the vehicle did all of it, and counted nothing refused
    assert len(bench.sitl.firmware.missions.mission(mavlink.MAV_MISSION_TYPE_MISSION).items) == 3
    assert bench.param() == pytest.approx(3.5)
    assert bench.sitl.firmware.armed
    acks = [a for a in gcs.take("COMMAND_ACK") if a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert [a.result for a in acks] == [mavlink.MAV_RESULT_ACCEPTED] and acks[0].get_signed()
    counts = bench.signing.counts
    assert counts["signed"] >= 7 and counts["refused_unsigned"] == counts["refused_bad_signature"] == 0
    assert counts["refused_replay"] == 0


def test_unsigned_and_wrongly_signed_writes_are_refused_counted_and_change_nothing(bench):
    before = bench.param()
    unsigned, wrong = bench.client(), bench.client(OTHER_KEY, sysid=254)
    for client in (unsigned, wrong):
        client.conn.mav.param_set_send(1, 1, PARAM.encode(), before + 1, mavlink.MAV_PARAM_TYPE_REAL32)
        client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM)
        client.conn.mav.mission_count_send(1, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION)
        client.conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16)
        client.conn.mav.param_request_list_send(1, 1)  # a read: refused too under the default policy
    bench.run(1.0)
    # THEN nothing changed
    assert bench.param() == before and not bench.sitl.firmware.armed
    assert not bench.sitl.firmware.missions.mission(mavlink.MAV_MISSION_TYPE_MISSION).items
    assert not bench.sitl.mavlink.mission_server.transfer_in_progress
    # AND each message was counted under its reason (the heartbeats too: policy none admits nothing)
    counts = bench.signing.counts
    assert counts["refused_unsigned"] >= 6 and counts["refused_bad_signature"] >= 6
    assert counts["signed"] == counts["unsigned_read"] == 0
    # AND the unsigned peer got no telemetry and no answer: one STATUSTEXT saying why, and nothing else
    got = unsigned.take()
    assert [m.get_type() for m in got] == ["STATUSTEXT"]
    assert got[0].text == "Signing: unsigned HEARTBEAT refused"


def test_a_replayed_signed_write_is_refused_from_the_same_and_from_another_address(bench):
    gcs = bench.client(KEY)
    bench.run(0.1)
    captured = gcs.packed(mavlink.MAVLink_param_set_message(1, 1, PARAM.encode(), 4.0, mavlink.MAV_PARAM_TYPE_REAL32))
    gcs.send_raw(captured)
    bench.run(0.1)
    assert bench.param() == pytest.approx(4.0)
    gcs.conn.mav.param_set_send(1, 1, PARAM.encode(), 2.0, mavlink.MAV_PARAM_TYPE_REAL32)
    bench.run(0.1)
    # WHEN the captured packet is sent again, from the client's socket and from a new one
    gcs.send_raw(captured)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        attacker.sendto(captured, ("127.0.0.1", bench.port))
        bench.run(0.1)
    # THEN both are refused as replays (the streams' timestamps are the vehicle's, not one peer's)
    assert bench.param() == pytest.approx(2.0)
    assert bench.signing.counts["refused_replay"] == 2


def _signed_packet(message, key: bytes, link_id: int, timestamp: int, sysid: int = 255) -> bytes:
    """`message` signed with `key` at `timestamp`, by pymavlink's own signing."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = link_id, timestamp
    return message.pack(mav)


def test_a_new_stream_more_than_a_minute_old_is_refused_and_a_forged_timestamp_locks_nobody_out(bench):
    gcs = bench.client(KEY, link_id=3)
    bench.run(0.1)
    now = bench.signing.now_ticks()
    param_set = mavlink.MAVLink_param_set_message(1, 1, PARAM.encode(), 6.0, mavlink.MAV_PARAM_TYPE_REAL32)
    # a recording two minutes old on a stream the vehicle has not seen: pymavlink's new-stream rule
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        attacker.sendto(_signed_packet(param_set, KEY, 7, now - 120 * 100_000), ("127.0.0.1", bench.port))
        # a packet on the client's stream, far in the future, signed with another key
        attacker.sendto(_signed_packet(param_set, OTHER_KEY, 3, now + 10**12), ("127.0.0.1", bench.port))
        bench.run(0.1)
    assert bench.param() != pytest.approx(6.0)
    counts = bench.signing.counts
    assert counts["refused_replay"] == 1 and counts["refused_bad_signature"] == 1
    # the client's stream was not pushed ahead: its next write is accepted
    gcs.conn.mav.param_set_send(1, 1, PARAM.encode(), 5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    bench.run(0.1)
    assert bench.param() == pytest.approx(5.0)


@pytest.mark.parametrize("bench", [{"unsigned": "read"}], indirect=True)
def test_under_the_read_policy_an_unsigned_peer_reads_telemetry_params_and_missions_but_writes_nothing(bench):
    signed = bench.client(KEY)
    bench.run(0.1)
    upload(bench, signed, waypoints(2))
    reader = bench.client()
    bench.run(1.0)
    telemetry = reader.take()
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= {m.get_type() for m in telemetry}
    assert all(signed_on_wire(m) for m in telemetry)  # signed, which an unsigned client reads all the same
    # reads are answered
    reader.conn.mav.param_request_read_send(1, 1, PARAM.encode(), -1)
    reader.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    reader.conn.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    bench.run(0.3)
    got = reader.take()
    assert [m.param_id for m in got if m.get_type() == "PARAM_VALUE"] == [PARAM]
    assert [m.result for m in got if m.get_type() == "COMMAND_ACK"] == [mavlink.MAV_RESULT_ACCEPTED]
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in got)
    assert [m.count for m in got if m.get_type() == "MISSION_COUNT"] == [2]
    # writes are not, and the peer is told once
    before = bench.param()
    reader.conn.mav.param_set_send(1, 1, PARAM.encode(), before + 1, mavlink.MAV_PARAM_TYPE_REAL32)
    reader.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM)
    reader.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    reader.conn.mav.mission_clear_all_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    bench.run(0.3)
    got = reader.take()
    assert bench.param() == before and not bench.sitl.firmware.armed
    assert len(bench.sitl.firmware.missions.mission(mavlink.MAV_MISSION_TYPE_MISSION).items) == 2
    assert not [m for m in got if m.get_type() in ("COMMAND_ACK", "PARAM_VALUE", "MISSION_ACK")]
    assert [m.text for m in got if m.get_type() == "STATUSTEXT"] == ["Signing: unsigned PARAM_SET refused"]
    assert any(m.get_type() == "ATTITUDE" for m in got)  # the interval request did not stop it
    counts = bench.signing.counts
    assert counts["refused_unsigned"] == 4 and counts["unsigned_read"] >= 4


def test_setup_signing_while_off_turns_signing_on_and_the_key_survives_a_restart(monkeypatch, tmp_path):
    bench = Bench(monkeypatch, SigningConfig(), state_dir=tmp_path)
    try:
        gcs = bench.client()
        bench.run(0.1)
        assert not signed_on_wire(gcs.take("HEARTBEAT")[-1])
        # WHEN a GCS sends SETUP_SIGNING (as MAVProxy's `signing setup`: unsigned, then signs itself)
        gcs.conn.mav.setup_signing_send(1, 1, list(KEY), timestamp_of(time.time_ns()))
        bench.run(0.1)
        gcs.conn.setup_signing(KEY, sign_outgoing=True)
        gcs.take()
        bench.run(1.2)
        # THEN the vehicle signs with the key (the client verifies it) and takes the client's writes
        beats = gcs.take("HEARTBEAT")
        assert beats and all(m.get_signed() for m in beats)
        gcs.conn.mav.param_set_send(1, 1, PARAM.encode(), 2.5, mavlink.MAV_PARAM_TYPE_REAL32)
        bench.run(0.1)
        assert bench.param() == pytest.approx(2.5) and bench.signing.counts["key_changes"] == 1
        reached = bench.signing.timestamp()
    finally:
        bench.close()
    # AND the key is in the state file (owner-only), with a timestamp at least that reached
    record, problem = VehicleStateFile(tmp_path).load_signing()
    assert problem is None and record.secret_key == KEY and record.timestamp >= reached
    assert stat.S_IMODE((tmp_path / "slidequad-state.json").stat().st_mode) == 0o600
    restarted = Bench(monkeypatch, SigningConfig(), state_dir=tmp_path)
    try:
        assert restarted.signing.enabled
        # a minute past the stored timestamp: nothing signed before the restart is new enough for a new stream
        assert restarted.signing.timestamp() >= record.timestamp + 60 * 100_000
    finally:
        restarted.close()


def test_setup_signing_is_refused_unsigned_while_on_and_when_armed_and_zeros_turn_signing_off(monkeypatch, tmp_path):
    bench = Bench(monkeypatch, SigningConfig(KEY), state_dir=tmp_path)
    try:
        intruder, gcs = bench.client(), bench.client(KEY, sysid=250)
        bench.run(0.1)
        intruder.conn.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)
        bench.run(0.1)
        assert bench.signing.enabled and bench.signing.counts["key_changes"] == 0
        assert bench.signing.counts["refused_unsigned"] >= 1
        # armed, even a signed SETUP_SIGNING is refused, with a reason
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM)
        bench.run(0.1)
        gcs.take()
        gcs.conn.mav.setup_signing_send(1, 1, [0] * 32, 0)
        bench.run(0.1)
        assert bench.signing.enabled and bench.signing.counts["setup_refused"] == 1
        assert "Signing: SETUP_SIGNING refused, disarm first" in [m.text for m in gcs.take("STATUSTEXT")]
        # disarmed, a signed one with a key of zeros turns signing off and forgets the key
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM)
        bench.run(0.1)
        gcs.conn.mav.setup_signing_send(1, 1, [0] * 32, 0)
        bench.run(0.1)
        assert not bench.signing.enabled and bench.signing.counts["key_changes"] == 1
        assert "Signing: off" in [m.text for m in gcs.take("STATUSTEXT")]
    finally:
        bench.close()
    assert VehicleStateFile(tmp_path).load_signing() == (None, None)
    assert "signing" not in json.loads((tmp_path / "slidequad-state.json").read_text())


@pytest.mark.parametrize("bench", [{"setup": False}], indirect=True)
def test_with_the_key_fixed_even_a_signed_setup_signing_is_refused(bench):
    gcs = bench.client(KEY)
    gcs.conn.mav.setup_signing_send(1, 1, list(OTHER_KEY), 0)
    bench.run(0.1)
    assert bench.signing.enabled and bench.signing.counts["setup_refused"] == 1
    assert "Signing: SETUP_SIGNING refused, key fixed" in [m.text for m in gcs.take("STATUSTEXT")]


def test_the_state_file_keeps_the_signing_section_across_other_saves_and_reports_a_damaged_one(tmp_path):
    state = VehicleStateFile(tmp_path)
    state.save_signing(KEY, 1234)
    from firmware_sim.emulator_params import default_store
    state.save_params(default_store())
    assert state.load_signing()[0].secret_key == KEY
    document = json.loads(state.path.read_text())
    document["signing"]["secret_key"] = "zz"
    state.path.write_text(json.dumps(document))
    record, problem = state.load_signing()
    assert record is None and "signing section" in problem


def test_the_command_line_gives_one_key_from_a_passphrase_hex_or_a_file_and_refuses_a_bad_one(tmp_path, capsys):
    parse = sitl_cli.build_parser().parse_args
    assert sitl_cli.signing_of(parse(["--signing-passphrase", "sliding arms"])) == SigningConfig(KEY)
    assert parse(["--signing-key", KEY.hex()]).signing_key == KEY
    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex() + "\n")
    args = parse(["--signing-key-file", str(key_file), "--signing-unsigned", "read", "--no-signing-setup"])
    assert sitl_cli.signing_of(args) == SigningConfig(KEY, "read", False)
    assert parse([]).signing_key is None
    for bad in (["--signing-key", "12"], ["--signing-key", KEY.hex(), "--signing-passphrase", "x"],
                ["--signing-passphrase", ""]):
        with pytest.raises(SystemExit) as exit_info:
            parse(bad)
        assert exit_info.value.code == 2
    assert "a signing passphrase may not be empty" in capsys.readouterr().err
