"""`@MAV_LOG` over MAVLink FTP: the onboard logs as a read-only directory tree, for QGC's FTP log page.

PX4's FTP server maps `@MAV_LOG` to its log root, whose subdirectories are the sessions and whose
files the logs; ours maps it to the log store (runtime/log_store.py) the same way:

    @MAV_LOG                          D<run-dir> for each run directory holding an onboard log
    @MAV_LOG/<run-dir>                F<log>\\t<size> for each of its logs (.ulg or .BIN)
    @MAV_LOG/<run-dir>/<log>          the log's bytes, opened read-only

Only the onboard logs are served (not flight.tlog or truth.csv beside them), and no path leaves
the store: a name with a separator or `..` is not one of its entries.
"""

from __future__ import annotations

from firmware_sim.runtime.log_store import LogStore

PREFIX = "@MAV_LOG"


class MavLogDirectory:
    def __init__(self, store: LogStore):
        self._store = store

    def _parts(self, path: str) -> list[str] | None:
        parts = [p for p in path.strip().strip("/").split("/") if p]
        return parts[1:] if parts[:1] == [PREFIX] else None

    def listing(self, path: str) -> list[tuple[str, int | None]] | None:
        parts = self._parts(path)
        if parts is None or len(parts) > 1:
            return None
        entries = self._store.entries()
        if not parts:
            return [(name, None) for name in sorted({e.path.parent.name for e in entries})]
        files = [(e.path.name, e.size) for e in entries if e.path.parent.name == parts[0]]
        return files or None

    def content(self, path: str) -> bytes | None:
        parts = self._parts(path)
        if parts is None or len(parts) != 2:
            return None
        entry = next((e for e in self._store.entries() if [e.path.parent.name, e.path.name] == parts), None)
        if entry is None:
            return None
        try:
            return entry.path.read_bytes()
        except OSError:
            return None
