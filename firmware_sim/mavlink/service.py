"""What the socket-free protocol servers (missions, parameters) share: addressing, dispatch, STATUSTEXT.

The link hands a server each decoded message with the peer it came from (`target`, opaque to the
server); the requester's MAVLink ids are read from the message header, which pymavlink's decoder
fills from the wire, so an answer cannot be addressed differently from the packet it answers.

Every STATUSTEXT the vehicle sends is built by `statustext_messages`, so the field's limit is
handled in one place: a text longer than the field goes out in chunks, as MAVLink 2 defines them
(the same nonzero `id` on each, `chunk_seq` from 0, the last chunk shorter than the field), which
QGroundControl joins again; a client that does not join them shows each chunk in turn.
"""

from __future__ import annotations

import itertools
from typing import Callable, Hashable, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

BROADCAST = None  # a target meaning every peer
STATUSTEXT_MAX_BYTES = 50  # STATUSTEXT.text: char[50], no terminator needed when full

Send = Callable[[mavlink.MAVLink_message, Hashable], None]


STATUSTEXT_MAX_CHUNKS = 4  # a longer text is cut at 200 bytes: a status line, not a log
_chunked_ids = itertools.count(1)  # the id of a chunked text: unique per sender, 0 means "one chunk"


def statustext_messages(severity: int, text: str) -> list[mavlink.MAVLink_statustext_message]:
    """STATUSTEXT with MAV_SEVERITY `severity`: `text` in ASCII (anything else becomes "?", one byte
    per character, so a chunk never splits a character), in one message when it fits the field's
    50 bytes, else in chunks (see the module notes)."""
    data = text.encode("ascii", "replace")[:STATUSTEXT_MAX_BYTES * STATUSTEXT_MAX_CHUNKS]
    if len(data) <= STATUSTEXT_MAX_BYTES:
        return [mavlink.MAVLink_statustext_message(severity, data)]
    chunked_id = next(_chunked_ids) % 0xFFFF + 1
    chunks = [data[k:k + STATUSTEXT_MAX_BYTES] for k in range(0, len(data), STATUSTEXT_MAX_BYTES)]
    if len(chunks[-1]) == STATUSTEXT_MAX_BYTES:
        chunks.append(b"")  # the text ends at the first chunk with a NUL in it
    return [mavlink.MAVLink_statustext_message(severity, chunk, chunked_id, seq) for seq, chunk in enumerate(chunks)]


class Partner(NamedTuple):
    """A peer as MAVLink addresses it: its system and component ids."""

    system_id: int
    component_id: int


class ProtocolServer:
    """Routes a message to `_HANDLERS[type](self, msg, partner, target, now_us)` when it is for us."""

    _HANDLERS: dict = {}
    EXTRA_COMPONENTS: tuple[int, ...] = ()  # component ids besides 0 and ours that address us
    system_id: int
    component_id: int

    def handle(self, msg: mavlink.MAVLink_message, target: Hashable, now_us: int) -> None:
        """Process one decoded message from peer `target`; others than MESSAGE_TYPES are ignored."""
        handler = self._HANDLERS.get(msg.get_type())
        if handler is None or not self._addressed_to_us(msg):
            return
        handler(self, msg, Partner(msg.get_srcSystem(), msg.get_srcComponent()), target, now_us)

    def _addressed_to_us(self, msg) -> bool:
        """target_system 0 is a broadcast, and so is target_component 0."""
        return (msg.target_system in (0, self.system_id)
                and msg.target_component in (0, self.component_id, *self.EXTRA_COMPONENTS))
