"""Log download (LOG_REQUEST_LIST / LOG_ENTRY, LOG_REQUEST_DATA / LOG_DATA, LOG_ERASE, LOG_REQUEST_END)
as PX4's and ArduPilot's log handlers serve it, including their answers to bad requests.

The server alone, socket-free: requests go through real MAVLink encoding and decoding, and what
it sends (one tick at a time, `tick`) is collected. The logs are files of known bytes in a log
store laid out as the vehicle lays it out. A last test downloads the ULog of a real flight over
loopback UDP from an in-process lockstep vehicle.
"""

from __future__ import annotations

import functools
import os
import random

import pytest


os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from firmware_sim import sitl as sitl_module  # noqa: E402
from firmware_sim.mavlink.log_transfer import CHUNK_BYTES, CHUNKS_PER_TICK, LogTransfer  # noqa: E402
from firmware_sim.mavlink.vehicle import MavlinkVehicle  # noqa: E402
from firmware_sim.runtime.clock import FakeClock  # noqa: E402
from firmware_sim.runtime.log_store import DATAFLASH, ULOG, LogStore  # noqa: E402
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig  # noqa: E402
from tests.mavlink.lockstep_gcs import Gcs, free_udp_port, of_type

mavlink = mavutil.mavlink
SIZES = (50_000, 90 * 40, 123)  # a log of several ticks' share, one ending exactly on a chunk, a short one


class Bench:
    def __init__(self, store: LogStore, ardupilot: bool = False):
        self.sent: list = []
        self.texts: list = []
        self.armed = False
        self.server = LogTransfer(store, 1, 1, lambda m, peer: self.sent.append((peer, m)),
                                  lambda peer, ms: self.sent.extend((peer, m) for m in ms),
                                  clock_us=lambda: 0, ardupilot=ardupilot, armed=lambda: self.armed,
                                  status_text=lambda severity, text, peer: self.texts.append((severity, text, peer)))
        self._encoder = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._decoder = mavlink.MAVLink(None)

    def send(self, message, peer="gcs") -> None:
        (decoded,) = self._decoder.parse_buffer(message.pack(self._encoder))
        self.server.handle(decoded, peer, 0)

    def tick(self, n: int = 1) -> list:
        """What `n` transmit ticks send, as decoded off the wire."""
        out = []
        for _ in range(n):
            self.sent.clear()
            self.server.send_due()
            out += [(peer, self._decoder.parse_buffer(m.pack(mavlink.MAVLink(None, 1, 1)))[0]) for peer, m in self.sent]
        return [m for _, m in out]

    def drain(self) -> list:
        out = []
        while self.server.busy:
            out += self.tick()
        return out

    def download(self, log_id: int, offset: int = 0, count: int = 0xFFFFFFFF, peer="gcs") -> list:
        self.send(mavlink.MAVLink_log_request_data_message(1, 1, log_id, offset, count), peer)
        return self.drain()


def make_logs(tmp_path, kind: str) -> tuple[LogStore, list[bytes]]:
    """Three logs of random bytes, in two run directories, named as the profile names them."""
    rng = random.Random(7)
    contents = [rng.randbytes(n) for n in SIZES]
    names = ("10_00_00.ulg", "10_05_00.ulg", "09_00_00.ulg") if kind == ULOG else \
        ("00000001.BIN", "00000002.BIN", "00000003.BIN")
    for run_dir, name, data in zip(("2026-01-01_10-00-00", "2026-01-01_10-00-00", "2026-01-02_09-00-00"),
                                   names, contents):
        (tmp_path / run_dir).mkdir(exist_ok=True)
        (tmp_path / run_dir / name).write_bytes(data)
    return LogStore(tmp_path, kind), contents


def assemble(chunks, size: int) -> bytes:
    data = bytearray(size)
    for m in chunks:
        data[m.ofs:m.ofs + m.count] = bytes(m.data[:m.count])
    return bytes(data)


@pytest.fixture
def px4(tmp_path):
    store, contents = make_logs(tmp_path, ULOG)
    return Bench(store), contents


def test_an_empty_store_is_listed_as_one_entry_with_no_logs(tmp_path):
    bench = Bench(LogStore(tmp_path / "none", ULOG))
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    (entry,) = bench.drain()
    assert (entry.get_type(), entry.id, entry.num_logs, entry.last_log_num, entry.size) == ("LOG_ENTRY", 0, 0, 0, 0)


def test_px4_lists_its_logs_oldest_first_from_id_0(px4, tmp_path):
    bench, contents = px4
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    entries = bench.drain()
    assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in entries] == [
        (0, 3, 2, SIZES[0]), (1, 3, 2, SIZES[1]), (2, 3, 2, SIZES[2])]
    assert entries[0].time_utc == int((tmp_path / "2026-01-01_10-00-00" / "10_00_00.ulg").stat().st_mtime)
    # a range is clamped into the list
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 1, 1))
    assert [(e.id, e.last_log_num) for e in bench.drain()] == [(1, 1)]
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 7, 9))
    assert [(e.id, e.last_log_num) for e in bench.drain()] == [(2, 2)]


def test_ardupilot_lists_its_log_numbers(tmp_path):
    store, _ = make_logs(tmp_path, DATAFLASH)
    bench = Bench(store, ardupilot=True)
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs, e.last_log_num) for e in bench.drain()] == [(1, 3, 3), (2, 3, 3), (3, 3, 3)]


def test_a_log_comes_down_whole_in_90_byte_chunks_streamed_not_one_per_request(px4):
    bench, contents = px4
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF))
    first = bench.tick()
    assert len(first) == CHUNKS_PER_TICK and bench.server.busy  # the stream goes on over the next ticks
    chunks = first + bench.drain()
    assert [m.ofs for m in chunks] == list(range(0, SIZES[0], CHUNK_BYTES))
    assert all(m.count == CHUNK_BYTES for m in chunks[:-1]) and chunks[-1].count == SIZES[0] % CHUNK_BYTES
    assert assemble(chunks, SIZES[0]) == contents[0]


def test_a_log_ending_on_a_chunk_ends_with_its_last_full_chunk(px4):
    bench, contents = px4
    chunks = bench.download(1)
    assert [m.count for m in chunks] == [CHUNK_BYTES] * 40 and assemble(chunks, SIZES[1]) == contents[1]


def test_a_range_comes_down_as_asked_and_an_offset_past_the_end_gets_count_0(px4):
    bench, contents = px4
    chunks = bench.download(0, offset=1000, count=200)
    assert [(m.ofs, m.count) for m in chunks] == [(1000, 90), (1090, 90), (1180, 20)]
    assert b"".join(bytes(m.data[:m.count]) for m in chunks) == contents[0][1000:1200]
    # at, and far past, the end: one LOG_DATA, count 0, at the offset asked for
    for offset in (SIZES[0], 0xFFFFFFF0):
        (end,) = bench.download(0, offset=offset, count=90)
        assert (end.id, end.ofs, end.count) == (0, offset, 0)
    (empty,) = bench.download(0, offset=0, count=0)
    assert (empty.ofs, empty.count) == (0, 0)


def test_a_log_id_that_does_not_exist_is_ignored_and_the_download_goes_on(px4, tmp_path):
    bench, contents = px4
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF))
    chunks = bench.tick()
    for bad_id in (3, 0xFFFF):
        bench.send(mavlink.MAVLink_log_request_data_message(1, 1, bad_id, 0, 0xFFFFFFFF))
    chunks += bench.drain()
    assert {m.id for m in chunks} == {0} and assemble(chunks, SIZES[0]) == contents[0]
    assert bench.download(5) == []
    # nor do absurd ranges change anything stored
    for offset, count in ((0xFFFFFFFF, 0xFFFFFFFF), (SIZES[0] - 1, 0xFFFFFFFF), (10, 0)):
        bench.download(0, offset=offset, count=count)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_px4_steers_the_stream_to_a_new_overlapping_range_at_once(px4):
    bench, contents = px4
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF))
    bench.tick()
    # a client re-asking for a gap it saw: the stream goes there and ends with that range
    chunks = bench.download(0, offset=45, count=180)
    assert [(m.ofs, m.count) for m in chunks] == [(45, 90), (135, 90)]
    assert b"".join(bytes(m.data[:m.count]) for m in chunks) == contents[0][45:225]


def test_ardupilot_finishes_a_stream_before_taking_another_request(tmp_path):
    store, contents = make_logs(tmp_path, DATAFLASH)
    bench = Bench(store, ardupilot=True)
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 1, 0, 0xFFFFFFFF))
    first = bench.tick()
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 1, 45, 180))  # the same link: silently dropped
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 2, 0, 90), peer="other")
    chunks = first + bench.drain()
    assert assemble(chunks, SIZES[0]) == contents[0] and {m.id for m in chunks} == {1}
    assert [(text, peer) for _, text, peer in bench.texts] == [("Log download in progress", "other")]


def test_a_list_request_during_a_stream_ends_it_on_px4_and_is_refused_on_ardupilot(px4, tmp_path):
    bench, _ = px4
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF))
    bench.tick()
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert {m.get_type() for m in bench.drain()} == {"LOG_ENTRY"}
    (tmp_path / "ap").mkdir()
    store, contents = make_logs(tmp_path / "ap", DATAFLASH)
    ardupilot = Bench(store, ardupilot=True)
    ardupilot.send(mavlink.MAVLink_log_request_data_message(1, 1, 1, 0, 0xFFFFFFFF))
    first = ardupilot.tick()
    ardupilot.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    rest = ardupilot.drain()
    assert {m.get_type() for m in rest} == {"LOG_DATA"} and assemble(first + rest, SIZES[0]) == contents[0]
    assert [text for _, text, _ in ardupilot.texts] == ["Log download in progress"]


def test_ardupilot_refuses_log_download_while_armed_once_per_armed_spell(tmp_path):
    store, _ = make_logs(tmp_path, DATAFLASH)
    bench = Bench(store, ardupilot=True)
    bench.armed = True
    for _ in range(3):
        bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    bench.send(mavlink.MAVLink_log_erase_message(1, 1))
    assert bench.drain() == [] and len(store.entries()) == 3
    assert [(s, t) for s, t, _ in bench.texts] == [(mavlink.MAV_SEVERITY_ERROR, "Disarm for log download")]
    bench.armed = False
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert len(bench.drain()) == 3


def test_request_end_stops_the_stream_and_erase_removes_every_finished_log(px4, tmp_path):
    bench, _ = px4
    bench.send(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF))
    bench.tick()
    assert bench.server.busy
    bench.send(mavlink.MAVLink_log_request_end_message(1, 1))
    assert not bench.server.busy and bench.tick() == []
    store = LogStore(tmp_path, ULOG)
    store_open = bench.server._store
    store_open.open_path = store.entries()[2].path  # the log being written stays
    bench.send(mavlink.MAVLink_log_erase_message(1, 1))
    assert [e.path.name for e in store.entries()] == ["09_00_00.ulg"]
    bench.send(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs) for e in bench.drain()] == [(0, 1)]


def test_a_request_for_another_system_is_not_ours(px4):
    bench, _ = px4
    bench.send(mavlink.MAVLink_log_request_list_message(2, 1, 0, 0xFFFF))
    bench.send(mavlink.MAVLink_log_erase_message(2, 1))
    assert bench.drain() == [] and len(bench.server._store.entries()) == 3


def test_the_flights_ulog_downloads_over_udp_byte_for_byte(tmp_path, monkeypatch):
    port, wall = free_udp_port(), FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                        functools.partial(MavlinkVehicle, housekeeping_clock_us=wall.now_us))
    with Sitl(SitlConfig(timing="lockstep", seed=1, log_dir=tmp_path,
                         link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),)))) as sitl:
        gcs = Gcs(sitl, port, wall)
        gcs.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.run(3.0)
        assert sitl.firmware.arm(sitl.now_us()).accepted
        gcs.run(1.0)
        refusal = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 99)  # no such mode: the link's own refusal text
        assert [m.text for m in of_type(refusal, "STATUSTEXT")] == ["Mode not supported"]
        gcs.run(1.0)
        sitl.firmware.disarm(sitl.now_us(), force=True)
        gcs.run(0.1)
        gcs.conn.mav.log_request_list_send(1, 1, 0, 0xFFFF)
        (entry,) = of_type(gcs.run(0.1), "LOG_ENTRY")
        gcs.conn.mav.log_request_data_send(1, 1, entry.id, 0, 0xFFFFFFFF)
        ticks_needed = entry.size // (CHUNK_BYTES * CHUNKS_PER_TICK) + 1
        chunks = of_type(gcs.run(0.004 * ticks_needed + 0.1), "LOG_DATA")
        gcs.close()
    (path,) = tmp_path.glob("*/*.ulg")
    assert entry.size == path.stat().st_size and assemble(chunks, entry.size) == path.read_bytes()
    # the copy is a ULog with the link's status text among its logged messages
    ulog = pytest.importorskip("pyulog").ULog(str(path))
    assert ("WARNING", "Mode not supported") in [(m.log_level_str(), m.message) for m in ulog.logged_messages]
