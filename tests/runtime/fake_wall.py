"""A fake wall clock for pacing tests: `wall()` is the time [ns]; `wall.sleep(s)` advances it and
records how long each sleep was, so pacing is checked without waiting."""

from __future__ import annotations


class FakeWall:
    def __init__(self, start_ns: int = 0):
        self.ns = start_ns
        self.slept_ns: list[int] = []

    def __call__(self) -> int:
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.slept_ns.append(round(seconds * 1e9))
        self.ns += round(seconds * 1e9)
