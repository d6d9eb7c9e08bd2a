"""Batteries that report themselves over MAVLink (a smart battery, a payload's pack), as PX4 takes them.

PX4's receiver turns a BATTERY_STATUS from another component of its own system into a battery of
the vehicle (a battery_status instance of its own, shared by every link, one per component and
battery id), which its BATTERY_STATUS stream then reports as the autopilot's, keeping the battery's
id: the GCS sees every battery of the vehicle from component 1. Not taken: reports from another
system or from the autopilot's own component, id 255 (no id to keep), and payload batteries
(MAV_BATTERY_FUNCTION_PAYLOAD: the payload's business, not the vehicle's power), whatever room is
left. The instances are few (battery_status MAX_INSTANCES, the vehicle's own battery holding one);
a battery is given one with its first report and keeps it, so a battery beyond them is ignored. One
silent for STALE_US is reported unhealthy until it reports again.

What goes out is what came in (voltages, current, consumed charge, remaining, temperature, time
remaining, charge state, mode, faults), re-sent as the stream sends every battery: function ALL,
type LIPO, no energy estimate. Each battery goes out every time the stream is due on a link, as
the vehicle's own does, so a stream stopped with SET_MESSAGE_INTERVAL -1 and restarted (0, its
default) reports them all again in one go.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

MAX_INSTANCES = 4  # PX4's battery_status_s::MAX_INSTANCES
ONBOARD_BATTERIES = 1  # the simulated power module
STALE_US = 5_000_000  # PX4: a MAVLink battery silent this long becomes unhealthy
NO_ID = 255
NO_ENERGY = -1


@dataclass
class _Battery:
    report: object  # the last BATTERY_STATUS received
    heard_us: int


class MavlinkBatteries:
    """The batteries heard from other components of system `system_id`, in the order first heard."""

    MESSAGE_TYPES = ("BATTERY_STATUS",)

    def __init__(self, system_id: int, component_id: int, slots: int = MAX_INSTANCES - ONBOARD_BATTERIES):
        self._system_id, self._component_id = system_id, component_id
        self._slots = slots
        self._batteries: dict[tuple[int, int], _Battery] = {}

    def handle(self, msg, target, now_us: int) -> None:
        if msg.get_srcSystem() != self._system_id or msg.get_srcComponent() == self._component_id:
            return
        if msg.id == NO_ID or msg.battery_function == mavlink.MAV_BATTERY_FUNCTION_PAYLOAD:
            return
        key = (msg.get_srcComponent(), msg.id)
        battery = self._batteries.get(key)
        if battery is None:
            if len(self._batteries) >= self._slots:
                return
            self._batteries[key] = _Battery(msg, now_us)
        else:
            battery.report, battery.heard_us = msg, now_us

    def messages(self, now_us: int) -> list:
        """BATTERY_STATUS of every battery held, as the autopilot reports it."""
        out = []
        for battery in self._batteries.values():
            r = battery.report
            charge_state = mavlink.MAV_BATTERY_CHARGE_STATE_UNHEALTHY if now_us - battery.heard_us > STALE_US \
                else r.charge_state
            out.append(mavlink.MAVLink_battery_status_message(
                r.id, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, r.temperature, list(r.voltages),
                r.current_battery, r.current_consumed, NO_ENERGY, r.battery_remaining, r.time_remaining,
                charge_state, list(r.voltages_ext), r.mode, r.fault_bitmask))
        return out
