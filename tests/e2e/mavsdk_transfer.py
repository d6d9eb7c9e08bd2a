"""Raw mission transfers with the real MAVSDK client (mavsdk >= 4, `mission_raw`), bounded.

Only MAVLink crosses this boundary: nothing here imports the emulator. Used by the bad-radio
tests and by `bench/bench_lossy_transfer.py`. `mission_raw` puts each item on the wire as given
(one MISSION_ITEM_INT per item, unlike the mission plugin's waypoint + speed pairs), so a mission
of N items is N on the wire and a download can be compared with the upload field by field.

MAVSDK's own retry rules decide when a transfer fails (MissionRawError, result TIMEOUT);
`asyncio.wait_for` is only the outer bound that keeps a hung client from hanging the caller.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from contextlib import asynccontextmanager

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync, MissionRawError
from mavsdk.logging import log_subscribe, log_unsubscribe

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_MISSION_TYPE_MISSION = 0
FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
          "x", "y", "z", "mission_type")


def waypoints(count: int) -> list[MissionItem]:
    """`count` NAV_WAYPOINTs (yaw NaN: keep), item 0 current as MAVSDK requires; the float fields are
    exact in float32, so what comes back must be bit for bit what went."""
    return [MissionItem(seq, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_WAYPOINT, int(seq == 0), 1,
                        0.5 * (seq % 3), 0.25 * (1 + seq % 4), 0.0, math.nan,
                        473977420 + 100 * seq, 85455940 + 200 * seq, 2.0 + 0.5 * seq, MAV_MISSION_TYPE_MISSION)
            for seq in range(count)]


def fields(item: MissionItem) -> tuple:
    """An item as comparable values (NaN equal to NaN)."""
    values = (getattr(item, name) for name in FIELDS)
    return tuple("NaN" if isinstance(v, float) and math.isnan(v) else v for v in values)


class TransferFailed(AssertionError):
    """MAVSDK gave up on a transfer (its result), or did not return within the outer bound."""


class MavsdkMissions:
    """One MAVSDK ground station connected to one autopilot; `upload` / `download` time each call."""

    def __init__(self, mission_raw: MissionRawAsync, log: deque):
        self._mission_raw = mission_raw
        self.log = log

    async def upload(self, items: list[MissionItem], bound_s: float) -> float:
        """Wall seconds the upload took; TransferFailed with MAVSDK's result otherwise."""
        return (await self._timed(self._mission_raw.upload_mission(items), bound_s, "upload"))[0]

    async def download(self, bound_s: float) -> tuple[float, list[MissionItem]]:
        return await self._timed(self._mission_raw.download_mission(), bound_s, "download")

    async def _timed(self, call, bound_s: float, what: str):
        started = time.monotonic()
        try:
            result = await asyncio.wait_for(call, bound_s)
        except MissionRawError as error:
            raise TransferFailed(f"MAVSDK {what}: {error.result.name}") from None
        except asyncio.TimeoutError:
            raise TransferFailed(f"MAVSDK {what}: no result within {bound_s:g} s") from None
        return time.monotonic() - started, result


@asynccontextmanager
async def connected(url: str, discover_s: float = 30.0):
    """`MavsdkMissions` on `url` once an autopilot is discovered; MAVSDK's log lines (kept, not
    printed) in its `.log`; everything destroyed on exit."""
    log: deque = deque(maxlen=200)

    def on_log(level, message, file, line):
        log.append(f"[{level.name}] {message}")
        return True

    log_subscribe(on_log)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mission_raw = None
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=discover_s)
        if system is None:
            raise TransferFailed(f"MAVSDK discovered no autopilot on {url} within {discover_s:g} s")
        mission_raw = MissionRawAsync(system)
        yield MavsdkMissions(mission_raw, log)
    finally:
        if mission_raw is not None:
            mission_raw.destroy()
        mavsdk.destroy()
        log_unsubscribe()
