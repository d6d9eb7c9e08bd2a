"""STATUSTEXT as a user reads it: MAVLink 2 chunks joined back into one text.

A vehicle sends a text longer than the 50-byte field as chunks with one nonzero `id` and
`chunk_seq` counting from 0; the chunk that is shorter than the field (a NUL in it) ends the text.
A text with `id` 0 is whole. PX4 chunks long texts, and so does slidequad; ArduPilot never does.
"""

from __future__ import annotations

FIELD_BYTES = 50
MAX_PENDING = 8  # texts being joined at once; an older one whose end never came is dropped


class StatusTextJoiner:
    """Feed it every STATUSTEXT; it returns each whole text once its last chunk has arrived."""

    def __init__(self):
        self._pending: dict[tuple[int, int, int], list[str]] = {}

    def feed(self, msg) -> str | None:
        text = msg.text
        if not getattr(msg, "id", 0):
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.id)
        chunks = self._pending.setdefault(key, [])
        if msg.chunk_seq != len(chunks):  # a chunk was lost: what came before is no longer the text
            chunks.clear()
            if msg.chunk_seq != 0:
                return None
        chunks.append(text)
        if len(text) < FIELD_BYTES:
            del self._pending[key]
            return "".join(chunks)
        while len(self._pending) > MAX_PENDING:
            del self._pending[next(iter(self._pending))]
        return None
