"""A live one-screen telemetry view of one vehicle: what a GCS's instrument panel shows, as text.

It keeps the latest of each message it needs and redraws at a fixed interval; on a terminal the
screen is cleared and redrawn in place, otherwise (a pipe, a log) each frame is printed after the
last, so the output can be read back.
"""

from __future__ import annotations

import math
import time
from collections import deque

from gcs_scripts import mission_client as mc
from gcs_scripts.status_text import StatusTextJoiner

mavlink = mc.mavlink

CLEAR_SCREEN = "\x1b[H\x1b[2J"
_ARM_NAMES = ("ARM_DX", "ARM_DY", "COG_X", "COG_Y", "COG_Z")
_ROTOR_NAMES = ("W1", "W2", "W3", "W4")  # NAMED_VALUE_FLOAT rotor speeds [rad/s]
PHYSICAL_OUTPUTS_ACTIVE = 0b111111  # ACTUATOR_OUTPUT_STATUS.active of the rotor-speed / arm layout


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums[enum].get(value)
    return entry.name.removeprefix(enum + "_") if entry else str(value)


class TelemetryView:
    """The latest state of the vehicle `sysid`, from whatever messages arrive."""

    def __init__(self, sysid: int):
        self.sysid = sysid
        self.latest: dict[str, object] = {}
        self.named: dict[str, float] = {}
        self.status_text = ""
        self._texts = StatusTextJoiner()
        self.others: set[int] = set()
        self._arrivals: deque[float] = deque()
        self._last_heartbeat = -math.inf
        self._seq: int | None = None
        self.received = self.lost = 0

    def update(self, msg, now: float) -> None:
        if msg.get_srcSystem() != self.sysid:
            if msg.get_type() == "HEARTBEAT":
                self.others.add(msg.get_srcSystem())
            return
        if msg.get_srcComponent() != mc.AUTOPILOT_COMPONENT:
            return
        self._count(msg, now)
        kind = msg.get_type()
        if kind == "NAMED_VALUE_FLOAT":
            self.named[msg.name] = msg.value
        elif kind == "STATUSTEXT":
            self.status_text = self._texts.feed(msg) or self.status_text
        else:
            self.latest[kind] = msg
        if kind == "HEARTBEAT":
            self._last_heartbeat = now

    def _count(self, msg, now: float) -> None:
        """Message rate over the last second, and loss from gaps in the sender's sequence numbers."""
        self._arrivals.append(now)
        while self._arrivals and self._arrivals[0] < now - 1.0:
            self._arrivals.popleft()
        seq = msg.get_seq()
        if self._seq is not None:
            self.lost += (seq - self._seq - 1) % 256
        self._seq = seq
        self.received += 1

    def lines(self, now: float) -> list[str]:
        m = self.latest
        beat, sys_status = m.get("HEARTBEAT"), m.get("SYS_STATUS")
        out = [f"slidequad-gcs monitor  vehicle {self.sysid}"
               + (f"  (also heard: {', '.join(map(str, sorted(self.others)))})" if self.others else "")]
        if beat is None:
            return out + ["  waiting for a heartbeat ..."]
        armed = "ARMED" if beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
        landed = m.get("EXTENDED_SYS_STATE")
        state = _enum_name("MAV_STATE", beat.system_status)
        out.append(f"  mode {mc.mavutil.mode_string_v10(beat):10s} {armed:9s} state {state}"
                   + (f"  {_enum_name('MAV_LANDED_STATE', landed.landed_state)}" if landed else ""))
        if (pos := m.get("GLOBAL_POSITION_INT")) is not None:
            out.append(f"  position  lat {pos.lat / 1e7:.7f}  lon {pos.lon / 1e7:.7f}  alt {pos.alt / 1000:.2f} m AMSL"
                       f"  {pos.relative_alt / 1000:.2f} m above home")
        if (local := m.get("LOCAL_POSITION_NED")) is not None:
            out.append(f"  local NED {local.x:7.2f} {local.y:7.2f} {local.z:7.2f} m   "
                       f"velocity {local.vx:6.2f} {local.vy:6.2f} {local.vz:6.2f} m/s")
        if (att := m.get("ATTITUDE")) is not None:
            out.append(f"  attitude  roll {math.degrees(att.roll):6.1f}  pitch {math.degrees(att.pitch):6.1f}"
                       f"  yaw {math.degrees(att.yaw):6.1f} deg")
        out.extend(self._airframe_lines())
        out.extend(self._power_and_mission_lines(sys_status))
        age = now - self._last_heartbeat
        loss = 100.0 * self.lost / max(1, self.lost + self.received)
        out.append(f"  link      {len(self._arrivals)} msg/s  heartbeat {age:.1f} s ago  loss {loss:.1f} %")
        if self.status_text:
            out.append(f"  message   {self.status_text}")
        return out

    def _airframe_lines(self) -> list[str]:
        out = []
        actuators = self.latest.get("ACTUATOR_OUTPUT_STATUS")
        # the emulator's physical layout (its non-PX4 profiles); PX4's carries pulse widths [us]
        physical = actuators is not None and actuators.active == PHYSICAL_OUTPUTS_ACTIVE
        rotors = [self.named.get(name) for name in _ROTOR_NAMES]
        if None in rotors and physical:
            rotors = list(actuators.actuator[:4])
        if None not in rotors:
            out.append("  rotors    " + " ".join(f"{w:6.0f}" for w in rotors) + " rad/s")
        dx, dy = self.named.get("ARM_DX"), self.named.get("ARM_DY")
        if dx is None and physical:
            dx, dy = actuators.actuator[4], actuators.actuator[5]
        if dx is not None:
            cog = [self.named.get(n) for n in _ARM_NAMES[2:]]
            line = f"  arms      dX {dx * 1000:6.1f} mm  dY {dy * 1000:6.1f} mm"
            if None not in cog:
                line += "   CoG " + " ".join(f"{c * 1000:5.1f}" for c in cog) + " mm"
            out.append(line)
        return out

    def _power_and_mission_lines(self, sys_status) -> list[str]:
        out = []
        battery = self.latest.get("BATTERY_STATUS")
        if sys_status is not None:
            remaining = battery.battery_remaining if battery is not None else sys_status.battery_remaining
            out.append(f"  battery   {sys_status.voltage_battery / 1000:.2f} V  "
                       f"{sys_status.current_battery / 100:.1f} A  {remaining} %")
        if (current := self.latest.get("MISSION_CURRENT")) is not None:
            out.append(f"  mission   item {current.seq} of {current.total}")
        return out


def run(master, duration_s: float | None, interval_s: float, out, redraw: bool) -> None:
    """Draw the view every `interval_s` until `duration_s` (None: until interrupted)."""
    view = TelemetryView(master.target_system)
    start = time.monotonic()
    next_draw = start
    while duration_s is None or time.monotonic() - start < duration_s:
        msg = master.recv_match(blocking=True, timeout=0.05)
        now = time.monotonic()
        if msg is not None and msg.get_type() != "BAD_DATA":
            view.update(msg, now)
        if now >= next_draw:
            next_draw = now + interval_s
            text = "\n".join(view.lines(now))
            out.write((CLEAR_SCREEN + text if redraw else text + "\n") + "\n")
            out.flush()
