"""The vehicle's onboard log storage: where the autopilot's own logs go, and how log download sees them.

The onboard logs (firmware_sim/logs/onboard_log.py) live in the run directories of the log dir,
beside flight.tlog and truth.csv, named as each autopilot names them:

    <log-dir>/<run-dir>/HH_MM_SS.ulg      px4: the UTC time the log started (PX4's log/<date>/<time>.ulg)
    <log-dir>/<run-dir>/00000007.BIN      ardupilot: the log number, counted on across runs
    <log-dir>/LASTLOG.TXT                 ardupilot: the last log number taken (ArduPilot's file)

A log's id in LOG_ENTRY is what each autopilot gives: PX4 the log's place in the list, oldest
first (by run directory, then by modification time), from 0 (its log handler numbers the files it
finds); ArduPilot the log number. The size is
the file's and the time its modification time (both autopilots stat the file). Erasing removes every
finished log (both erase all); the one being written stays, as a log open on an SD card does.
ArduPilot's numbering starts again at 1 once no log is left.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

ULOG, DATAFLASH = "ulog", "dataflash"
LASTLOG_NAME = "LASTLOG.TXT"
MAX_DATAFLASH_LOGS = 500  # ArduPilot's MAX_LOG_FILES: the number wraps past it


@dataclass(frozen=True)
class LogEntry:
    id: int
    path: Path
    size: int
    time_utc: int  # seconds since the Unix epoch


class LogStore:
    """The onboard logs under `root` (None: the vehicle keeps no logs) in `kind`'s naming."""

    def __init__(self, root: Path | None, kind: str):
        if kind not in (ULOG, DATAFLASH):
            raise ValueError(f"log kind {kind!r}: {ULOG} or {DATAFLASH}")
        self.root, self.kind = root, kind
        self.open_path: Path | None = None  # the log being written, which erasing keeps

    @property
    def suffix(self) -> str:
        return ".ulg" if self.kind == ULOG else ".BIN"

    def entries(self) -> list[LogEntry]:
        """Every log on the storage, oldest first, with the id log download gives it."""
        if self.root is None or not self.root.is_dir():
            return []
        found = []
        for path in self.root.glob(f"*/*{self.suffix}"):
            try:
                stat = path.stat()
            except FileNotFoundError:  # erased meanwhile
                continue
            found.append((path, stat.st_size, stat.st_mtime))
        if self.kind == DATAFLASH:
            numbered = sorted((int(p.stem), p, size, mtime) for p, size, mtime in found if p.stem.isdigit())
        else:  # by run, then by when each log was last written (a run may pass UTC midnight)
            found.sort(key=lambda f: (f[0].parent.name, f[2], f[0].name))
            numbered = [(n, p, size, mtime) for n, (p, size, mtime) in enumerate(found)]
        return [LogEntry(log_id, path, size, int(mtime)) for log_id, path, size, mtime in numbered]

    def entry(self, log_id: int) -> LogEntry | None:
        return next((e for e in self.entries() if e.id == log_id), None)

    def erase(self) -> int:
        """Remove every finished log; returns how many went."""
        removed = 0
        for entry in self.entries():
            if entry.path != self.open_path:
                entry.path.unlink(missing_ok=True)
                removed += 1
        if self.kind == DATAFLASH and self.open_path is None and self.root is not None:
            (self.root / LASTLOG_NAME).unlink(missing_ok=True)  # ArduPilot counts from 1 again
        return removed

    def new_path(self, run_dir: Path, start_unix_us: int) -> Path:
        """Where a log starting now goes in `run_dir`: PX4's UTC time of day, or ArduPilot's next
        number (recorded in LASTLOG.TXT at once, as ArduPilot does when it opens the log)."""
        if self.kind == ULOG:
            stamp = datetime.fromtimestamp(start_unix_us / 1e6, tz=timezone.utc).strftime("%H_%M_%S")
            path, n = run_dir / f"{stamp}.ulg", 1
            while path.exists():
                n += 1
                path = run_dir / f"{stamp}_{n}.ulg"
            return path
        number = self._last_number() % MAX_DATAFLASH_LOGS + 1
        lastlog = self.root / LASTLOG_NAME
        tmp = lastlog.with_suffix(".tmp")
        tmp.write_text(f"{number}\r\n")
        os.replace(tmp, lastlog)
        for stale in self.root.glob(f"*/{number:08d}.BIN"):  # a wrapped number replaces its old log
            stale.unlink(missing_ok=True)
        return run_dir / f"{number:08d}.BIN"

    def _last_number(self) -> int:
        try:
            text = (self.root / LASTLOG_NAME).read_text().strip()
            return int(text) if text.isdigit() else 0
        except FileNotFoundError:
            return 0
