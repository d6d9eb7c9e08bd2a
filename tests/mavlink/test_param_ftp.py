"""The parameters over MAVLink FTP: `@PARAM/param.pck` downloaded (read back by pymavlink's and
MAVProxy's own decoders, and one entry checked by hand against the format), and uploaded, applied
as PX4 applies it, announced by the parameter server and persisted; bad uploads refused with the
store untouched.

The FTP exchanges cross a real pymavlink encoder and decoder (test_mavlink_ftp_metadata.exchange);
MAVSDK's FTP client against a vehicle process is in tests/e2e/test_mavsdk_param_ftp.py.
"""

from __future__ import annotations

import functools
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.mavftp import MAVFTP

from firmware_sim import sitl as sitl_module
from firmware_sim.emulator_params import default_store
from firmware_sim.mavlink.ftp import (ERR_FAIL, ERR_FILE_PROTECTED, ERR_INVALID_SESSION, OP_ACK, OP_CREATE_FILE,
                                      OP_NAK, OP_OPEN_FILE_RO, OP_OPEN_FILE_WO, OP_READ_FILE, OP_RESET_SESSIONS,
                                      OP_TERMINATE_SESSION, OP_WRITE_FILE, FtpServer)
from firmware_sim.mavlink.identity import autopilot_version
from firmware_sim.mavlink.param_pack import MAGIC, MAGIC_WITH_DEFAULTS, ParamPackFile, pack
from firmware_sim.mavlink.params import BYTEWISE, C_CAST, ParamServer, int32_from_float_bytes
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.params import ParamKind
from tests.mavlink.dialect_client import Client
from tests.mavlink.ftp_exchange import exchange, request
from tests.mavlink.lockstep_gcs import free_udp_port, of_type


PCK = b"@PARAM/param.pck"
PCK_TYPES = {ParamKind.INT32: 3, ParamKind.FLOAT: 4}  # the format's INT32 and FLOAT


def bits(kind: ParamKind, value: float) -> bytes:
    return struct.pack("<i", int(value)) if kind is ParamKind.INT32 else struct.pack("<f", value)


def upload_file(entries, *, magic=MAGIC, num=None, length=None) -> bytes:
    """A param.pck as a client writes one (MAVProxy's and PX4's test's encoder): no name sharing,
    `entries` (name, type, packed value); num and length (total_params) as given or right."""
    body = b"".join(bytes([kind, (len(name) - 1) << 4]) + name.encode() + value for name, kind, value in entries)
    return struct.pack("<HHH", magic, len(entries) if num is None else num,
                       6 + len(body) if length is None else length) + body


def float_entry(name, value):
    return name, 4, struct.pack("<f", value)


def int_entry(name, value):
    return name, 3, struct.pack("<i", value)


class Vehicle:
    """A store with its param.pck file on an FTP server and its parameter server; the changes the
    file reports, and the PARAM_VALUEs the parameter server announces (`echoes`)."""

    def __init__(self, encoding=BYTEWISE):
        self.store = default_store()
        self.changes, self._announced = [], []
        self.file = ParamPackFile(self.store, on_change=lambda name, value: self.changes.append((name, value)))
        self.server = FtpServer({"metadata/general.json": b"{}"}, virtual=(self.file,))
        self.params = ParamServer(self.store, 1, 1, lambda message, target: self._announced.append(message),
                                  encoding=encoding)
        self.seq = 0

    @property
    def echoes(self) -> list:
        """Every PARAM_VALUE announced so far, the parameter server having looked at the store."""
        self.params.update(0)
        return self._announced

    def send(self, opcode, session=0, data=b"", size=None, offset=0) -> list[dict]:
        self.seq += 1
        return exchange(self.server, request(self.seq, opcode, session, data, size, offset))

    def download(self, path=PCK) -> bytes:
        (opened,) = self.send(OP_OPEN_FILE_RO, data=path)
        assert opened["opcode"] == OP_ACK, opened
        (size,) = struct.unpack("<I", opened["data"])
        data = b"".join(self.send(OP_READ_FILE, opened["session"], size=239, offset=at)[0]["data"]
                        for at in range(0, size, 239))
        assert self.send(OP_TERMINATE_SESSION, opened["session"])[0]["opcode"] == OP_ACK
        return data

    def upload(self, data: bytes, chunk=80, order=None, open_op=OP_CREATE_FILE) -> dict:
        """Write `data` to param.pck in chunks (in `order` of chunk indices); the TerminateSession answer."""
        (created,) = self.send(open_op, data=PCK)
        assert created["opcode"] == OP_ACK, created
        starts = list(range(0, len(data), chunk))
        for index in (range(len(starts)) if order is None else order):
            (written,) = self.send(OP_WRITE_FILE, created["session"], data[starts[index]:starts[index] + chunk],
                                   offset=starts[index])
            assert (written["opcode"], written["offset"]) == (OP_ACK, starts[index])
        (done,) = self.send(OP_TERMINATE_SESSION, created["session"])
        return done


# ---------------------------------------------------------------------- download


def test_the_download_decodes_with_pymavlink_and_mavproxy_to_the_stores_names_types_and_values():
    from MAVProxy.modules.lib import param_ftp as mavproxy_param_ftp

    vehicle = Vehicle()
    vehicle.store.set("MPC_XY_P", 1.3)
    vehicle.store.set("NAV_DLL_ACT", 2)
    data = vehicle.download()
    for decoded in (MAVFTP.ftp_param_decode(data), mavproxy_param_ftp.ftp_param_decode(data)):
        assert decoded is not None and not decoded.defaults
        # every parameter in table order, its type, and bit for bit the value PARAM_VALUE carries
        assert [(name.decode(), kind) for name, _, kind in decoded.params] == [
            (d.name, PCK_TYPES[d.kind]) for d in vehicle.store]
        for (_, value, _), definition in zip(decoded.params, vehicle.store):
            assert bits(definition.kind, value) == bits(definition.kind, vehicle.store.get(definition.name))
    assert struct.unpack_from("<HHH", data) == (MAGIC, len(vehicle.store), len(vehicle.store))


def test_one_entry_by_hand_against_the_format():
    # header u16 magic, num, total; entry: type | flags << 4, common_len | (name_len - 1) << 4, name, value
    store = default_store()
    first, second = list(store)[:2]
    assert (first.name, second.name, first.kind) == ("MC_ROLL_P", "MC_ROLL_I", ParamKind.FLOAT)
    data = pack(store)
    entry = bytes([4, 8 << 4]) + b"MC_ROLL_P" + struct.pack("<f", store.get("MC_ROLL_P"))
    shared = bytes([4, 8 | 0 << 4]) + b"I" + struct.pack("<f", store.get("MC_ROLL_I"))  # "MC_ROLL_" shared
    assert data[:6 + len(entry) + len(shared)] == struct.pack("<HHH", MAGIC, len(store), len(store)) + entry + shared


def test_with_defaults_the_changed_parameters_carry_their_default():
    vehicle = Vehicle()
    vehicle.store.set("MPC_XY_P", 1.3)
    vehicle.store.set("NAV_DLL_ACT", 2)
    data = vehicle.download(PCK + b"?withdefaults=1")
    assert struct.unpack_from("<H", data) == (MAGIC_WITH_DEFAULTS,)
    decoded = MAVFTP.ftp_param_decode(data)
    assert [(name.decode(), default) for name, default, _ in decoded.defaults] == [
        (d.name, pytest.approx(d.default, rel=1e-7)) for d in vehicle.store]
    assert dict((n.decode(), v) for n, v, _ in decoded.params)["NAV_DLL_ACT"] == 2
    # a default is sent only where it differs: 4 bytes each for the two changed ones (no padding here)
    unpadded = functools.partial(pack, vehicle.store, block_size=0xFFFF)
    assert len(unpadded(with_defaults=True)) - len(unpadded()) == 2 * 4


def value_offsets(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of each entry's value and default, walking the format (module notes of param_pack)."""
    spans, at = [], 6
    while at < len(data):
        if data[at] == 0:
            at += 1
            continue
        name_len = (data[at + 1] >> 4) + 1
        length = 8 if data[at] >> 4 else 4
        spans.append((at + 2 + name_len, length))
        at += 2 + name_len + length
    return spans


@pytest.mark.parametrize("block", [16, 239])
def test_padding_keeps_each_value_inside_one_read_block_and_decoders_skip_it(block):
    store = default_store()
    store.set("MPC_XY_P", 1.3)
    for with_defaults in (False, True):
        padded, unpadded = (pack(store, with_defaults=with_defaults, block_size=size) for size in (block, 0xFFFF))
        assert MAVFTP.ftp_param_decode(padded).params == MAVFTP.ftp_param_decode(unpadded).params
        spans = value_offsets(padded)
        assert len(spans) == len(store)
        assert all(start // block == (start + length - 1) // block for start, length in spans)
    assert len(pack(store, block_size=block)) > len(pack(store, block_size=0xFFFF))  # it did pad


def test_a_window_of_the_table_and_bad_queries():
    vehicle = Vehicle()
    data = vehicle.download(PCK + b"?start=2&count=3")
    assert struct.unpack_from("<HHH", data) == (MAGIC, 3, len(vehicle.store))
    window = [d.name for d in list(vehicle.store)[2:5]]
    assert [n.decode() for n, _, _ in MAVFTP.ftp_param_decode(data).params] == window
    for query in (b"?withdefaults=2", b"?start=%d" % len(vehicle.store), b"?count=65535"):
        (refused,) = vehicle.send(OP_OPEN_FILE_RO, data=PCK + query)
        assert (refused["opcode"], refused["data"]) == (OP_NAK, bytes([ERR_FAIL])), query
    assert vehicle.download(PCK + b"?unknown=1") == vehicle.download()


def test_the_download_is_a_snapshot_taken_at_the_open():
    vehicle = Vehicle()
    (opened,) = vehicle.send(OP_OPEN_FILE_RO, data=PCK)
    (size,) = struct.unpack("<I", opened["data"])
    vehicle.store.set("MPC_XY_P", 1.3)
    data = b"".join(vehicle.send(OP_READ_FILE, opened["session"], size=239, offset=at)[0]["data"]
                    for at in range(0, size, 239))
    assert data == pack(default_store())


# ---------------------------------------------------------------------- upload


def test_an_uploaded_entry_sets_its_parameter_echoes_it_and_reports_the_change():
    vehicle = Vehicle()
    data = upload_file([float_entry("MPC_XY_P", 1.95), int_entry("NAV_DLL_ACT", 3)])
    done = vehicle.upload(data, chunk=5, order=[2, 0, 1, 1, 3, 4, 5, 6, 7])  # out of order, one retried
    assert (done["opcode"], done["req_opcode"]) == (OP_ACK, OP_TERMINATE_SESSION)
    assert (vehicle.store.get("MPC_XY_P"), vehicle.store.get("NAV_DLL_ACT")) == (1.95, 3)  # the decimal meant
    assert vehicle.changes == [("MPC_XY_P", 1.95), ("NAV_DLL_ACT", 3)]
    # one PARAM_VALUE each, in the profile's encoding (px4: the int32's bytes), through the wire
    decoded = [mavlink.MAVLink(None).parse_buffer(m.pack(mavlink.MAVLink(None, 1, 1)))[0] for m in vehicle.echoes]
    assert [(m.param_id, m.param_type, m.param_index, m.param_count) for m in decoded] == [
        ("MPC_XY_P", mavlink.MAV_PARAM_TYPE_REAL32, vehicle.store.index("MPC_XY_P"), len(vehicle.store)),
        ("NAV_DLL_ACT", mavlink.MAV_PARAM_TYPE_INT32, vehicle.store.index("NAV_DLL_ACT"), len(vehicle.store))]
    assert decoded[0].param_value == pytest.approx(1.95) and int32_from_float_bytes(decoded[1].param_value) == 3
    # the same again changes nothing: no echo, no change
    assert vehicle.upload(data, open_op=OP_OPEN_FILE_WO)["opcode"] == OP_ACK
    assert len(vehicle.echoes) == len(vehicle.changes) == 2


def test_a_downloaded_file_uploads_back_as_px4s_round_trip():
    vehicle = Vehicle()
    vehicle.store.set("MPC_XY_P", 1.3)
    downloaded = bytearray(vehicle.download())
    downloaded[4:6] = struct.pack("<H", len(downloaded))  # an upload's total is its length
    vehicle.store.set("MPC_XY_P", 0.5)
    vehicle.store.set("NAV_DLL_ACT", 1)
    assert vehicle.upload(bytes(downloaded), chunk=239)["opcode"] == OP_ACK
    expected = default_store()
    expected.set("MPC_XY_P", 1.3)
    assert vehicle.store.values() == expected.values()


def test_types_convert_as_px4_converts_and_unknown_names_are_skipped():
    vehicle = Vehicle(encoding=C_CAST)
    data = upload_file([float_entry("NAV_DLL_ACT", 2.7), int_entry("MPC_XY_P", 3), ("SQ_CTRL_MODE", 1, b"\x01"),
                        float_entry("NO_SUCH_PARAM", 9.0)])
    assert vehicle.upload(data)["opcode"] == OP_ACK
    # a float into an integer truncated toward zero, integers (INT8 too) into either
    assert [vehicle.store.get(n) for n in ("NAV_DLL_ACT", "MPC_XY_P", "SQ_CTRL_MODE")] == [2, 3.0, 1]
    # announced in table order, as PX4's parameter manager walks its table
    names = sorted(("NAV_DLL_ACT", "MPC_XY_P", "SQ_CTRL_MODE"), key=vehicle.store.index)
    assert [m.param_id for m in vehicle.echoes] == names
    assert vehicle.echoes[names.index("NAV_DLL_ACT")].param_value == 2.0  # ardupilot: the integer cast to float


@pytest.mark.parametrize("data", [
    upload_file([float_entry("MPC_XY_P", 1.5)], magic=MAGIC_WITH_DEFAULTS),  # only plain files go up
    upload_file([float_entry("MPC_XY_P", 1.5)], length=6),  # total_params must be the length
    upload_file([float_entry("MPC_XY_P", 1.5)], num=2),  # fewer entries than said
    upload_file([float_entry("MPC_XY_P", 1.5)], num=0),  # more
    upload_file([float_entry("MPC_XY_P", 1.5), int_entry("NAV_DLL_ACT", 1)])[:-2],  # truncated
    upload_file([("MPC_XY_P", 4 | 1 << 4, struct.pack("<ff", 1.5, 1.5))]),  # flags
    upload_file([("MPC_XY_P", 5, b"\0\0\0\0")]),  # no type 5
    b"\x1b\x67\x01",  # not even a header
], ids=["defaults-magic", "length", "too-few", "too-many", "truncated", "flags", "type", "short"])
def test_a_malformed_upload_is_refused_and_changes_nothing(data):
    vehicle = Vehicle()
    done = vehicle.upload(data)
    assert (done["opcode"], done["data"]) == (OP_NAK, bytes([ERR_FAIL]))
    assert vehicle.store.values() == default_store().values() and not vehicle.echoes and not vehicle.changes


@pytest.mark.parametrize("bad", [float_entry("MPC_XY_P", 1e6), float_entry("NAV_DLL_ACT", float("nan")),
                                 float_entry("NAV_DLL_ACT", 2147483648.0), float_entry("MPC_XY_P", float("inf"))],
                         ids=["out-of-range", "nan-into-int", "beyond-int32", "inf"])
def test_a_refused_value_fails_the_upload_there_the_entries_before_it_staying_set(bad):
    vehicle = Vehicle()
    done = vehicle.upload(upload_file([int_entry("NAV_DLL_ACT", 1), bad, float_entry("COM_DISARM_LAND", 4.0)]))
    assert (done["opcode"], done["data"]) == (OP_NAK, bytes([ERR_FAIL]))
    assert vehicle.changes == [("NAV_DLL_ACT", 1)]  # PX4: applied as parsed, up to the refusal
    assert vehicle.store.get("COM_DISARM_LAND") == default_store().get("COM_DISARM_LAND")


def test_a_missing_chunk_refuses_the_upload():
    vehicle = Vehicle()
    done = vehicle.upload(upload_file([float_entry("MPC_XY_P", 1.5), float_entry("COM_DISARM_LAND", 4.0)]),
                          chunk=8, order=[0, 1, 3])
    assert (done["opcode"], done["data"]) == (OP_NAK, bytes([ERR_FAIL])) and not vehicle.changes


def test_only_the_parameter_file_is_writable_and_sessions_keep_their_direction():
    vehicle = Vehicle()
    for path in (b"metadata/general.json", b"fs/microsd/param.pck", PCK + b"x"):
        (refused,) = vehicle.send(OP_CREATE_FILE, data=path)
        assert (refused["opcode"], refused["data"]) == (OP_NAK, bytes([ERR_FILE_PROTECTED])), path
    (reading,) = vehicle.send(OP_OPEN_FILE_RO, data=PCK)
    (write,) = vehicle.send(OP_WRITE_FILE, reading["session"], b"\x1b\x67")
    assert (write["opcode"], write["data"]) == (OP_NAK, bytes([ERR_INVALID_SESSION]))
    (writing,) = vehicle.send(OP_CREATE_FILE, data=PCK)
    (read,) = vehicle.send(OP_READ_FILE, writing["session"], size=10)
    assert (read["opcode"], read["data"]) == (OP_NAK, bytes([ERR_INVALID_SESSION]))
    # a reset drops an upload unapplied
    vehicle.send(OP_WRITE_FILE, writing["session"], upload_file([float_entry("MPC_XY_P", 1.5)]))
    assert vehicle.send(OP_RESET_SESSIONS)[0]["opcode"] == OP_ACK
    assert vehicle.store.get("MPC_XY_P") == default_store().get("MPC_XY_P")


def test_autopilot_version_offers_ftp():
    for profile in PROFILES.values():
        assert autopilot_version(profile, 1).capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP


# ---------------------------------------------------------------------- over the wire


def test_an_upload_over_udp_is_echoed_to_every_peer_and_persisted(monkeypatch, tmp_path):
    port, wall = free_udp_port(), FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle", functools.partial(MavlinkVehicle,
                                                                         housekeeping_clock_us=wall.now_us))

    def start():
        return Sitl(SitlConfig(timing="lockstep", seed=1, state_dir=tmp_path,
                               link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),))))

    sitl = start()
    try:
        uploader, watcher = Client(sitl, port, wall, mavlink), Client(sitl, port, wall, mavlink)
        for client in (uploader, watcher):
            client.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                          0, 0, 0, 3))
        uploader.run(0.1)
        watcher.run(0.0)
        data = upload_file([float_entry("MPC_XY_P", 1.25)])
        uploader.send(request(0, OP_CREATE_FILE, data=PCK))
        (created,) = of_type(uploader.run(0.04), "FILE_TRANSFER_PROTOCOL")
        session = bytes(created.payload)[2]
        uploader.send(request(1, OP_WRITE_FILE, session, data=data))
        uploader.send(request(2, OP_TERMINATE_SESSION, session))
        replies = uploader.run(0.04)
        assert [bytes(m.payload)[3] for m in of_type(replies, "FILE_TRANSFER_PROTOCOL")] == [OP_ACK, OP_ACK]
        for seen in (replies, watcher.run(0.0)):
            assert [(m.param_id, m.param_value) for m in of_type(seen, "PARAM_VALUE")] == [
                ("MPC_XY_P", pytest.approx(1.25))]
    finally:
        sitl.close()
    restarted = start()
    try:
        assert restarted.store.get("MPC_XY_P") == 1.25
    finally:
        restarted.close()
