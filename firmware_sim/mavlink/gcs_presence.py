"""Whether a ground station is still there: PX4's GCS connection loss detection, on the wall clock.

Why on the link side: a GCS heartbeats once per wall second whatever the simulated speed, so its
silence is judged on the housekeeping (wall) clock, like the link's other timers, not on simulated
time. A link counts as lost only once a GCS (HEARTBEAT of type MAV_TYPE_GCS) has been heard, and
when none has arrived for COM_DL_LOSS_T; the next GCS heartbeat regains it. Each change is told to
`on_change(lost)` (the commander, which words it and decides the failsafe).
"""

from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.params import ParamStore


class GcsPresence:
    MESSAGE_TYPES = ("HEARTBEAT",)

    def __init__(self, store: ParamStore, on_change: Callable[[bool], None]):
        self._store = store
        self._on_change = on_change
        self._last_heard_us: int | None = None  # wall time of the last GCS heartbeat (None: never)
        self.lost = False

    def handle(self, msg, peer, wall_us: int) -> None:
        if msg.type != mavlink.MAV_TYPE_GCS:
            return
        self._last_heard_us = wall_us
        if self.lost:
            self.lost = False
            self._on_change(False)

    def update(self, wall_us: int) -> None:
        """Call every receive tick: declares the link lost once the GCS has been silent too long."""
        if self.lost or self._last_heard_us is None:
            return
        if wall_us - self._last_heard_us > self._store.get("COM_DL_LOSS_T") * 1e6:
            self.lost = True
            self._on_change(True)
