"""The telemetry streams out of every endpoint: what is due when, built once, sent as one batch.

Each endpoint has its own StreamTable, with the default rates of its kind ("gcs" or "api": PX4's
NORMAL and ONBOARD link modes), which SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM change through
`table`. `send_due` runs on every tick of the transmit task and costs one comparison while nothing
is due: the earliest due time over every endpoint with an audience is kept, in simulated time and
(for the heartbeat's deadline) in wall time, and dropped, so the next tick looks at every table,
whenever a table may change or an endpoint gains or loses its audience. An endpoint that is not
`listening` (a send-first remote that refuses what it is sent, link.py) gets only its heartbeat,
and its table is looked at only when that is due; the streams resume at its first look once it
listens again (a peer talking to it: at once).
"""

from __future__ import annotations

from typing import Callable

from firmware_sim.mavlink.link import Link, Peer
from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ, HEARTBEAT_ID, NEVER_US, StreamTable

Build = Callable[[int, int], object]  # (message id, now_us) -> a message, a list of them, or None
_UNBUILT = object()


class OutboundStreams:
    """The stream tables of `link`'s endpoints (`endpoint_kinds`: endpoint -> "gcs" or "api"), sent
    with messages from `build`; `clock_us` is the wall clock the heartbeat's deadline runs on."""

    def __init__(self, link: Link, endpoint_kinds: dict, build: Build, clock_us: Callable[[], int]):
        self._link = link
        self._build = build
        self._clock_us = clock_us
        self._tables = {endpoint: StreamTable(DEFAULT_RATES_HZ[endpoint_kinds[endpoint]])
                        for endpoint in link.endpoints}
        self._next_due_us = self._next_wall_due_us = 0  # of any stream of any endpoint with an audience
        self._peers_version = link.peers_version

    def table(self, peer: Peer) -> StreamTable:
        """The stream table of the peer's endpoint, for a request to change or read it."""
        self._next_due_us = 0  # it may change: look at every table on the next tick
        return self._tables[peer.endpoint]

    def check_audience(self) -> None:
        """Call after the link has polled: an endpoint that gained or lost its audience changes what is due."""
        if self._link.peers_version != self._peers_version:
            self._peers_version = self._link.peers_version
            self._next_due_us = 0

    def send_due(self, now_us: int) -> None:
        if now_us >= self._next_due_us:
            self._stream(now_us, self._clock_us())
        elif self._next_wall_due_us != NEVER_US and (wall_us := self._clock_us()) >= self._next_wall_due_us:
            self._stream(now_us, wall_us)

    def _stream(self, now_us: int, wall_us: int) -> None:
        """Send what is due on every endpoint with an audience; note when anything next will be.
        A message due on several endpoints in one tick is built once."""
        built = {}
        next_due_us = next_wall_due_us = NEVER_US
        for endpoint, streams in self._tables.items():
            if not endpoint.has_targets:
                continue
            # a remote nobody listens on gets only the heartbeat (each one asking again): its table
            # is looked at only when that is due, and the streams it passes over restart their phase
            heartbeat_only = not endpoint.listening
            due_us = streams.heartbeat_due_us if heartbeat_only else streams.next_due_us
            if due_us > now_us and streams.next_wall_due_us > wall_us:  # nothing due here
                next_due_us = min(next_due_us, due_us)
                next_wall_due_us = min(next_wall_due_us, streams.next_wall_due_us)
                continue
            batch = []
            for msg_id in streams.due(now_us, wall_us):
                if heartbeat_only and msg_id != HEARTBEAT_ID:
                    continue
                message = built.get(msg_id, _UNBUILT)
                if message is _UNBUILT:
                    message = built[msg_id] = self._build(msg_id, now_us)
                if type(message) is list:
                    batch.extend(message)
                elif message is not None:
                    batch.append(message)
            if batch:
                self._link.send_batch(endpoint, batch)
            next_due_us = min(next_due_us, streams.heartbeat_due_us if heartbeat_only else streams.next_due_us)
            next_wall_due_us = min(next_wall_due_us, streams.next_wall_due_us)
        self._next_due_us, self._next_wall_due_us = next_due_us, next_wall_due_us
