"""Messages: immutable values with the dataclass's semantics, built by the fast constructor."""

from __future__ import annotations

import dataclasses

import pytest

from slidequad_fc.messages import TrajectorySetpoint, VehicleState, message

P, Q = (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0)


def state(**changes) -> VehicleState:
    return dataclasses.replace(VehicleState(7, P, P, Q, P, 0.1, 0.2, 0.3), **changes)


def test_a_message_holds_its_fields_compares_and_hashes_by_value():
    a, b = state(), state()
    assert (a.timestamp_us, a.position_ned_m, a.q, a.yaw_rad) == (7, P, Q, 0.3)
    assert a == b and hash(a) == hash(b) and a != state(roll_rad=0.5)
    assert dataclasses.astuple(a)[5] == 0.1 and "roll_rad=0.1" in repr(a)


def test_a_message_cannot_be_changed_or_given_new_attributes():
    a = state()
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.roll_rad = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        del a.roll_rad
    with pytest.raises((AttributeError, TypeError)):
        a.extra = 1


def test_defaults_keywords_and_missing_arguments_behave_as_in_a_dataclass():
    sp = TrajectorySetpoint(3, P)
    assert sp.velocity_ned_mps == (0.0, 0.0, 0.0) and sp.yaw_rad == 0.0
    assert TrajectorySetpoint(3, P, yaw_rad=1.5).yaw_rad == 1.5
    with pytest.raises(TypeError, match="missing"):
        VehicleState(1, P)


def test_a_mutable_default_is_refused_when_the_message_is_declared():
    with pytest.raises(TypeError, match="plain"):
        @message
        class Bad:
            timestamp_us: int
            items: list = dataclasses.field(default_factory=list)
