"""Fixtures of the MAVLink room's tests."""

from __future__ import annotations

import pytest


from live_flight import Flight  # noqa: E402


@pytest.fixture
def flight(monkeypatch):
    """`flight(profile, **params)`: a Flight, closed after the test."""
    made = []

    def make(profile: str, **params) -> Flight:
        made.append(Flight(monkeypatch, profile, **params))
        return made[-1]
    yield make
    for one in made:
        one.close()
