"""Component metadata over MAVLink FTP: the read-only FTP server, the metadata files, and the
COMPONENT_METADATA (and PROTOCOL_VERSION) answers a lockstep vehicle gives over UDP.

The FTP exchanges cross a real pymavlink encoder and decoder; the download by pymavlink's own
FTP client (MAVFTP) against a vehicle process is in tests/e2e/test_component_metadata.py.
"""

from __future__ import annotations

import json
import struct
import zlib

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.emulator_params import default_store
from slidequad_fc.params import ParamKind
from firmware_sim.mavlink.component_metadata import (GENERAL_PATH, MAVLINK_MSG_ID_COMPONENT_METADATA,
                                                     PARAMETERS_PATH, ComponentMetadata)
from firmware_sim.mavlink.ftp import (ERR_EOF, ERR_FILE_NOT_FOUND, ERR_FILE_PROTECTED, ERR_INVALID_SESSION,
                                      ERR_NO_SESSIONS_AVAILABLE, ERR_UNKNOWN_COMMAND, MAX_SESSIONS, OP_ACK,
                                      OP_BURST_READ_FILE, OP_CREATE_FILE, OP_NAK, OP_OPEN_FILE_RO, OP_OPEN_FILE_WO,
                                      OP_READ_FILE, OP_RESET_SESSIONS, OP_TERMINATE_SESSION, OP_WRITE_FILE,
                                      FtpServer)
from tests.mavlink.dialect_client import connect
from tests.mavlink.ftp_exchange import exchange, open_file, request
from tests.mavlink.lockstep_gcs import of_type


CONTENT = bytes(range(256)) * 3 + b"tail"  # 772 bytes


def test_open_answers_the_file_size_and_a_session_a_missing_path_file_not_found():
    server = FtpServer({"files/a.bin": CONTENT})
    reply = open_file(server, seq=7)
    assert (reply["opcode"], reply["req_opcode"], reply["seq"]) == (OP_ACK, OP_OPEN_FILE_RO, 8)
    assert struct.unpack("<I", reply["data"]) == (len(CONTENT),)
    assert open_file(server, b"/files/a.bin")["session"] != reply["session"]  # a leading "/" is the same file
    # the parameter file is the vehicle's own (test_param_ftp.py): a server without it says so at once
    nak = open_file(server, b"@PARAM/param.pck?withdefaults=1")
    assert (nak["opcode"], nak["data"]) == (OP_NAK, bytes([ERR_FILE_NOT_FOUND]))


def test_read_gives_the_bytes_asked_for_and_end_of_file_beyond():
    server = FtpServer({"files/a.bin": CONTENT})
    session = open_file(server)["session"]
    (reply,) = exchange(server, request(1, OP_READ_FILE, session, size=100, offset=700))
    assert (reply["opcode"], reply["offset"], reply["data"]) == (OP_ACK, 700, CONTENT[700:772])
    (reply,) = exchange(server, request(2, OP_READ_FILE, session, size=239, offset=0))
    assert reply["data"] == CONTENT[:239]
    (reply,) = exchange(server, request(3, OP_READ_FILE, session, size=80, offset=len(CONTENT)))
    assert (reply["opcode"], reply["data"]) == (OP_NAK, bytes([ERR_EOF]))


def test_a_burst_sends_the_rest_of_the_file_in_packets_of_the_size_asked_for():
    server = FtpServer({"files/a.bin": CONTENT})
    session = open_file(server)["session"]
    replies = exchange(server, request(10, OP_BURST_READ_FILE, session, size=80, offset=160))
    # packets of 80 bytes from 160 on, sequence numbers counting on, the last short and flagged
    assert [r["offset"] for r in replies] == list(range(160, len(CONTENT), 80))
    assert [r["seq"] for r in replies] == list(range(11, 11 + len(replies)))
    assert b"".join(r["data"] for r in replies) == CONTENT[160:]
    assert [r["burst_complete"] for r in replies] == [0] * (len(replies) - 1) + [1]
    assert {r["opcode"] for r in replies} == {OP_ACK} and {r["req_opcode"] for r in replies} == {OP_BURST_READ_FILE}
    # a burst from the end: EndOfFile, flagged complete
    (end,) = exchange(server, request(40, OP_BURST_READ_FILE, session, size=80, offset=len(CONTENT)))
    assert (end["opcode"], end["data"], end["burst_complete"]) == (OP_NAK, bytes([ERR_EOF]), 1)


def test_sessions_end_by_terminate_or_reset_and_are_limited():
    server = FtpServer({"files/a.bin": CONTENT})
    sessions = [open_file(server, seq=seq)["session"] for seq in range(MAX_SESSIONS)]
    assert len(set(sessions)) == MAX_SESSIONS
    assert open_file(server, seq=10)["data"] == bytes([ERR_NO_SESSIONS_AVAILABLE])
    (done,) = exchange(server, request(11, OP_TERMINATE_SESSION, sessions[0]))
    assert done["opcode"] == OP_ACK
    (stale,) = exchange(server, request(12, OP_READ_FILE, sessions[0], size=10))
    assert stale["data"] == bytes([ERR_INVALID_SESSION])
    assert open_file(server, seq=13)["opcode"] == OP_ACK
    (reset,) = exchange(server, request(3, OP_RESET_SESSIONS))
    assert reset["opcode"] == OP_ACK
    assert exchange(server, request(4, OP_READ_FILE, sessions[1], size=10))[0]["data"] == bytes([ERR_INVALID_SESSION])


def test_a_session_is_numbered_as_the_client_proposes_when_free():
    # MAVProxy picks its own number and routes the replies by it (ArduPilot adopts it)
    server = FtpServer({"files/a.bin": CONTENT})
    assert open_file(server, seq=0, session=133)["session"] == 133
    second = open_file(server, seq=1, session=133)["session"]  # taken: another one
    assert second != 133
    (read,) = exchange(server, request(2, OP_READ_FILE, 133, size=4))
    assert read["data"] == CONTENT[:4]


def test_a_retransmitted_request_gets_the_same_answer_and_is_not_done_twice():
    server = FtpServer({"files/a.bin": CONTENT})
    first = open_file(server, seq=5, session=9)
    assert open_file(server, seq=5, session=9) == first  # the retry after a lost ACK
    assert len({open_file(server, seq=6 + n)["session"] for n in range(MAX_SESSIONS - 1)}) == MAX_SESSIONS - 1
    assert open_file(server, seq=20)["data"] == bytes([ERR_NO_SESSIONS_AVAILABLE])  # one was taken by the first
    # after a reset the same request is a new one
    exchange(server, request(21, OP_RESET_SESSIONS))
    assert open_file(server, seq=5, session=9)["opcode"] == OP_ACK
    (read,) = exchange(server, request(22, OP_READ_FILE, 9, size=4))
    assert read["data"] == CONTENT[:4]


def test_listing_removing_and_the_rest_are_unknown_commands_and_the_served_files_read_only():
    server = FtpServer({"files/a.bin": CONTENT})
    for opcode in (3, 8, 9, 10, 12, 13, 14):  # list, remove, mkdir, rmdir, rename, truncate, CRC
        (reply,) = exchange(server, request(1, opcode, data=b"files/a.bin"))
        assert (reply["opcode"], reply["req_opcode"], reply["data"]) == (OP_NAK, opcode, bytes([ERR_UNKNOWN_COMMAND]))
    for opcode in (OP_CREATE_FILE, OP_OPEN_FILE_WO):  # only the parameter file takes writes (test_param_ftp.py)
        (reply,) = exchange(server, request(1, opcode, data=b"files/a.bin"))
        assert (reply["opcode"], reply["data"]) == (OP_NAK, bytes([ERR_FILE_PROTECTED]))
    (reply,) = exchange(server, request(1, OP_WRITE_FILE, data=b"abc"))  # no upload session open
    assert (reply["opcode"], reply["data"]) == (OP_NAK, bytes([ERR_INVALID_SESSION]))


# ---------------------------------------------------------------------- the metadata files


def test_the_general_file_names_the_parameter_file_with_its_crc():
    metadata = ComponentMetadata(default_store(), "0.1.0")
    general = json.loads(metadata.files[GENERAL_PATH])
    assert general["version"] == 1 and general["firmwareVersion"] == "0.1.0"
    (parameters,) = general["metadataTypes"]
    assert parameters["type"] == 1 and parameters["uri"] == f"mftp://{PARAMETERS_PATH}"
    assert parameters["fileCrc"] == zlib.crc32(metadata.files[PARAMETERS_PATH])
    message = metadata.message(5_000_000)
    assert (message.uri, message.file_crc, message.time_boot_ms) == (
        f"mftp://{GENERAL_PATH}", zlib.crc32(metadata.files[GENERAL_PATH]), 5000)


def test_every_parameter_is_described_and_the_control_modes_are_named():
    store = default_store()
    parameters = json.loads(ComponentMetadata(store, "0.1.0").files[PARAMETERS_PATH])["parameters"]
    described = {p["name"]: p for p in parameters}
    assert list(described) == [d.name for d in store]
    for definition in store:
        entry = described[definition.name]
        assert (entry["default"], entry["min"], entry["max"], entry["shortDesc"]) == (
            definition.default, definition.min_value, definition.max_value, definition.description)
        # the type QGC's FactMetaData knows, as the parameter goes on the wire; an Int32's numbers integers
        if definition.kind is ParamKind.INT32:
            assert entry["type"] == "Int32" and all(type(entry[k]) is int for k in ("default", "min", "max"))
        else:
            assert entry["type"] == "Float" and all(type(entry[k]) is float for k in ("default", "min", "max"))
    assert described["SQ_CTRL_MODE"]["type"] == described["NAV_DLL_ACT"]["type"] == "Int32"
    assert described["COM_DISARM_LAND"]["type"] == "Float"
    assert described["SQ_CTRL_MODE"]["values"] == [{"value": 0, "description": "Conventional"},
                                                   {"value": 1, "description": "Arm only"},
                                                   {"value": 2, "description": "Combined"}]
    assert "units" not in described["SQ_CTRL_MODE"]
    assert described["SIM_GPS_FAIL"]["values"] == [{"value": 0, "description": "Disabled"},
                                                   {"value": 1, "description": "Enabled"}]
    assert described["MPC_XY_VEL_MAX"]["units"] == "m/s"


# ---------------------------------------------------------------------- over the wire


def test_the_vehicle_answers_component_metadata_and_serves_its_files_over_ftp(lockstep_vehicle):
    client = connect(lockstep_vehicle, mavlink)
    # WHEN QGC's first request of its component-information step arrives
    replies = client.command(mavlink.MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_COMPONENT_METADATA)
    # THEN ACCEPTED, and COMPONENT_METADATA follows (an unknown id to pymavlink 2.4.50: read off the wire)
    (ack,) = [m for m in of_type(replies, "COMMAND_ACK") if m.command == mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    (raw,) = [m for m in replies if m.get_type() == f"UNKNOWN_{MAVLINK_MSG_ID_COMPONENT_METADATA}"]
    payload = bytes(raw.get_msgbuf()[10:-2]).ljust(108, b"\0")
    _, file_crc, uri = struct.unpack("<II100s", payload)
    uri = uri.rstrip(b"\0").decode()
    assert uri == f"mftp://{GENERAL_PATH}"
    # AND the file it names is served over FTP to this client, with that CRC
    path = uri.removeprefix("mftp://").encode()
    client.send(request(0, OP_OPEN_FILE_RO, data=path))
    (opened,) = of_type(client.run(0.04), "FILE_TRANSFER_PROTOCOL")
    size = struct.unpack_from("<I", bytes(opened.payload), 12)[0]
    client.send(request(1, OP_BURST_READ_FILE, bytes(opened.payload)[2], size=239))
    data = b"".join(bytes(m.payload)[12:12 + m.payload[4]] for m in of_type(client.run(0.04), "FILE_TRANSFER_PROTOCOL"))
    assert len(data) == size and zlib.crc32(data) == file_crc
    assert json.loads(data)["metadataTypes"][0]["uri"] == f"mftp://{PARAMETERS_PATH}"


def test_protocol_version_is_answered_by_request_message_and_by_its_own_command(lockstep_vehicle):
    client = connect(lockstep_vehicle, mavlink)
    for command, param1 in ((mavlink.MAV_CMD_REQUEST_MESSAGE, 300), (mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)):
        replies = client.command(command, param1)
        (ack,) = [m for m in of_type(replies, "COMMAND_ACK") if m.command == command]
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        (raw,) = [m for m in replies if m.get_type() == "UNKNOWN_300"]
        assert raw.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing: what the answer is for
        payload = bytes(raw.get_msgbuf()[10:-2]).ljust(22, b"\0")
        assert struct.unpack_from("<HHH", payload) == (200, 100, 200)
