"""MAVLink FTP requests from a ground station to an `FtpServer` and its replies back, through a real
pymavlink encoder and decoder."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.ftp import OP_OPEN_FILE_RO, FtpServer


GCS = (255, 190)
HEADER = struct.Struct("<HBBBBBBI")


def request(seq, opcode, session=0, data=b"", size=None, offset=0):
    header = HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset)
    return mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, list((header + data).ljust(251, b"\0")))


def exchange(server: FtpServer, message) -> list[dict]:
    """`message` from the GCS through the wire to `server`, and its replies back, decoded."""
    gcs, vehicle_side = mavlink.MAVLink(None, *GCS), mavlink.MAVLink(None, 1, 1)
    (received,) = mavlink.MAVLink(None).parse_buffer(message.pack(gcs))
    replies = []
    for reply in server.replies(received):
        (decoded,) = mavlink.MAVLink(None).parse_buffer(reply.pack(vehicle_side))
        assert (decoded.target_system, decoded.target_component) == GCS
        payload = bytes(decoded.payload)
        seq, session, opcode, size, req_opcode, burst_complete, _, offset = HEADER.unpack_from(payload)
        replies.append(dict(seq=seq, session=session, opcode=opcode, req_opcode=req_opcode, offset=offset,
                            burst_complete=burst_complete, data=payload[12:12 + size]))
    return replies


def open_file(server, path=b"files/a.bin", seq=0, session=0) -> dict:
    (reply,) = exchange(server, request(seq, OP_OPEN_FILE_RO, session, data=path))
    return reply
