"""Manual control presence, source selection and loss texts (PX4's rules), and ArduCopter's radio
failsafe, on hand-made samples and fake time."""

from __future__ import annotations

from slidequad_fc import manual_input
from slidequad_fc.events import Severity
from slidequad_fc.manual_input import (LOST_TEXT, NO_INPUT_TEXT, RADIO_FAILSAFE_CLEARED_TEXT, RADIO_FAILSAFE_TEXT,
                                       InputSource, ManualInputMonitor, RadioFailsafe, RcLossException, SourceKind)
from slidequad_fc.params import ParamStore
from slidequad_fc.setpoints import ManualInput

RC = InputSource(SourceKind.RC)
MAV1 = InputSource(SourceKind.MAVLINK, 1)
MAV2 = InputSource(SourceKind.MAVLINK, 2)


def params(**overrides) -> dict[str, float]:
    store = ParamStore(manual_input.PARAMS)
    for name, value in overrides.items():
        store.set(name, value)
    return store.values()


def sample(now_us: int, roll: float = 0.0) -> ManualInput:
    return ManualInput(now_us, roll, 0.0, 0.0, 0.5)


def test_input_is_present_for_com_rc_loss_t_after_the_last_sample_and_not_before_any():
    monitor = ManualInputMonitor(params())
    assert not monitor.present(0) and monitor.latest is None
    assert monitor.note_input(1_000_000, MAV1, sample(1_000_000, 0.3))
    assert monitor.present(1_500_000)            # 0.5 s: PX4's default COM_RC_LOSS_T
    assert not monitor.present(1_500_001)
    assert monitor.latest.roll == 0.3            # the last sample stays readable
    longer = ManualInputMonitor(params(COM_RC_LOSS_T=2.0))
    longer.note_input(0, MAV1, sample(0))
    assert longer.present(2_000_000) and not longer.present(2_000_001)


def test_rc_only_and_mavlink_only_take_their_kind_of_source():
    rc_only = ManualInputMonitor(params(COM_RC_IN_MODE=0))
    assert not rc_only.note_input(0, MAV1, sample(0)) and not rc_only.present(0)
    assert rc_only.note_input(0, RC, sample(0)) and rc_only.present(0)
    mavlink_only = ManualInputMonitor(params(COM_RC_IN_MODE=1))
    assert not mavlink_only.note_input(0, RC, sample(0))
    assert mavlink_only.note_input(0, MAV1, sample(0))
    assert not mavlink_only.note_input(10_000, MAV2, sample(10_000))  # sticks to the first while valid
    assert mavlink_only.note_input(600_000, MAV2, sample(600_000))    # MAV1 timed out: the next one


def test_keep_first_locks_to_the_first_source_for_good_and_fallback_switches_after_a_timeout():
    keep = ManualInputMonitor(params())  # 3, PX4's default
    assert keep.note_input(0, MAV2, sample(0))
    assert not keep.note_input(2_000_000, RC, sample(2_000_000))       # MAV2 long gone, still locked
    assert keep.note_input(2_000_000, MAV2, sample(2_000_000)) and keep.source == MAV2
    fallback = ManualInputMonitor(params(COM_RC_IN_MODE=2))
    assert fallback.note_input(0, MAV2, sample(0))
    assert not fallback.note_input(100_000, RC, sample(100_000))
    assert fallback.note_input(2_000_000, RC, sample(2_000_000)) and fallback.source == RC


def test_priority_modes_take_the_better_source_at_once():
    rc_first = ManualInputMonitor(params(COM_RC_IN_MODE=5))          # RC > MAVL 1 > MAVL 2
    assert rc_first.note_input(0, MAV2, sample(0))
    assert rc_first.note_input(10_000, MAV1, sample(10_000))
    assert rc_first.note_input(20_000, RC, sample(20_000))
    assert not rc_first.note_input(30_000, MAV1, sample(30_000)) and rc_first.source == RC
    mav2_first = ManualInputMonitor(params(COM_RC_IN_MODE=8))        # MAVL 2 > MAVL 1 > RC
    assert mav2_first.note_input(0, RC, sample(0))
    assert mav2_first.note_input(10_000, MAV1, sample(10_000))
    assert mav2_first.note_input(20_000, MAV2, sample(20_000))
    assert not mav2_first.note_input(30_000, RC, sample(30_000)) and mav2_first.source == MAV2


def test_disabled_manual_control_takes_nothing_and_is_never_lost():
    monitor = ManualInputMonitor(params(COM_RC_IN_MODE=4))
    assert not monitor.note_input(0, RC, sample(0)) and not monitor.present(0)
    monitor.update(0)
    assert not monitor.lost and monitor.pop_texts() == []


def test_loss_and_regain_are_worded_as_px4_and_only_after_a_first_valid_input():
    monitor = ManualInputMonitor(params())
    monitor.update(0)
    assert monitor.lost and monitor.pop_texts() == []                  # never had input: no text
    monitor.note_input(100_000, MAV1, sample(100_000))
    monitor.update(100_000)
    assert not monitor.lost and monitor.pop_texts() == []              # the first input is no "regain"
    monitor.update(700_000)
    (lost,) = monitor.pop_texts()
    assert monitor.lost and (lost.severity, lost.text) == (Severity.CRITICAL, LOST_TEXT)
    monitor.update(800_000)
    assert monitor.pop_texts() == []                                   # said once
    monitor.note_input(2_400_000, MAV1, sample(2_400_000))
    monitor.update(2_440_000)
    (regained,) = monitor.pop_texts()
    assert (regained.severity, regained.text) == (Severity.INFO, "Manual control regained after 2.3 s")


def test_arming_needs_input_only_in_a_mode_that_flies_on_the_sticks():
    monitor = ManualInputMonitor(params())
    assert monitor.arming_failure(0, mode_needs_manual=True) == NO_INPUT_TEXT
    assert monitor.arming_failure(0, mode_needs_manual=False) is None
    monitor.note_input(0, MAV1, sample(0))
    assert monitor.arming_failure(0, mode_needs_manual=True) is None


def test_com_rcl_except_bits_name_where_a_loss_is_no_failsafe():
    assert not ManualInputMonitor(params()).loss_excepted(RcLossException.MISSION)
    monitor = ManualInputMonitor(params(COM_RCL_EXCEPT=5))
    assert [monitor.loss_excepted(k) for k in RcLossException] == [True, False, True]


def test_params_change_at_run_time():
    monitor = ManualInputMonitor(params())
    monitor.note_input(0, MAV1, sample(0))
    monitor.set_params(params(COM_RC_LOSS_T=0.1))
    assert not monitor.present(100_001)


def test_radio_failsafe_on_silence_after_rc_fs_timeout_and_cleared_by_the_next_good_frame():
    radio = RadioFailsafe(params())
    radio.update(5_000_000)
    assert not radio.failsafe and not radio.present  # never a frame: no radio to lose, no sticks
    radio.note_frame(5_000_000, 1500)
    radio.update(5_999_999)
    assert not radio.failsafe and radio.present
    radio.update(6_000_000)                        # RC_FS_TIMEOUT 1 s
    assert radio.failsafe and not radio.present
    assert [(t.severity, t.text) for t in radio.pop_texts()] == [(Severity.WARNING, RADIO_FAILSAFE_TEXT)]
    radio.note_frame(6_100_000, 1500)
    assert not radio.failsafe and [t.text for t in radio.pop_texts()] == [RADIO_FAILSAFE_CLEARED_TEXT]
    radio.set_params(params(RC_FS_TIMEOUT=3.0))
    radio.update(7_100_000)
    assert not radio.failsafe


def test_radio_failsafe_on_three_low_throttle_frames_below_fs_thr_value():
    radio = RadioFailsafe(params())
    radio.note_frame(0, 974)
    radio.note_frame(1, 974)
    assert not radio.failsafe and not radio.valid  # counting: not a valid input meanwhile
    radio.note_frame(2, 975)                       # at the value is good: the count goes down
    radio.note_frame(3, 974)
    radio.note_frame(4, 974)
    assert radio.failsafe
    radio.note_frame(5, 1100)
    radio.note_frame(6, 1100)
    assert radio.failsafe                          # 3 -> 1: not yet
    radio.note_frame(7, 1100)
    assert not radio.failsafe and radio.valid


def test_radio_failsafe_disabled_by_fs_thr_enable_zero_and_moved_by_fs_thr_value():
    off = RadioFailsafe(params(FS_THR_ENABLE=0))
    for t in range(5):
        off.note_frame(t, 950)
    off.update(10_000_000)
    assert not off.failsafe
    higher = RadioFailsafe(params(FS_THR_VALUE=1050))
    for t in range(3):
        higher.note_frame(t, 1000)
    assert higher.failsafe
