"""MAVLink FTP, read-only, for the files the vehicle serves (the component metadata).

What a ground station needs to download a file (mavlink-devguide services/ftp.md): OpenFileRO,
ReadFile, BurstReadFile, TerminateSession and ResetSessions. Anything else (writing, listing,
CRC) is NAKed UnknownCommand at once, and a path not served FileNotFound, so a client looking
for another autopilot's files (MAVProxy and QGC try ArduPilot's @PARAM/param.pck for the
parameters) falls back to the parameter protocol at once instead of waiting out its retries.

Replies go to the requester. A burst sends the rest of the file from the requested offset in
packets of the size asked for (at most 239 bytes), the last one flagged burst_complete; a packet
shorter than that size, or an EndOfFile NAK when the file ends exactly on a packet, tells the
client it has the end (as PX4's and ArduPilot's servers do). Each packet of a burst counts the
sequence number on by one. Sessions are a handful of open files, each a snapshot of its bytes.
"""

from __future__ import annotations

import struct
from typing import Mapping

from pymavlink.dialects.v20 import common as mavlink

OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_OPEN_FILE_RO, OP_READ_FILE, OP_BURST_READ_FILE = 1, 2, 4, 5, 15
OP_ACK, OP_NAK = 128, 129
ERR_INVALID_SESSION, ERR_NO_SESSIONS_AVAILABLE, ERR_EOF, ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 4, 5, 6, 7, 10
MAX_SESSIONS = 4
DATA_MAX = 239  # bytes of data in one FILE_TRANSFER_PROTOCOL payload
_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
_PAYLOAD_BYTES = 251  # FILE_TRANSFER_PROTOCOL.payload


def _normal(path: str) -> str:
    return path.strip("/")


class FtpServer:
    """Serves `files` (path -> content; a leading "/" is optional) read-only."""

    def __init__(self, files: Mapping[str, bytes]):
        self._files = {_normal(path): bytes(data) for path, data in files.items()}
        self._sessions: dict[int, bytes] = {}

    def replies(self, request: mavlink.MAVLink_file_transfer_protocol_message) -> list:
        """The FILE_TRANSFER_PROTOCOL messages answering `request`, addressed to its sender."""
        payload = bytes(request.payload)
        seq, session, opcode, size, _, _, _, offset = _HEADER.unpack_from(payload)
        data = payload[_HEADER.size:_HEADER.size + size]

        def reply(op, body=b"", *, of=session, at=offset, burst_complete=0, count=1):
            header = _HEADER.pack((seq + count) & 0xFFFF, of, op, len(body), opcode, burst_complete, 0, at)
            return mavlink.MAVLink_file_transfer_protocol_message(
                0, request.get_srcSystem(), request.get_srcComponent(),
                list((header + body).ljust(_PAYLOAD_BYTES, b"\0")))

        def nak(error):
            return [reply(OP_NAK, bytes([error]))]

        if opcode == OP_OPEN_FILE_RO:
            content = self._files.get(_normal(data.split(b"\0", 1)[0].decode("ascii", "replace")))
            if content is None:
                return nak(ERR_FILE_NOT_FOUND)
            free = [s for s in range(MAX_SESSIONS) if s not in self._sessions]
            if not free:
                return nak(ERR_NO_SESSIONS_AVAILABLE)
            self._sessions[free[0]] = content
            return [reply(OP_ACK, struct.pack("<I", len(content)), of=free[0], at=0)]
        if opcode == OP_RESET_SESSIONS:
            self._sessions.clear()
            return [reply(OP_ACK)]
        if opcode not in (OP_TERMINATE_SESSION, OP_READ_FILE, OP_BURST_READ_FILE):
            return nak(ERR_UNKNOWN_COMMAND)
        content = self._sessions.get(session)
        if content is None:
            return nak(ERR_INVALID_SESSION)
        if opcode == OP_TERMINATE_SESSION:
            del self._sessions[session]
            return [reply(OP_ACK)]
        if offset >= len(content):
            return [reply(OP_NAK, bytes([ERR_EOF]), burst_complete=int(opcode == OP_BURST_READ_FILE))]
        chunk = min(size, DATA_MAX) if size else DATA_MAX
        if opcode == OP_READ_FILE:
            return [reply(OP_ACK, content[offset:offset + chunk])]
        starts = range(offset, len(content), chunk)
        return [reply(OP_ACK, content[start:start + chunk], at=start,
                      burst_complete=int(start + chunk >= len(content)), count=1 + n) for n, start in enumerate(starts)]
