"""The campaign's journal: every finished run's row, appended as one JSON line the moment it ends.

It is what makes a campaign resumable: rows are flushed to disk one by one (fsync), so a campaign
stopped any way at all (Ctrl-C, a kill, a crash, a lost machine) has lost at most the runs that
were in flight. A line torn by a kill mid-write is skipped, and that run is simply flown again.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


class Journal:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.torn_lines = 0

    def rows(self) -> dict[str, dict]:
        """The latest row of each run id recorded so far."""
        latest: dict[str, dict] = {}
        self.torn_lines = 0
        if not self.path.exists():
            return latest
        with self.path.open() as journal:
            for line in journal:
                try:
                    row = json.loads(line)
                    latest[row["run_id"]] = row
                except (json.JSONDecodeError, KeyError, TypeError):
                    self.torn_lines += 1
        return latest

    def append(self, row: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a+b") as journal:
            if journal.tell() and not self._ends_a_line(journal):
                journal.write(b"\n")  # end a torn line, so that it is the only one lost
            journal.write((json.dumps(row) + "\n").encode())
            journal.flush()
            os.fsync(journal.fileno())

    @staticmethod
    def _ends_a_line(journal) -> bool:
        journal.seek(-1, os.SEEK_END)
        return journal.read(1) == b"\n"
