"""One emulated vehicle: plant runner, HAL, firmware task table and scheduler, wired together.

    with Sitl(SitlConfig(timing="lockstep", seed=1)) as sitl:
        sitl.firmware.arm(sitl.now_us())
        sitl.run_for(10.0)

With `log_dir` set, every run writes its flight logs to a fresh subdirectory of it (see
docs/flight_logs.md): the MAVLink telemetry log `flight.tlog`, the truth log `truth.csv`, and the
autopilot's onboard logs in its profile's format (docs/logs.md: ULog for px4, DataFlash for
ardupilot), which log download serves.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim import kernels
from firmware_sim.runtime.firmware import BASE_RATE_HZ, Firmware
from firmware_sim.sim.hal import Hal
from firmware_sim.mavlink.identity import FIRMWARE_VERSION
from firmware_sim.mavlink.impairment import LinkImpairment
from firmware_sim.mavlink.link import Link, TcpServerEndpoint, UdpEndpoint
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.signing import Signing, SigningConfig
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.emulator_params import default_store
from firmware_sim.runtime.pacing import LOCKSTEP, PACED, STEPPED, TIMINGS, SlowPaceWarning
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.runtime.log_store import DATAFLASH, ULOG, LogStore
from firmware_sim.runtime.plant_runner import make_plant_runner
from firmware_sim.runtime.scheduler import Scheduler, Task
from firmware_sim.runtime.state_file import VehicleStateFile
from firmware_sim.logs import onboard_log
from firmware_sim.logs.ardupilot_log import open_dataflash
from firmware_sim.logs.onboard_log import OnboardLog
from firmware_sim.logs.px4_log import open_ulog
from firmware_sim.logs.tlog import TlogWriter
from firmware_sim.logs.truth_log import DEFAULT_RATE_HZ, TASK_BUDGET_US, TASK_PRIORITY, TruthLog, check_rate
from slidequad_fc.airframe import Airframe
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.mission_items import MissionStore

DEFAULT_HOME = GeodeticPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home, Zurich

# PX4 SITL's UDP layout for instance i (px4-rc.mavlink): GCS link 18570+i -> 14550, API link
# 14580+i -> 14540+i, and (px4 profile) the onboard payload link 14280+i -> 14030+i (a camera or
# other payload; PX4 caps it at 4000 B/s) and the gimbal link 13030+i -> 13280+i
GCS_LOCAL_PORT, GCS_REMOTE_PORT = 18570, 14550
API_LOCAL_PORT, API_REMOTE_PORT = 14580, 14540
PAYLOAD_LOCAL_PORT, PAYLOAD_REMOTE_PORT = 14280, 14030
GIMBAL_LOCAL_PORT, GIMBAL_REMOTE_PORT = 13030, 13280
TLOG_NAME, TRUTH_LOG_NAME = "flight.tlog", "truth.csv"
MAX_RUNS_PER_SECOND = 1000  # run directories one log dir may get within one second (suffixes _2, _3, ...)
PACE_CHECK_RATE_HZ = 10


@dataclass(frozen=True)
class LinkConfig:
    """Where the vehicle talks MAVLink. `default_links`: PX4's send-first UDP endpoints (GCS and API;
    with the px4 profile also payload and gimbal)."""

    instance: int = 0
    profile: str = "px4"
    default_links: bool = True
    gcs: tuple[tuple[str, int], ...] = ()     # extra send-first UDP remotes (a GCS on another machine)
    listen: tuple[tuple[str, int], ...] = ()  # udpin endpoints: wait for the GCS to talk first
    tcp: tuple[int, ...] = ()                  # TCP server ports (ArduPilot style)
    api: tuple[tuple[str, int], ...] = ()     # extra send-first UDP remotes at the API link's (onboard) rates
    impairment: LinkImpairment = LinkImpairment()  # a bad radio on every UDP endpoint (docs/bad_radio.md)
    signing: SigningConfig = SigningConfig()   # MAVLink 2 signing (docs/signing.md)

    @property
    def system_id(self) -> int:
        return self.instance + 1


@dataclass(frozen=True)
class SitlConfig:
    timing: str = PACED                   # see firmware_sim.runtime.pacing: "paced", "lockstep", "free-running", "stepped"
    speedup: float = 1.0                  # simulated seconds per wall second asked for (not in lockstep)
    seed: int = 0
    home: GeodeticPoint = DEFAULT_HOME
    params: dict[str, float] = field(default_factory=dict)  # NAME -> value overrides, validated
    link: LinkConfig | None = None        # None: no MAVLink (paper studies, tests of the flight core)
    state_dir: Path | None = None         # where parameters and missions persist; None: nowhere
    wipe: bool = False                    # forget what state_dir holds
    log_dir: Path | None = None           # flight logs go to a new subdirectory per run; None: no logs
    log_rate_hz: int = DEFAULT_RATE_HZ    # rows per second of truth.csv

    def __post_init__(self):
        if self.timing not in TIMINGS:
            raise ValueError(f"timing must be one of {', '.join(TIMINGS)}, not {self.timing!r}")


def new_log_run_dir(log_dir: Path, now: datetime | None = None) -> Path:
    """A fresh `log_dir/YYYY-MM-DD_HH-MM-SS` (local time), suffixed _2, _3, ... if taken; atomic,
    so vehicles sharing a log dir cannot get the same one."""
    stamp = (now or datetime.now()).strftime("%Y-%m-%d_%H-%M-%S")
    log_dir.mkdir(parents=True, exist_ok=True)
    for n in range(1, MAX_RUNS_PER_SECOND + 1):
        path = log_dir / (stamp if n == 1 else f"{stamp}_{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{log_dir}: {MAX_RUNS_PER_SECOND} run directories for {stamp} exist already")


def build_link(config: LinkConfig, seed: int = 0) -> tuple[Link, dict]:
    """The endpoints of `config` and the stream-rate kind ("gcs", "api", "payload", "gimbal") of each;
    its impairment, if any, seeded from `seed` (streams of their own: the plant's noise draws are
    untouched). The default links forward (PX4's -f), every link with a profile that routes on all."""
    i, sysid, compid = config.instance, config.system_id, 1
    profile = PROFILES[config.profile]
    endpoints, kinds = [], {}

    def add(endpoint, kind, forwarding=profile.forward_on_every_link):
        endpoint.forwarding = forwarding
        endpoints.append(endpoint)
        kinds[endpoint] = kind
    try:
        if config.default_links:  # loopback only: another host is reached by asking (--gcs, --listen, ...)
            add(UdpEndpoint("gcs", ("127.0.0.1", GCS_LOCAL_PORT + i), sysid, compid,
                            remote=("127.0.0.1", GCS_REMOTE_PORT)), "gcs", True)
            add(UdpEndpoint("api", ("127.0.0.1", API_LOCAL_PORT + i), sysid, compid,
                            remote=("127.0.0.1", API_REMOTE_PORT + i)), "api", True)
            if profile.onboard_links:
                add(UdpEndpoint("payload", ("127.0.0.1", PAYLOAD_LOCAL_PORT + i), sysid, compid,
                                remote=("127.0.0.1", PAYLOAD_REMOTE_PORT + i)), "payload", True)
                add(UdpEndpoint("gimbal", ("127.0.0.1", GIMBAL_LOCAL_PORT + i), sysid, compid,
                                remote=("127.0.0.1", GIMBAL_REMOTE_PORT + i)), "gimbal", True)
        for n, remote in enumerate(config.gcs):
            add(UdpEndpoint(f"gcs{n + 1}", ("0.0.0.0", 0), sysid, compid, remote=remote), "gcs")
        for n, remote in enumerate(config.api):
            add(UdpEndpoint(f"api{n + 1}", ("0.0.0.0", 0), sysid, compid, remote=remote), "api")
        for n, bind in enumerate(config.listen):
            add(UdpEndpoint(f"listen{n + 1}", bind, sysid, compid), "gcs")
        for n, port in enumerate(config.tcp):
            add(TcpServerEndpoint(f"tcp{n + 1}", ("0.0.0.0", port), sysid, compid), "gcs")
    except OSError:
        for endpoint in endpoints:
            endpoint.close()
        raise
    link = Link(endpoints)
    if config.impairment.active:
        link.impair(config.impairment, seed)
    return link, kinds


class Sitl:
    """Build with a config, optionally `add_task`, then `run_for`/`run_until`; `close` stops the plant
    runner (joining the plant's thread when free-running) and closes the link and the logs."""

    def __init__(self, config: SitlConfig, compile_notice=None):
        """`compile_notice` (a `firmware_sim.compile_notice.CompileNotice`) is told what is compiled,
        if the kernels must be compiled first."""
        self.config = config
        if config.log_dir is not None:
            check_rate(config.log_rate_hz)
        self.store = default_store()
        missions = MissionStore()
        self.state_file = VehicleStateFile(config.state_dir) if config.state_dir is not None else None
        if self.state_file is not None:
            if config.wipe:
                self.state_file.wipe()
            report = self.state_file.load(self.store, missions)
            if not report.clean:
                print(f"slidequad: state file {self.state_file.path}: {report}", file=sys.stderr)
        for name, value in config.params.items():  # the command line wins over the saved state
            self.store.set(name, value)
        values = self.store.values()
        kernels.warm_up_all(compile_notice)  # compiled (after an install) or loaded now, before the clock starts
        airframe = Airframe.from_geometry()
        profile = PROFILES[config.link.profile] if config.link else PROFILES["px4"]
        self.plant = Plant(PlantConfig.from_params(values, airframe=airframe))
        self.hal = Hal(self.plant)
        self.runner = make_plant_runner(self.hal, config.timing, config.speedup)
        self.boot_unix_us = time.time_ns() // 1000  # simulated time 0, for the tlog's timestamps
        self.firmware = Firmware(self.store, self.hal, config.home, config.seed, airframe, missions,
                                 first_item_seq=1 if profile.item0_is_home else 0,
                                 arducopter=profile.arducopter_modes)
        self.firmware.param_listeners.append(self._save_params)  # its own calibrations persist too
        self._tasks: list[Task] = list(self.firmware.tasks())
        self._profile = profile
        self.log_store = LogStore(config.log_dir, DATAFLASH if profile.name == "ardupilot" else ULOG)
        self.mavlink: MavlinkVehicle | None = None
        if config.link is not None:
            link, kinds = build_link(config.link, config.seed)
            # stepped, the link's timers run on simulated time too: nothing the vehicle does depends on the machine
            stepped = {"housekeeping_clock_us": self.runner.clock.now_us} if config.timing == STEPPED else {}
            self.mavlink = MavlinkVehicle(self.firmware, link, kinds, profile, config.link.system_id, **stepped,
                                          on_params_changed=self._save_params, on_mission_changed=self._save_mission,
                                          signing=self._signing(config.link.signing), log_store=self.log_store)
            self._tasks.extend(self.mavlink.tasks())
            pacer = getattr(self.runner, "pacer", None)
            if pacer is not None:  # paced: the link is served in the pacer's sleeps too
                pacer.idle_work = self.mavlink.serve_idle
        self.log_run_dir: Path | None = None
        self._logs: list[TlogWriter | TruthLog | OnboardLog] = []
        if config.log_dir is not None:
            try:
                self._open_logs(config.log_dir)
            except OSError:  # the plant thread has not started: only files and sockets to close
                for log in self._logs:
                    log.close()
                if self.mavlink is not None:
                    self.mavlink.close()
                raise
        self._stop = threading.Event()
        self._pace_warning = SlowPaceWarning(self.runner.meter)
        self._tasks.append(Task("pace_monitor", self._check_pace, PACE_CHECK_RATE_HZ, 100, 40))
        self.scheduler: Scheduler | None = None
        self._wall_start_ns = self._wall_end_ns = 0
        self._sim_start_us = self._sim_end_us = 0
        self._cpu_start_ns = self._cpu_end_ns = 0
        self.firmware.load_source = self._load_permille

    def _open_logs(self, log_dir: Path) -> None:
        self.log_run_dir = new_log_run_dir(log_dir)
        truth_log = TruthLog(self.log_run_dir / TRUTH_LOG_NAME, self.firmware, self.hal)
        self._logs.append(truth_log)
        self._tasks.append(Task("truth_log", truth_log, self.config.log_rate_hz, TASK_BUDGET_US, TASK_PRIORITY))
        if self.mavlink is not None:
            tlog = TlogWriter(self.log_run_dir / TLOG_NAME, self.runner.clock.now_us, self.boot_unix_us)
            self._logs.append(tlog)
            self.mavlink.link.recorder = tlog.record
        onboard = OnboardLog(self.log_store, self.log_run_dir, self.firmware, self._onboard_rule(),
                             self._open_onboard_session, self.boot_unix_us)
        self._logs.append(onboard)
        if self.mavlink is not None:  # the texts the link words itself (refusals, warnings) go in too
            self.mavlink.text_listeners.append(onboard.text)
        self._tasks.append(Task("onboard_log", onboard, onboard_log.RATE_HZ, onboard_log.TASK_BUDGET_US,
                                onboard_log.TASK_PRIORITY))

    def _onboard_rule(self) -> str:
        return "ardupilot" if self.log_store.kind == DATAFLASH else "px4"

    def _open_onboard_session(self, path: Path, now_us: int, params: list):
        """A new onboard log file in the profile's format."""
        if self.log_store.kind == DATAFLASH:
            return open_dataflash(path, now_us, self.firmware, params, mode_number=self._mode_number,
                                  boot_unix_us=self.boot_unix_us, software_version=FIRMWARE_VERSION,
                                  defaults={d.name: float(d.default) for d in self.store})
        values = self.store.values()
        max_thrust_n = 4.0 * values["CA_KF"] * values["CA_W_MAX"] ** 2
        system_id = self.config.link.system_id if self.config.link else 1
        return open_ulog(path, now_us, self.firmware, params, system_id=system_id, boot_unix_us=self.boot_unix_us,
                         max_thrust_n=max_thrust_n, software_version=FIRMWARE_VERSION)

    def _mode_number(self, state) -> int:
        """The profile's custom_mode of a navigation state; 255 (a reader's UNKNOWN) for one it cannot show."""
        try:
            return self._profile.custom_mode(state)
        except KeyError:
            return 255

    def _signing(self, config: SigningConfig) -> Signing:
        """The signing state: the key from `config`, else from the state file, where changes are kept."""
        if self.state_file is None:
            return Signing(config)
        stored, problem = self.state_file.load_signing()
        if problem is not None:
            print(f"slidequad: {problem}", file=sys.stderr)
        return Signing(config, stored, save=self.state_file.save_signing)

    def _save_params(self, *_changed) -> None:
        if self.state_file is not None:
            self._persist(self.state_file.save_params, self.store)

    def _save_mission(self) -> None:
        if self.state_file is not None:
            self._persist(self.state_file.save_mission, self.firmware.missions)

    @staticmethod
    def _persist(save, what) -> None:
        try:
            save(what)
        except OSError as exc:  # a full disk must not take the vehicle down
            print(f"slidequad: could not save state: {exc}", file=sys.stderr)

    def _check_pace(self, now_us: int) -> None:
        """Warn the console and the ground station when the machine cannot keep the pace asked;
        stop the vehicle when its plant has failed (a free-running plant's thread)."""
        if self.runner.error is not None:
            raise RuntimeError("the plant failed") from self.runner.error
        text = self._pace_warning.check()
        if text is None:
            return
        print(f"slidequad: {text}", file=sys.stderr, flush=True)
        if self.mavlink is not None:
            severity = mavlink.MAV_SEVERITY_WARNING if self._pace_warning.warned else mavlink.MAV_SEVERITY_INFO
            self.mavlink.status_text(severity, text)

    def _load_permille(self) -> int:
        """The share of time the firmware's tasks take, from their mean execution times."""
        if self.scheduler is None:
            return 0
        busy = sum(s.total_exec_ns / s.runs * (1e6 / s.period_us) for s in self.scheduler.stats.values() if s.runs)
        factor = self.runner.meter.factor or 1.0
        return min(1000, int(busy / 1e9 * 1000 * factor))

    def endpoints(self) -> list[str]:
        return self.mavlink.link.describe() if self.mavlink else []

    def add_task(self, task: Task) -> None:
        if self.scheduler is not None:
            raise RuntimeError("tasks must be added before the vehicle starts")
        self._tasks.append(task)

    def start(self) -> None:
        if self.scheduler is None:
            self.runner.start()
            self.scheduler = Scheduler(tuple(self._tasks), BASE_RATE_HZ, self.runner.clock, stop_event=self._stop)
            self._wall_start_ns, self._cpu_start_ns = time.perf_counter_ns(), time.process_time_ns()
            self._sim_start_us = self.scheduler.start_us

    def reset_stats(self) -> None:
        """Start the summary's window afresh, so that a warm-up (boot, first calls) is left out."""
        self.start()
        self.scheduler.reset_stats()
        self._wall_start_ns, self._cpu_start_ns = time.perf_counter_ns(), time.process_time_ns()
        self._sim_start_us = self.now_us()

    def now_us(self) -> int:
        return self.runner.clock.now_us()

    def run_until(self, until_us: int | None) -> None:
        """Run the firmware until simulated time `until_us` (None: until `stop()` is called)."""
        self.start()
        try:
            self.scheduler.run(until_us)
        finally:
            self._sim_end_us = self.now_us()
            self._wall_end_ns, self._cpu_end_ns = time.perf_counter_ns(), time.process_time_ns()

    def run_for(self, duration_s: float) -> None:
        self.start()
        self.run_until(self.now_us() + int(round(duration_s * 1e6)))

    def stop(self) -> None:
        """Ask a running `run_until` to return (from a task, a signal handler or another thread);
        asked before the vehicle starts, it never runs."""
        self._stop.set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def close(self) -> None:
        self.stop()
        if self.scheduler is not None:  # started (a Ctrl-C during boot closes an unstarted vehicle)
            self.runner.stop()
        if self.mavlink is not None:
            self.mavlink.signing.save_timestamp()
            self.mavlink.close()
        for log in self._logs:
            log.close()

    def __enter__(self) -> "Sitl":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def summary(self) -> dict:
        """Achieved real-time factor, CPU use and per-task statistics from `start` (or the last
        `reset_stats`) to the end of the last run. The CPU is the whole process's (every thread): the
        vehicle's own when it has its process to itself, as under slidequad-sitl."""
        wall_s = (self._wall_end_ns - self._wall_start_ns) * 1e-9
        sim_s = (self._sim_end_us - self._sim_start_us) * 1e-6
        cpu_s = (self._cpu_end_ns - self._cpu_start_ns) * 1e-9
        tasks = self.scheduler.summaries() if self.scheduler else []
        return {"timing": self.config.timing,
                "speedup_requested": None if self.config.timing in (LOCKSTEP, STEPPED) else self.config.speedup,
                "sim_time_s": round(sim_s, 3), "wall_time_s": round(wall_s, 3),
                "real_time_factor": round(sim_s / wall_s, 3) if wall_s > 0 else None,
                "cpu_percent": round(100 * cpu_s / wall_s, 1) if wall_s > 0 else None,
                "cpu_ms_per_sim_s": round(1000 * cpu_s / sim_s, 2) if sim_s > 0 else None,
                "skipped_releases": sum(t["skipped"] for t in tasks),
                "pace_dilations": self.runner.dilations,
                "log_dir": str(self.log_run_dir) if self.log_run_dir else None,
                "link_impairment": self.mavlink.link.impairment_counts() if self.mavlink else {},
                "link_rx": self.mavlink.link.rx_counts() if self.mavlink else {},
                "signing": self.mavlink.signing.summary() if self.mavlink else None,
                "tasks": tasks}
