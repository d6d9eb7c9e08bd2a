"""What the socket-free protocol servers (missions, parameters) share: addressing, dispatch, STATUSTEXT.

The link hands a server each decoded message with the peer it came from (`target`, opaque to the
server); the requester's MAVLink ids are read from the message header, which pymavlink's decoder
fills from the wire, so an answer cannot be addressed differently from the packet it answers.

Every STATUSTEXT the vehicle sends is built by `statustext_message`, so the field's limit is
enforced in one place.
"""

from __future__ import annotations

from typing import Callable, Hashable, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

BROADCAST = None  # a target meaning every peer
STATUSTEXT_MAX_BYTES = 50  # STATUSTEXT.text: char[50], no terminator needed when full

Send = Callable[[mavlink.MAVLink_message, Hashable], None]


def statustext_message(severity: int, text: str) -> mavlink.MAVLink_statustext_message:
    """STATUSTEXT with MAV_SEVERITY `severity`: `text` in ASCII (anything else becomes "?", one byte
    per character, so a cut never splits a character), cut to the field's 50 bytes."""
    return mavlink.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:STATUSTEXT_MAX_BYTES])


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
