"""The monitor's airframe lines from what each profile sends (PX4: pulse widths in ACTUATOR_OUTPUT_STATUS)."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts.monitor import TelemetryView


def _from_vehicle(msg):
    msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))  # sets the source ids
    return msg


def _view(*messages) -> TelemetryView:
    view = TelemetryView(1)
    for msg in messages:
        view.update(_from_vehicle(msg), 0.0)
    return view


def test_px4_pulse_widths_are_not_shown_as_rotor_speeds_the_named_values_are():
    pulses = mavlink.MAVLink_actuator_output_status_message(0, 6, [1500.0] * 6 + [0.0] * 26)
    assert _view(pulses)._airframe_lines() == []
    named = [mavlink.MAVLink_named_value_float_message(0, name.encode(), value)
             for name, value in (("W1", 401.0), ("W2", 402.0), ("W3", 403.0), ("W4", 404.0),
                                 ("ARM_DX", 0.012), ("ARM_DY", -0.003))]
    lines = _view(pulses, *named)._airframe_lines()
    assert lines[0] == "  rotors       401    402    403    404 rad/s"
    assert lines[1].startswith("  arms      dX   12.0 mm  dY   -3.0 mm")


def test_the_physical_layout_of_the_other_profiles_still_shows_without_named_values():
    physical = mavlink.MAVLink_actuator_output_status_message(
        0, 0b111111, [410.0, 411.0, 412.0, 413.0, 0.02, 0.01] + [0.0] * 26)
    lines = _view(physical)._airframe_lines()
    assert lines[0] == "  rotors       410    411    412    413 rad/s"
    assert lines[1].startswith("  arms      dX   20.0 mm  dY   10.0 mm")
