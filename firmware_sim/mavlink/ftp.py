"""MAVLink FTP for the files the vehicle serves: the component metadata, read-only, the
parameter file `@PARAM/param.pck` (param_pack.py), read and written, and read-only directories
(the onboard logs under `@MAV_LOG`, log_files.py), listed and read.

What a ground station needs to download a file (mavlink-devguide services/ftp.md): OpenFileRO,
ReadFile, BurstReadFile, TerminateSession and ResetSessions; to upload one, CreateFile (or
OpenFileWO), WriteFile and TerminateSession, which PX4 and ArduPilot accept for their parameter
file only, as we do; ListDirectory for a directory a handler serves. Any other command (removing,
CRC, listing elsewhere) is NAKed UnknownCommand at once, a path not served FileNotFound, and
creating any other file FileProtected, so a client falls back at once instead of waiting out its
retries.

A listing (PX4's format) answers from the entry index in the request's offset with as many entries
as fit the payload, each a type letter and a NUL-terminated name, `F` files with a tab and their
size, `D` directories; an offset past the last entry is NAKed EndOfFile.

Replies go to the requester. A burst sends the rest of the file from the requested offset in
packets of the size asked for (at most 239 bytes), at most BURST_MAX_PACKETS of them (a log of
megabytes comes in bursts of 61 KB, each answered in one tick), the last one flagged
burst_complete, after which the client asks for the next burst from where it got to; a packet
shorter than that size, or an EndOfFile NAK when the file ends exactly on a packet, tells the
client it has the end (as PX4's and ArduPilot's servers do). Each packet of a burst counts the
sequence number on by one. A request repeated byte for byte (a client's retry after a lost
reply) is answered with the same replies, not done twice, so a retried open does not leak a
session (PX4 keeps its last reply for the same reason). Sessions are a handful of open files,
numbered as the client proposes when that number is free (ArduPilot takes the client's; MAVProxy
routes replies by it; MAVSDK, QGC and pymavlink adopt ours), each a snapshot of its bytes
taken at the open (a parameter set during a download cannot splice two versions, PX4's reason
for the same). An upload collects its writes at their offsets (in any order, a retry
overwriting) and hands the file to its owner at TerminateSession: ACK if it took it, NAK Fail if
it refused it or a byte is missing. ResetSessions drops uploads unapplied.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence

from pymavlink.dialects.v20 import common as mavlink

OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_LIST_DIRECTORY, OP_OPEN_FILE_RO, OP_READ_FILE = 1, 2, 3, 4, 5
OP_BURST_READ_FILE = 15
OP_CREATE_FILE, OP_WRITE_FILE, OP_OPEN_FILE_WO = 6, 7, 11
OP_ACK, OP_NAK = 128, 129
ERR_FAIL, ERR_INVALID_SESSION, ERR_NO_SESSIONS_AVAILABLE, ERR_EOF, ERR_UNKNOWN_COMMAND = 1, 4, 5, 6, 7
ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 9, 10
MAX_SESSIONS = 4
DATA_MAX = 239  # bytes of data in one FILE_TRANSFER_PROTOCOL payload
_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
_PAYLOAD_BYTES = 251  # FILE_TRANSFER_PROTOCOL.payload
MAX_UPLOAD_BYTES = 0xFFFF  # the parameter file's length is a u16
BURST_MAX_PACKETS = 256   # 61 KB at 239 bytes: the largest metadata file comes in one burst


class VirtualFile(Protocol):
    """A file made on demand (the parameter file): `claims(path)` says whether `path` is it,
    `content(path, block_size)` gives its bytes for a download (None: refused), `write(data)`
    applies an upload (raises ValueError when refusing it)."""

    def claims(self, path: str) -> bool: ...

    def content(self, path: str, block_size: int) -> bytes | None: ...

    def write(self, data: bytes) -> None: ...


class Directory(Protocol):
    """Read-only files under a directory of their own (the onboard logs): `listing(path)` gives a
    directory's entries as (name, size; None for a subdirectory), None when it is not one served;
    `content(path)` a file's bytes, None when it is not one served."""

    def listing(self, path: str) -> list[tuple[str, int | None]] | None: ...

    def content(self, path: str) -> bytes | None: ...


@dataclass
class _Upload:
    owner: VirtualFile
    data: bytearray = field(default_factory=bytearray)
    written: bytearray = field(default_factory=bytearray)  # 1 for each byte a write covered


def _normal(path: str) -> str:
    return path.strip("/")


class FtpServer:
    """Serves `files` (path -> content; a leading "/" is optional) read-only, `virtual` files, and
    `directories`."""

    def __init__(self, files: Mapping[str, bytes], virtual: Sequence[VirtualFile] = (),
                 directories: Sequence[Directory] = ()):
        self._files = {_normal(path): bytes(data) for path, data in files.items()}
        self._virtual = tuple(virtual)
        self._directories = tuple(directories)
        self._sessions: dict[int, bytes | _Upload] = {}
        self._last: dict[tuple[int, int], tuple[bytes, list]] = {}  # sender -> its last request, our answer

    def _owner(self, path: str) -> VirtualFile | None:
        return next((file for file in self._virtual if file.claims(path)), None)

    def replies(self, request: mavlink.MAVLink_file_transfer_protocol_message) -> list:
        """The FILE_TRANSFER_PROTOCOL messages answering `request`, addressed to its sender; a
        retransmission of the sender's last request (the same bytes) gets the same answer again."""
        payload = bytes(request.payload)
        sender = (request.get_srcSystem(), request.get_srcComponent())
        last = self._last.get(sender)
        if last is not None and last[0] == payload:
            return last[1]
        answer = self._answer(request, payload)
        self._last[sender] = (payload, answer)
        return answer

    def _answer(self, request, payload: bytes) -> list:
        seq, session, opcode, size, _, _, _, offset = _HEADER.unpack_from(payload)
        data = payload[_HEADER.size:_HEADER.size + size]

        def reply(op, body=b"", *, of=session, at=offset, burst_complete=0, count=1):
            header = _HEADER.pack((seq + count) & 0xFFFF, of, op, len(body), opcode, burst_complete, 0, at)
            return mavlink.MAVLink_file_transfer_protocol_message(
                0, request.get_srcSystem(), request.get_srcComponent(),
                list((header + body).ljust(_PAYLOAD_BYTES, b"\0")))

        def nak(error):
            return [reply(OP_NAK, bytes([error]))]

        def open_session(content):
            if len(self._sessions) >= MAX_SESSIONS:
                return None
            opened = session if session not in self._sessions else min(set(range(256)) - set(self._sessions))
            self._sessions[opened] = content
            return opened

        path = data.split(b"\0", 1)[0].decode("ascii", "replace")
        if opcode == OP_LIST_DIRECTORY:
            entries = next((found for d in self._directories if (found := d.listing(path)) is not None), None)
            if entries is None:
                return nak(ERR_UNKNOWN_COMMAND)
            return [reply(*_listing(entries, offset))]
        if opcode == OP_OPEN_FILE_RO:
            owner = self._owner(path)
            content = self._files.get(_normal(path)) if owner is None else owner.content(path, DATA_MAX)
            if content is None and owner is None:
                content = next((found for d in self._directories if (found := d.content(path)) is not None), None)
            if content is None:
                return nak(ERR_FILE_NOT_FOUND if owner is None else ERR_FAIL)
            opened = open_session(content)
            if opened is None:
                return nak(ERR_NO_SESSIONS_AVAILABLE)
            return [reply(OP_ACK, struct.pack("<I", len(content)), of=opened, at=0)]
        if opcode in (OP_CREATE_FILE, OP_OPEN_FILE_WO):
            owner = self._owner(path)
            if owner is None:
                return nak(ERR_FILE_PROTECTED)
            opened = open_session(_Upload(owner))
            if opened is None:
                return nak(ERR_NO_SESSIONS_AVAILABLE)
            return [reply(OP_ACK, of=opened, at=0)]
        if opcode == OP_RESET_SESSIONS:
            self._sessions.clear()
            self._last.clear()  # no retry may revive a session
            return [reply(OP_ACK)]
        if opcode not in (OP_TERMINATE_SESSION, OP_READ_FILE, OP_BURST_READ_FILE, OP_WRITE_FILE):
            return nak(ERR_UNKNOWN_COMMAND)
        content = self._sessions.get(session)
        if content is None or (opcode != OP_TERMINATE_SESSION
                               and (opcode == OP_WRITE_FILE) != isinstance(content, _Upload)):
            return nak(ERR_INVALID_SESSION)
        if opcode == OP_TERMINATE_SESSION:
            del self._sessions[session]
            if isinstance(content, _Upload) and not self._finish(content):
                return nak(ERR_FAIL)
            return [reply(OP_ACK)]
        if opcode == OP_WRITE_FILE:
            if offset + len(data) > MAX_UPLOAD_BYTES:
                return nak(ERR_FAIL)
            end = offset + len(data)
            for buffer in (content.data, content.written):
                buffer.extend(bytes(max(0, end - len(buffer))))
            content.data[offset:end] = data
            content.written[offset:end] = b"\1" * len(data)
            return [reply(OP_ACK, struct.pack("<I", len(data)))]
        if offset >= len(content):
            return [reply(OP_NAK, bytes([ERR_EOF]), burst_complete=int(opcode == OP_BURST_READ_FILE))]
        chunk = min(size, DATA_MAX) if size else DATA_MAX
        if opcode == OP_READ_FILE:
            return [reply(OP_ACK, content[offset:offset + chunk])]
        starts = range(offset, min(len(content), offset + BURST_MAX_PACKETS * chunk), chunk)
        return [reply(OP_ACK, content[start:start + chunk], at=start,
                      burst_complete=int(n == len(starts) - 1), count=1 + n) for n, start in enumerate(starts)]

    @staticmethod
    def _finish(upload: _Upload) -> bool:
        """Hand a complete upload to its owner; False: a byte is missing or the owner refused it."""
        if 0 in upload.written:
            return False
        try:
            upload.owner.write(bytes(upload.data))
        except ValueError:
            return False
        return True


def _listing(entries: list[tuple[str, int | None]], offset: int) -> tuple[int, bytes]:
    """The ACK (or EndOfFile NAK) answering a listing from entry `offset`: the entries that fit."""
    if offset >= len(entries):
        return OP_NAK, bytes([ERR_EOF])
    body = b""
    for name, size in entries[offset:]:
        entry = (b"D" + name.encode() if size is None else b"F" + f"{name}\t{size}".encode()) + b"\0"
        if len(body) + len(entry) > DATA_MAX:
            break
        body += entry
    return OP_ACK, body
