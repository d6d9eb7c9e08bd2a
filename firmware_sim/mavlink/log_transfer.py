"""Log download over MAVLink: LOG_REQUEST_LIST / LOG_ENTRY, LOG_REQUEST_DATA / LOG_DATA, LOG_ERASE,
LOG_REQUEST_END, served from the onboard log store as PX4's and ArduPilot's log handlers serve it.

- The list: one LOG_ENTRY per log in the requested id range (clamped to the logs there are),
  each with the number of logs and the last id of the range; no logs at all is one LOG_ENTRY with
  id 0, num_logs 0. PX4's ids count from 0, ArduPilot's are its log numbers (runtime/log_store.py).
- The data: LOG_DATA of 90 bytes from the requested offset, each with its offset, streamed at the
  link's pace (not one per request) until `count` bytes or the end of the log, which a chunk
  shorter than 90 bytes marks; a request starting at or past the end gets one LOG_DATA with count
  0 at that offset (both autopilots answer so). A request for a log id that does not exist is
  ignored (no answer), the transfer under way going on.
- A second request while one is streaming: PX4 takes the new range at once (a client re-asking
  for a gap steers the stream); ArduPilot drops it until the stream has ended (and tells another
  link "Log download in progress"). A list request during a stream: PX4 ends the stream and lists;
  ArduPilot answers "Log download in progress" and goes on streaming.
- LOG_ERASE removes every finished log, LOG_REQUEST_END stops the stream; neither is answered.
- ArduPilot serves none of this while armed: "Disarm for log download", once per armed spell.

The stream is sent from the transmit task: at most `CHUNKS_PER_TICK` LOG_DATA each tick and no more
than `SLICE_US` of wall time (`ARMED_SLICE_US` while armed), so a download cannot starve the control
loop (PX4 bounds it by the link's free transmit buffer, ArduPilot by a count per loop). Packing a
LOG_DATA costs pymavlink about 15 us on an idle core (a third less with `fastcrc`, the `fast` extra).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.runtime.log_store import LogEntry, LogStore

CHUNK_BYTES = 90  # LOG_DATA.data
# LOG_DATA per transmit tick: 250 Hz x 200 x 90 B = 4.5 MB/s of log, about 5.5 MB/s on the wire
CHUNKS_PER_TICK = 200
SLICE_US = 2_000        # wall time per tick the stream may take on the ground, whatever the count
ARMED_SLICE_US = 500    # and in flight (PX4 serves a download while armed): the control loop comes first
ENTRIES_PER_TICK = 40
READ_BLOCK_BYTES = 1 << 16
ALL_LOGS = 0xFFFF


@dataclass
class _Stream:
    peer: object
    entry: LogEntry
    file: BinaryIO
    offset: int
    remaining: int
    block_start: int = 0
    block: bytes = b""
    done: bool = False

    def chunk(self) -> bytes:
        """The next up-to-90 bytes at `offset`, read from the file a block at a time."""
        if not self.block_start <= self.offset < self.block_start + len(self.block) \
                or self.offset + CHUNK_BYTES > self.block_start + len(self.block):
            self.file.seek(self.offset)
            self.block_start, self.block = self.offset, self.file.read(READ_BLOCK_BYTES)
        start = self.offset - self.block_start
        return self.block[start:start + min(CHUNK_BYTES, self.remaining)]


class LogTransfer:
    MESSAGE_TYPES = ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_ERASE", "LOG_REQUEST_END")

    def __init__(self, store: LogStore, system_id: int, component_id: int, send: Callable,
                 send_batch: Callable, *, clock_us: Callable[[], int], ardupilot: bool = False,
                 armed: Callable[[], bool] = lambda: False,
                 status_text: Callable | None = None):
        self._store, self._system_id, self._component_id = store, system_id, component_id
        self._send, self._send_batch, self._clock_us = send, send_batch, clock_us
        self._ardupilot, self._armed, self._status_text = ardupilot, armed, status_text
        self._listing: list[mavlink.MAVLink_log_entry_message] = []
        self._listing_peer = None
        self._stream: _Stream | None = None
        self._warned_armed = False

    @property
    def busy(self) -> bool:
        return bool(self._listing) or self._stream is not None

    def handle(self, msg, peer, now_us: int) -> None:
        if msg.target_system not in (0, self._system_id):
            return
        if self._ardupilot and self._armed():
            if not self._warned_armed and self._status_text is not None:
                self._status_text(mavlink.MAV_SEVERITY_ERROR, "Disarm for log download", peer)
            self._warned_armed = True
            return
        self._warned_armed = False
        kind = msg.get_type()
        if kind == "LOG_REQUEST_LIST":
            self._list(msg.start, msg.end, peer)
        elif kind == "LOG_REQUEST_DATA":
            self._request_data(msg.id, msg.ofs, msg.count, peer)
        elif kind == "LOG_ERASE":
            self._end_stream()
            self._store.erase()
        elif kind == "LOG_REQUEST_END":
            self._end_stream()

    def _list(self, start: int, end: int, peer) -> None:
        if self._stream is not None:
            if self._ardupilot:  # one transfer at a time
                if self._status_text is not None:
                    self._status_text(mavlink.MAV_SEVERITY_INFO, "Log download in progress", peer)
                return
            self._end_stream()  # PX4's handler does one thing at a time: listing ends the data stream
        entries = self._store.entries()
        if not entries:
            self._listing = [mavlink.MAVLink_log_entry_message(0, 0, 0, 0, 0)]
        else:
            if self._ardupilot:
                chosen = [e for e in entries if start <= e.id <= end]
            else:  # PX4 clamps both ends into the list
                last = len(entries) - 1
                chosen = entries[min(start, last):min(end, last) + 1]
            last_id = chosen[-1].id if chosen else 0
            self._listing = [mavlink.MAVLink_log_entry_message(e.id, len(entries), last_id, e.time_utc, e.size)
                             for e in chosen]
        self._listing_peer = peer

    def _request_data(self, log_id: int, offset: int, count: int, peer) -> None:
        stream = self._stream
        if stream is not None and self._ardupilot:
            if peer is not stream.peer and self._status_text is not None:
                self._status_text(mavlink.MAV_SEVERITY_INFO, "Log download in progress", peer)
            return
        if stream is not None and stream.entry.id == log_id and stream.peer is peer:
            entry, file = stream.entry, stream.file
        else:
            entry = self._store.entry(log_id)
            if entry is None:
                return  # both autopilots ignore a log they do not have
            try:
                file = open(entry.path, "rb")
            except OSError:
                return
            self._end_stream()
        remaining = min(max(0, entry.size - offset), count)
        self._stream = _Stream(peer, entry, file, offset, remaining)

    def _end_stream(self) -> None:
        if self._stream is not None:
            self._stream.file.close()
            self._stream = None

    def send_due(self) -> None:
        """Send what the list and the stream have due this tick, within the tick's share."""
        if self._listing:
            batch, self._listing = self._listing[:ENTRIES_PER_TICK], self._listing[ENTRIES_PER_TICK:]
            for message in batch:
                self._send(message, self._listing_peer)
        stream = self._stream
        if stream is None:
            return
        deadline_us = self._clock_us() + (ARMED_SLICE_US if self._armed() else SLICE_US)
        chunks = []
        for _ in range(CHUNKS_PER_TICK):
            data = stream.chunk()
            count = len(data)
            chunks.append(mavlink.MAVLink_log_data_message(stream.entry.id, stream.offset, count,
                                                           list(data.ljust(CHUNK_BYTES, b"\0"))))
            stream.offset += count
            stream.remaining -= count
            if count < CHUNK_BYTES or stream.remaining == 0:
                self._end_stream()
                break
            if self._clock_us() >= deadline_us:
                break
        self._send_batch(stream.peer, chunks)  # a tick's chunks in as few datagrams as hold them
