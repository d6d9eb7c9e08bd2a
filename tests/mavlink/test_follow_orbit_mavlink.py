"""Follow Me, Orbit and ROI on the wire, as PX4 answers them (the lockstep vehicle over loopback,
the Gcs client of lockstep_gcs.py), and FOLLOW_TARGET's decoding.

- FOLLOW_TARGET (144): lat/lon degE7, alt AMSL and vel NED are read, nothing else; an unset
  latitude (MAVSDK's INT32_MIN) is no position. Entered as PX4's AUTO.FOLLOW_TARGET (main 4,
  sub 8) with DO_SET_MODE, as MAVSDK's FollowMe.start() does, the vehicle flies behind the target.
- DO_ORBIT (34) as QGC's fly view sends it (COMMAND_INT, MAV_FRAME_GLOBAL, AMSL): ACCEPTED, the
  heartbeat shows POSCTL.ORBIT (main 3, sub 1) and ORBIT_EXECUTION_STATUS (360) is streamed while
  orbiting; a radius beyond MC_ORBIT_RAD_MAX is ACCEPTED with PX4's critical "Orbit radius limit
  exceeded"; a local frame is COMMAND_UNSUPPORTED_MAV_FRAME; ArduCopter answers UNSUPPORTED.
- DO_SET_ROI_LOCATION (195) / DO_SET_ROI_NONE (197): ACCEPTED; the hold turns its nose to the ROI.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common

from firmware_sim.mavlink.follow_target import decode
from firmware_sim.mavlink.commands import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from tests.mavlink.lockstep_gcs import ALIGN_S, HOME_AMSL_M, NAN, ardupilot, mavlink, of_type, result, shown_mode, texts


ORIGIN = GeodeticPoint(47.397742, 8.545594, 488.0)
PROJECTION = LocalProjection(ORIGIN)
PX4_FOLLOW_ME, PX4_ORBIT, PX4_HOLD = (8 << 24) | (4 << 16), (1 << 24) | (3 << 16), (3 << 24) | (4 << 16)
INT32_MIN = -(1 << 31)


def follow_target(north_m: float, east_m: float, alt_amsl_m: float, vel=(NAN, NAN, NAN), lat_e7=None):
    point = PROJECTION.to_geodetic(north_m, east_m, 0.0)
    lat = round(point.lat_deg * 1e7) if lat_e7 is None else lat_e7
    return common.MAVLink_follow_target_message(1234, 1, lat, round(point.lon_deg * 1e7), alt_amsl_m, list(vel),
                                                [NAN] * 3, [1.0, NAN, NAN, NAN], [NAN] * 3, [NAN] * 3, 0)


def decoded(message):
    """The message through the wire's encoding, then decoded as the vehicle decodes it."""
    encoder, decoder = common.MAVLink(None, 255, 190), common.MAVLink(None)
    (msg,) = decoder.parse_buffer(message.pack(encoder))
    return decode(msg, PROJECTION, ORIGIN.alt_m, 5_000_000)


# ---------------------------------------------------------------------- FOLLOW_TARGET decoding


def test_follow_target_position_is_local_ned_about_the_origin_and_its_altitude_amsl():
    report = decoded(follow_target(30.0, -12.0, ORIGIN.alt_m + 7.5, (2.0, -1.0, 0.25)))
    assert report.timestamp_us == 5_000_000  # stamped on arrival, as PX4 stamps it
    assert report.position_ned_m == pytest.approx((30.0, -12.0, -7.5), abs=0.01)
    assert report.velocity_ned_mps == (2.0, -1.0, 0.25)


def test_an_unset_latitude_or_altitude_is_no_position_and_an_unknown_velocity_stays_nan():
    # MAVSDK's FollowMe with only a velocity: NaN latitude cast to int32 is INT32_MIN
    velocity_only = decoded(follow_target(0.0, 0.0, NAN, (2.0, 1.0, 0.5), lat_e7=INT32_MIN))
    assert all(math.isnan(c) for c in velocity_only.position_ned_m)
    assert velocity_only.velocity_ned_mps == (2.0, 1.0, 0.5)
    no_altitude = decoded(follow_target(10.0, 0.0, NAN))
    assert all(math.isnan(c) for c in no_altitude.position_ned_m)
    position_only = decoded(follow_target(10.0, 0.0, ORIGIN.alt_m))
    assert all(math.isnan(c) for c in position_only.velocity_ned_mps)
    assert position_only.position_ned_m == pytest.approx((10.0, 0.0, 0.0), abs=0.01)


# ---------------------------------------------------------------------- in flight


def take_off(vehicle, altitude_m: float = 5.0) -> None:
    vehicle.run(ALIGN_S)
    vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + altitude_m, seconds=0.2)
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=8.0)
    assert shown_mode(replies) == PX4_HOLD


def command_int(vehicle, command: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                seconds: float = 0.2) -> list:
    vehicle.conn.mav.command_int_send(1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
    return vehicle.run(seconds)


def local(replies):
    return of_type(replies, "LOCAL_POSITION_NED")[-1]


@pytest.mark.slow
def test_do_orbit_from_qgc_circles_the_centre_and_streams_orbit_execution_status(vehicle):
    take_off(vehicle)
    center = PROJECTION.to_geodetic(12.0, 0.0, 0.0)
    lat, lon = round(center.lat_deg * 1e7), round(center.lon_deg * 1e7)
    # QGC's Orbit: radius, NaN speed and yaw behaviour, the centre and its AMSL altitude
    replies = command_int(vehicle, mavlink.MAV_CMD_DO_ORBIT, mavlink.MAV_FRAME_GLOBAL, 6.0, NAN, NAN, NAN,
                          lat, lon, HOME_AMSL_M + 5.0, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_DO_ORBIT) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == PX4_ORBIT
    # then a speed of 2 m/s, the rest kept (NaN)
    replies = command_int(vehicle, mavlink.MAV_CMD_DO_ORBIT, mavlink.MAV_FRAME_GLOBAL, NAN, 2.0, NAN, NAN,
                          lat, lon, NAN, seconds=16.0)
    assert result(replies, mavlink.MAV_CMD_DO_ORBIT) == mavlink.MAV_RESULT_ACCEPTED
    statuses = of_type(replies, "ORBIT_EXECUTION_STATUS")
    assert 30 <= len(statuses) <= 34  # 2 Hz on the GCS link
    last = statuses[-1]
    assert (last.radius, last.frame, last.x, last.y) == (6.0, mavlink.MAV_FRAME_GLOBAL, lat, lon)
    assert last.z == pytest.approx(HOME_AMSL_M + 5.0, abs=0.05)
    positions = of_type(vehicle.run(6.0), "LOCAL_POSITION_NED")
    assert all(abs(math.hypot(p.x - 12.0, p.y) - 6.0) < 0.3 for p in positions)
    assert all(abs(math.hypot(p.vx, p.vy) - 2.0) < 0.2 for p in positions)
    # out of the mode, the status stops
    vehicle.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3, seconds=0.2)
    assert not of_type(vehicle.run(2.0), "ORBIT_EXECUTION_STATUS")


def test_do_orbit_radius_out_of_range_is_accepted_with_px4s_text_and_a_local_frame_is_refused(vehicle):
    take_off(vehicle)
    replies = vehicle.command(mavlink.MAV_CMD_DO_ORBIT, 2000.0, 3.0, NAN, NAN, NAN, NAN, NAN, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_DO_ORBIT) == mavlink.MAV_RESULT_ACCEPTED
    assert "Orbit radius limit exceeded" in texts(replies)
    assert [m.severity for m in of_type(replies, "STATUSTEXT") if m.text == "Orbit radius limit exceeded"] == [
        mavlink.MAV_SEVERITY_CRITICAL]
    replies = command_int(vehicle, mavlink.MAV_CMD_DO_ORBIT, mavlink.MAV_FRAME_LOCAL_NED, 5.0)
    assert result(replies, mavlink.MAV_CMD_DO_ORBIT) == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME


@ardupilot()
def test_arducopter_has_no_do_orbit(vehicle):
    replies = vehicle.command(mavlink.MAV_CMD_DO_ORBIT, 5.0, 2.0, NAN, NAN, NAN, NAN, NAN, seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_DO_ORBIT) == mavlink.MAV_RESULT_UNSUPPORTED


@pytest.mark.slow
def test_roi_location_turns_the_hold_to_face_it_and_roi_none_clears_it(vehicle):
    take_off(vehicle)
    roi = PROJECTION.to_geodetic(0.0, -40.0, 0.0)  # west
    replies = command_int(vehicle, mavlink.MAV_CMD_DO_SET_ROI_LOCATION, mavlink.MAV_FRAME_GLOBAL, 0, 0, 0, 0,
                          round(roi.lat_deg * 1e7), round(roi.lon_deg * 1e7), HOME_AMSL_M, seconds=10.0)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ROI_LOCATION) == mavlink.MAV_RESULT_ACCEPTED
    assert of_type(replies, "ATTITUDE")[-1].yaw == pytest.approx(-math.pi / 2, abs=math.radians(3))
    # a ROI without a place is DENIED
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, NAN, NAN, NAN, seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ROI_LOCATION) == mavlink.MAV_RESULT_DENIED
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_ROI_NONE, seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ROI_NONE) == mavlink.MAV_RESULT_ACCEPTED
    # cleared: a reposition's own yaw (north) is flown again
    replies = vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0.0,
                              NAN, NAN, NAN, seconds=5.0)
    assert of_type(replies, "ATTITUDE")[-1].yaw == pytest.approx(0.0, abs=math.radians(3))


@pytest.mark.slow
def test_follow_me_entered_as_mavsdk_does_flies_behind_the_reported_target(vehicle):
    take_off(vehicle, 8.0)
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 8,
                              seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(vehicle.run(1.0)) == PX4_FOLLOW_ME
    # a still target 20 m north reported at 1 Hz: course 0, FLW_TGT_FA 180, so 8 m south of it,
    # FLW_TGT_HT 8 m above home, facing north
    for _ in range(20):
        vehicle.conn.mav.send(follow_target(20.0, 0.0, HOME_AMSL_M, (0.0, 0.0, 0.0)))
        replies = vehicle.run(1.0)
    p = local(replies)
    assert (p.x, p.y, p.z) == pytest.approx((12.0, 0.0, -8.0), abs=0.3)
    assert of_type(replies, "ATTITUDE")[-1].yaw == pytest.approx(0.0, abs=math.radians(3))
