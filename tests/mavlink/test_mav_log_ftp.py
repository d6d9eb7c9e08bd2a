"""The onboard logs over MAVLink FTP under `@MAV_LOG` (QGC's FTP log page), as PX4's FTP server lists
and serves its log root: the FTP server with the log directory, through real MAVLink encoding.
"""

from __future__ import annotations

import random
import struct

from firmware_sim.mavlink.ftp import (BURST_MAX_PACKETS, ERR_EOF, ERR_FILE_NOT_FOUND, ERR_FILE_PROTECTED,
                                      ERR_UNKNOWN_COMMAND, OP_ACK, OP_BURST_READ_FILE, OP_CREATE_FILE, OP_NAK,
                                      OP_OPEN_FILE_RO, FtpServer)
from firmware_sim.mavlink.log_files import MavLogDirectory
from firmware_sim.runtime.log_store import DATAFLASH, ULOG, LogStore
from tests.mavlink.ftp_exchange import exchange, open_file, request


OP_LIST = 3
RUNS = ("2026-01-01_10-00-00", "2026-01-02_09-00-00")


def server_with_logs(tmp_path, sizes=(5000, 70_000), kind=ULOG):
    rng = random.Random(3)
    contents = [bytes(rng.randrange(256) for _ in range(n)) for n in sizes]
    names = ("10_00_00.ulg", "09_00_00.ulg") if kind == ULOG else ("00000001.BIN", "00000002.BIN")
    for run, name, data in zip(RUNS, names, contents):
        (tmp_path / run).mkdir()
        (tmp_path / run / name).write_bytes(data)
        (tmp_path / run / "truth.csv").write_text("not a log\n")
    return FtpServer({}, directories=(MavLogDirectory(LogStore(tmp_path, kind)),)), contents, names


def listing(server, path: bytes, offset=0) -> dict:
    (reply,) = exchange(server, request(1, OP_LIST, data=path, offset=offset))
    return reply


def entries(reply) -> list[bytes]:
    return [e for e in reply["data"].split(b"\0") if e]


def test_mav_log_lists_the_run_directories_and_each_its_logs_with_their_sizes(tmp_path):
    server, contents, names = server_with_logs(tmp_path)
    top = listing(server, b"@MAV_LOG")
    assert (top["opcode"], entries(top)) == (OP_ACK, [b"D" + r.encode() for r in RUNS])
    assert entries(listing(server, b"/@MAV_LOG/")) == entries(top)
    inner = listing(server, f"@MAV_LOG/{RUNS[1]}".encode())
    assert entries(inner) == [f"F{names[1]}\t{len(contents[1])}".encode()]  # the log only, not truth.csv
    # past the last entry: EndOfFile, as PX4 ends a listing
    assert (listing(server, b"@MAV_LOG", offset=2)["opcode"], listing(server, b"@MAV_LOG", offset=2)["data"]) == \
        (OP_NAK, bytes([ERR_EOF]))


def test_an_empty_log_store_lists_as_end_of_file_and_other_directories_stay_unknown(tmp_path):
    server = FtpServer({}, directories=(MavLogDirectory(LogStore(tmp_path / "none", ULOG)),))
    assert (listing(server, b"@MAV_LOG")["opcode"], listing(server, b"@MAV_LOG")["data"]) == (OP_NAK, bytes([ERR_EOF]))
    for path in (b"/", b"@MAV_LOG/nope", b"@MAV_LOG/a/b"):
        assert listing(server, path)["data"] == bytes([ERR_UNKNOWN_COMMAND])


def test_a_log_comes_down_in_bursts_the_client_continues(tmp_path):
    server, contents, names = server_with_logs(tmp_path)
    opened = open_file(server, f"@MAV_LOG/{RUNS[1]}/{names[1]}".encode())
    assert struct.unpack("<I", opened["data"]) == (len(contents[1]),)
    data, offset, seq, bursts = bytearray(), 0, 10, 0
    while True:  # as pymavlink's, MAVSDK's and QGC's clients do: a new burst from where the last ended
        replies = exchange(server, request(seq, OP_BURST_READ_FILE, opened["session"], size=239, offset=offset))
        seq += len(replies) + 1
        bursts += 1
        if replies[-1]["opcode"] == OP_NAK:
            break
        assert len(replies) <= BURST_MAX_PACKETS and replies[-1]["burst_complete"] == 1
        for reply in replies:
            data[reply["offset"]:reply["offset"] + len(reply["data"])] = reply["data"]
        offset = replies[-1]["offset"] + len(replies[-1]["data"])
        if len(replies[-1]["data"]) < 239:
            break
    assert bytes(data) == contents[1] and bursts == -(-len(contents[1]) // (239 * BURST_MAX_PACKETS))


def test_only_the_logs_are_served_read_only_and_no_path_leaves_the_store(tmp_path):
    server, _, names = server_with_logs(tmp_path, kind=DATAFLASH)
    assert open_file(server, f"@MAV_LOG/{RUNS[0]}/{names[0]}".encode())["opcode"] == OP_ACK
    for path in (f"@MAV_LOG/{RUNS[0]}/truth.csv", f"@MAV_LOG/{RUNS[0]}/../{RUNS[1]}/{names[1]}",
                 f"@MAV_LOG/{names[0]}", "@MAV_LOG/../../etc/passwd"):
        nak = open_file(server, path.encode(), seq=2)
        assert (nak["opcode"], nak["data"]) == (OP_NAK, bytes([ERR_FILE_NOT_FOUND])), path
    (create,) = exchange(server, request(3, OP_CREATE_FILE, data=f"@MAV_LOG/{RUNS[0]}/{names[0]}".encode()))
    assert (create["opcode"], create["data"]) == (OP_NAK, bytes([ERR_FILE_PROTECTED]))
    assert [r["opcode"] for r in exchange(server, request(4, OP_OPEN_FILE_RO, data=b"@MAV_LOG"))] == [OP_NAK]
