"""The live-control kinds of hostile traffic: each is one well-formed frame (the parser reads it)
carrying exactly the defect its kind names, so that a vehicle's answer to it is the answer to that
defect (tests/mavlink/test_hostile_input.py flies every kind against the vehicle)."""

from __future__ import annotations

import math

import pytest

from gcs_scripts import fuzz
from gcs_scripts.fuzz import HostileTraffic, mavlink

SEEDS = range(60)
OURS = (1, 1)


def decoded(kind: str, seed: int):
    hostile = HostileTraffic(seed).make(kind)
    parser = mavlink.MAVLink(None)
    messages = parser.parse_buffer(hostile.datagram)
    assert len(messages) == 1 and messages[0].get_type() != "BAD_DATA", (kind, seed)
    return messages[0], hostile.expect


def _addressed_to_us(msg) -> bool:
    if msg.get_type() == "MANUAL_CONTROL":
        return msg.target == OURS[0]
    return (msg.target_system, msg.target_component) == OURS


def test_the_live_kinds_are_request_kinds_and_in_the_mix():
    assert set(fuzz.LIVE_KINDS) <= set(fuzz.REQUEST_KINDS) <= set(fuzz.KINDS)


def test_a_bad_setpoint_has_a_non_finite_used_field_undefined_bits_a_bad_frame_or_place_or_nothing_used():
    seen = set()
    for seed in SEEDS:
        msg, expect = decoded("bad_setpoint", seed)
        assert _addressed_to_us(msg)
        mask = msg.type_mask
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            assert abs(msg.lat_int) > 900_000_000
            seen.add("place")
        elif mask & fuzz.POSITION_MASK_UNDEFINED:
            seen.add("undefined bits")
        elif msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            seen.add("frame")
        elif mask & 0x1FF == 0x1FF:  # no position, velocity or acceleration used
            assert expect.message_type == "STATUSTEXT" and ("text", fuzz.NOTHING_CONTROLLED_TEXT) in expect.fields
            seen.add("nothing")
        else:
            used = [v for v, bit in zip((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz), (1, 2, 4, 8, 16, 32))
                    if not mask & bit]
            assert any(not math.isfinite(v) or abs(v) > 1e38 for v in used), msg
            seen.add("non-finite")
        if expect is not None:
            assert mask & 0x1FF == 0x1FF
    assert seen == {"place", "undefined bits", "frame", "nothing", "non-finite"}


def test_a_bad_attitude_target_has_a_quaternion_thrust_or_mask_no_autopilot_flies_as_sent():
    for seed in SEEDS:
        msg, expect = decoded("bad_attitude_target", seed)
        assert msg.get_type() == "SET_ATTITUDE_TARGET" and _addressed_to_us(msg) and expect is None
        norm = math.sqrt(sum(c * c for c in msg.q)) if all(math.isfinite(c) for c in msg.q) else math.nan
        bad_quaternion = not math.isclose(norm, 1.0, abs_tol=1e-3)
        bad_thrust = not 0.0 <= msg.thrust <= 1.0 or not math.isfinite(msg.thrust)
        assert bad_quaternion or bad_thrust or msg.type_mask & fuzz.ATTITUDE_MASK_UNDEFINED, msg


@pytest.mark.parametrize("seed", SEEDS)
def test_a_foreign_setpoint_is_well_formed_but_for_another_system_or_component(seed):
    msg, expect = decoded("foreign_setpoint", seed)
    assert expect is None and not _addressed_to_us(msg)


def test_an_idle_setpoint_is_well_formed_and_ours():
    for seed in SEEDS:
        msg, expect = decoded("idle_setpoint", seed)
        assert _addressed_to_us(msg) and expect is None
        if msg.get_type() == "SET_ATTITUDE_TARGET":
            assert msg.q == [1.0, 0.0, 0.0, 0.0] and 0.0 <= msg.thrust <= 1.0
        else:
            assert msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
            assert all(math.isfinite(v) for v in (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))


def test_bad_sticks_are_beyond_qgroundcontrols_range_or_raw_pwm():
    kinds = set()
    for seed in SEEDS:
        msg, _ = decoded("bad_sticks", seed)
        kinds.add(msg.get_type())
        if msg.get_type() == "MANUAL_CONTROL":
            assert msg.target == OURS[0]
            assert all(abs(v) > 1000 for v in (msg.x, msg.y, msg.r)) and not 0 <= msg.z <= 1000
    assert kinds == {"MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"}


def test_every_kind_is_made_as_named_and_an_unknown_kind_is_refused_with_the_list():
    traffic = HostileTraffic(1)
    assert [traffic.make(kind).kind for kind in fuzz.KINDS] == list(fuzz.KINDS)
    with pytest.raises(ValueError, match="unknown hostile kind 'flood'.*garbage, truncated"):
        traffic.make("flood")
