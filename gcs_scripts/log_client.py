"""Onboard log download over MAVLink, the client side: `slidequad-gcs logs list|download|erase`.

Works against PX4, ArduPilot and this emulator alike (the LOG_* messages): the list is LOG_ENTRY
messages until `num_logs` ids have come (no logs: one entry with num_logs 0); a download asks for
the whole log at once and takes the LOG_DATA stream at its offsets, then asks again for each gap
the link lost (a range per request, as MAVProxy does) until every byte is there; the end is the
entry's size. Erasing is LOG_ERASE, which no autopilot answers: the list after it shows the result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from gcs_scripts.gcs_clock import now_s
from gcs_scripts.mission_client import GcsError

CHUNK_BYTES = 90
ALL = 0xFFFFFFFF
QUIET_S = 0.3    # no LOG_DATA this long: what is missing was lost, ask for it
RETRIES = 8      # list requests, or re-requests of one gap with nothing new, before giving up


@dataclass(frozen=True)
class Entry:
    id: int
    size: int
    time_utc: int


def list_logs(master, timeout_s: float = 1.0) -> list[Entry]:
    """Every log the vehicle lists, by id."""
    entries: dict[int, Entry] = {}
    for _ in range(RETRIES):
        master.mav.log_request_list_send(master.target_system, master.target_component, 0, 0xFFFF)
        deadline = now_s(master) + timeout_s
        total = None
        while now_s(master) < deadline:
            msg = master.recv_match(type="LOG_ENTRY", blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != master.target_system:
                continue
            if msg.num_logs == 0:
                return []
            total = msg.num_logs
            entries[msg.id] = Entry(msg.id, msg.size, msg.time_utc)
            if len(entries) >= total:
                return sorted(entries.values(), key=lambda e: e.id)
            deadline = now_s(master) + timeout_s
    raise GcsError(f"the vehicle listed {len(entries)} logs of {total}" if entries else "no LOG_ENTRY from the vehicle")


def _gaps(have: bytearray, size: int) -> list[tuple[int, int]]:
    """(offset, count) of each missing run of chunks."""
    gaps, start = [], None
    for n in range(len(have)):
        if not have[n] and start is None:
            start = n
        elif have[n] and start is not None:
            gaps.append((start * CHUNK_BYTES, (n - start) * CHUNK_BYTES))
            start = None
    if start is not None:
        gaps.append((start * CHUNK_BYTES, size - start * CHUNK_BYTES))
    return gaps


def download_log(master, entry: Entry, progress: Callable[[int, int], None] | None = None) -> bytes:
    """The log's bytes, whole; GcsError when the vehicle stops sending them."""
    size = entry.size
    if size == 0:
        return b""
    data = bytearray(size)
    have = bytearray(-(-size // CHUNK_BYTES))
    received, stalls = 0, 0
    ask = [(0, ALL)]
    while True:
        offset, count = ask[0]
        master.mav.log_request_data_send(master.target_system, master.target_component, entry.id, offset, count)
        first, end = offset // CHUNK_BYTES, min(len(have), -(-(offset + count) // CHUNK_BYTES))
        before = received
        last_s = now_s(master)
        while now_s(master) - last_s < QUIET_S:
            msg = master.recv_match(type="LOG_DATA", blocking=True, timeout=QUIET_S)
            if msg is None or msg.id != entry.id or msg.get_srcSystem() != master.target_system:
                continue
            last_s = now_s(master)
            n = msg.ofs // CHUNK_BYTES
            if msg.ofs % CHUNK_BYTES == 0 and n < len(have) and not have[n] and msg.count:
                data[msg.ofs:msg.ofs + msg.count] = bytes(msg.data[:msg.count])
                have[n] = 1
                received += 1
                if progress is not None:
                    progress(min(size, received * CHUNK_BYTES), size)
            if received == len(have):
                master.mav.log_request_end_send(master.target_system, master.target_component)
                return bytes(data)
            if msg.count < CHUNK_BYTES and count == ALL:
                break  # the end of the stream: now the gaps
            if count != ALL and n == end - 1 and all(have[first:end]):
                break  # this gap is filled
        ask = _gaps(have, size)
        stalls = 0 if received > before else stalls + 1
        if stalls >= RETRIES:
            raise GcsError(f"log {entry.id}: the vehicle stopped sending ({received * CHUNK_BYTES} of {size} bytes)")


def erase_logs(master) -> None:
    master.mav.log_erase_send(master.target_system, master.target_component)

