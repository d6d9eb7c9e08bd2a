"""The paper's two simulation studies, flown through the firmware runtime in lockstep.

Both start with the vehicle at rest on the ground at the origin, disarmed. After `ground_wait_s`
(the estimator's alignment, as before a real flight) it is armed and:
- waypoints: commanded to each waypoint in turn (a step setpoint); a waypoint is accepted once
  the vehicle has stayed within 0.10 m of it, slower than 0.10 m/s, for 1 s; the last is then
  held for `hold_after_s`. Times are counted from arming.
- figure-eight: climbs to the figure's centre, hovers for `hover_s`, then tracks `FigureEight`
  for `laps` periods (trajectory time 0 when tracking starts).
`feed` picks what the controller flies on: "truth" (the paper's setting, with `noise_deg` of
uniform roll/pitch noise) or "ekf" (the estimator on the simulated sensors).
`param_changes` sets parameters at given times after arming, as a PARAM_SET in flight would:
how the actuator faults (SIM_ARM_STUCK, SIM_MOT_FAIL, SIM_MOT_LOSS) are injected mid-flight.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from firmware_sim.paper.flight_record import FlightRecord
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.events import StatusText
from slidequad_fc.messages import ControlMode, TrajectorySetpoint
from slidequad_fc.trajectories import PAPER_WAYPOINTS_M, FigureEight, WaypointSequencer, paper_to_ned

RECORD_RATE_HZ = 100
FEEDS = ("truth", "ekf")


def _sitl(mode: ControlMode, feed: str, noise_deg: float, seed: int,
          overrides: dict[str, float] | None) -> Sitl:
    if feed not in FEEDS:
        raise ValueError(f"feed must be one of {FEEDS}, not {feed!r}")
    params = dict(overrides or {})
    params.update({"SQ_CTRL_MODE": float(mode), "SIM_TRUTH_EST": float(feed == "truth"),
                   "SIM_TRUTH_NOISE": noise_deg if feed == "truth" else 0.0})
    return Sitl(SitlConfig(timing="lockstep", seed=seed, params=params))


@dataclass
class WaypointRun:
    mode: ControlMode
    feed: str
    waypoints_ned_m: tuple[tuple[float, float, float], ...]
    reached_at_s: list[float]
    record: FlightRecord
    hover_speed_radps: float
    status_texts: list[tuple[float, str]]  # (seconds after arming, text) of the flight code's status texts


@dataclass
class FigureEightRun:
    mode: ControlMode
    feed: str
    trajectory: FigureEight
    laps: int
    noise_deg: float
    seed: int
    record: FlightRecord
    hover_speed_radps: float


class _Recorder:
    """A 100 Hz task that samples truth, setpoint and command, with time counted from `t0_us`."""

    def __init__(self, sitl: Sitl):
        self.sitl = sitl
        self.record = FlightRecord()
        self.t0_us: int | None = None

    def __call__(self, now_us: int) -> None:
        if self.t0_us is None:
            return
        bus = self.sitl.firmware.bus
        setpoint = bus.latest("trajectory_setpoint")
        truth = self.sitl.hal.sample_truth()
        self.record.sample(truth, setpoint, bus.latest("actuator_command"), self.t0_us)


class _ParamChanges:
    """A 100 Hz task setting parameters at (seconds after `t0_us`, {name: value}) times."""

    def __init__(self, sitl: Sitl, changes: Sequence[tuple[float, dict[str, float]]]):
        self.sitl = sitl
        self.pending = sorted(((int(round(t_s * 1e6)), values) for t_s, values in changes), key=lambda c: c[0])
        self.t0_us: int | None = None

    def __call__(self, now_us: int) -> None:
        while self.t0_us is not None and self.pending and now_us - self.t0_us >= self.pending[0][0]:
            for name, value in self.pending.pop(0)[1].items():
                self.sitl.store.set(name, value)


def _arm_after(sitl: Sitl, wait_s: float) -> int:
    sitl.run_for(wait_s)
    now_us = sitl.now_us()
    sitl.firmware.arm(now_us)
    return now_us


def fly_waypoints(mode: ControlMode, overrides: dict[str, float] | None = None, feed: str = "truth",
                  seed: int = 1, ground_wait_s: float = 5.0, waypoint_timeout_s: float = 30.0,
                  hold_after_s: float = 5.0,
                  param_changes: Sequence[tuple[float, dict[str, float]]] = ()) -> WaypointRun:
    waypoints = tuple(paper_to_ned(w) for w in PAPER_WAYPOINTS_M)
    sequencer = WaypointSequencer(waypoints)
    with _sitl(mode, feed, 0.0, seed, overrides) as sitl:
        recorder = _Recorder(sitl)
        judge = _WaypointJudge(sitl, sequencer, waypoint_timeout_s, hold_after_s)
        changes = _ParamChanges(sitl, param_changes)
        sitl.add_task(Task("paper_judge", judge, RECORD_RATE_HZ, 200, 20))
        sitl.add_task(Task("paper_record", recorder, RECORD_RATE_HZ, 200, 21))
        if param_changes:
            sitl.add_task(Task("paper_params", changes, RECORD_RATE_HZ, 200, 22))
        texts: list[tuple[float, str]] = []

        def note(event) -> None:
            if isinstance(event, StatusText) and judge.t0_us is not None:
                texts.append(((sitl.now_us() - judge.t0_us) * 1e-6, event.text))

        sitl.firmware.event_listeners.append(note)
        sitl.firmware.setpoint_source = lambda now_us, state: sequencer.setpoint(now_us)
        recorder.t0_us = judge.t0_us = changes.t0_us = _arm_after(sitl, ground_wait_s)
        sitl.run_until(None)  # the judge stops the run
        return WaypointRun(mode, feed, waypoints, sequencer.reached_at_s, recorder.record,
                           sitl.plant.hover_speed_radps(), texts)


class _WaypointJudge:
    """Accepts waypoints from the true position and ends the run when done or stuck."""

    def __init__(self, sitl: Sitl, sequencer: WaypointSequencer, timeout_s: float, hold_after_s: float):
        self.sitl, self.sequencer = sitl, sequencer
        self.timeout_us, self.hold_after_us = int(timeout_s * 1e6), int(hold_after_s * 1e6)
        self.t0_us: int | None = None
        self._leg_started_us = 0
        self._end_us: int | None = None

    def __call__(self, now_us: int) -> None:
        if self.t0_us is None:
            return
        if self._end_us is not None:
            if now_us >= self._end_us:
                self.sitl.stop()
            return
        state = self.sitl.firmware.bus.latest("vehicle_state_groundtruth")
        done = len(self.sequencer.reached_at_s)
        self.sequencer.update((now_us - self.t0_us) * 1e-6, state.position_ned_m, state.velocity_ned_mps)
        if len(self.sequencer.reached_at_s) != done:
            self._leg_started_us = now_us - self.t0_us
        if self.sequencer.finished:
            self._end_us = now_us + self.hold_after_us
        elif now_us - self.t0_us - self._leg_started_us > self.timeout_us:
            self.sitl.stop()  # this leg never settled: report it unreached


def fly_figure_eight(mode: ControlMode, noise_deg: float = 2.0, seed: int = 1, laps: int = 2,
                     trajectory: FigureEight | None = None, overrides: dict[str, float] | None = None,
                     feed: str = "truth", ground_wait_s: float = 5.0, hover_s: float = 6.0) -> FigureEightRun:
    trajectory = trajectory or FigureEight()
    start = trajectory.setpoint(0.0, 0)
    with _sitl(mode, feed, noise_deg, seed, overrides) as sitl:
        recorder = _Recorder(sitl)
        sitl.add_task(Task("paper_record", recorder, RECORD_RATE_HZ, 200, 21))
        sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, start.position_ned_m)
        _arm_after(sitl, ground_wait_s)
        sitl.run_for(hover_s)
        t0_us = recorder.t0_us = sitl.now_us()
        sitl.firmware.setpoint_source = lambda now_us, state: trajectory.setpoint((now_us - t0_us) * 1e-6, now_us)
        sitl.run_for(laps * trajectory.period_s + 0.005)
        return FigureEightRun(mode, feed, trajectory, laps, noise_deg, seed, recorder.record,
                              sitl.plant.hover_speed_radps())
