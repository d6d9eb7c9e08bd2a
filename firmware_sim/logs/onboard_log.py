"""The autopilot's own onboard log: when a log file starts and ends, what goes in besides the samples.

A scheduled task (50 Hz, after the control and health tasks, before the MAVLink tasks), like the
truth log: it reads what the bus and the flight code already hold and writes through a buffered
file, so the control path never waits for it. The format is the profile's: ULog for px4
(px4_log.py), DataFlash for ardupilot (ardupilot_log.py); where the file goes and what it is
called is the log store's (firmware_sim/runtime/log_store.py).

When a log runs is each autopilot's parameter, read as it reads it:
- px4, `SDLOG_MODE`: -1 never; 0 (default) from arming to disarming, a new log per arming;
  1 from boot until the first disarming, then per arming; 2 from boot until shutdown.
- ardupilot, `LOG_DISARMED`: 0 (default) only while armed, a new log per arming; 1 while
  disarmed too: one log from boot until shutdown.
Each log starts with every parameter, then records its samples, each status text the operator is
shown (the flight code's, and the link's own, handed to `text`: as a logged message with its syslog
level) and each parameter change.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Protocol

from firmware_sim.runtime.log_store import LogStore
from slidequad_fc.events import Severity, StatusText
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("SDLOG_MODE", 0, -1, 2, "",
             "Onboard log (px4 profile): -1 none, 0 arming to disarming, 1 boot to first disarming, 2 boot to "
             "shutdown", kind=ParamKind.INT32),
    ParamDef("LOG_DISARMED", 0, 0, 1, "",
             "Onboard log (ardupilot profile): 0 only while armed (a log per arming), 1 while disarmed too",
             kind=ParamKind.INT32),
)
RATE_HZ = 50
TASK_BUDGET_US = 150
TASK_PRIORITY = 14  # after the health task (13), before the MAVLink tasks (20, 21)
# syslog levels (ULog's `L` and MAVLink's MAV_SEVERITY share them)
SYSLOG_LEVEL = {Severity.INFO: 6, Severity.NOTICE: 5, Severity.WARNING: 4, Severity.ERROR: 3, Severity.CRITICAL: 2}


class Session(Protocol):
    def sample(self, now_us: int) -> None: ...

    def text(self, now_us: int, level: int, text: str) -> None: ...

    def param(self, now_us: int, name: str, value: float, is_int: bool) -> None: ...

    def close(self) -> None: ...


OpenSession = Callable[[Path, int, list], Session]  # (path, now_us, [(name, value, is_int)]) -> a session


class OnboardLog:
    """The task (`__call__(now_us)`). `rule` is "px4" (SDLOG_MODE) or "ardupilot" (LOG_DISARMED);
    `open_session` starts a file in the profile's format; `close` ends the one open."""

    def __init__(self, store: LogStore, run_dir: Path, firmware, rule: str, open_session: OpenSession,
                 boot_unix_us: int):
        if rule not in ("px4", "ardupilot"):
            raise ValueError(f"log rule {rule!r}: px4 or ardupilot")
        self._store, self._run_dir, self._fw, self._rule = store, run_dir, firmware, rule
        self._open_session, self._boot_unix_us = open_session, boot_unix_us
        self._params = firmware.store
        self._session: Session | None = None
        self._texts: list[tuple[int, str]] = []
        self._was_armed = False
        self._disarmed_once = False
        self._generation = -1
        self._values: dict[str, float] = {}
        self._failed = False
        firmware.event_listeners.append(self._on_event)

    def _on_event(self, event) -> None:
        if isinstance(event, StatusText):
            self.text(SYSLOG_LEVEL[event.severity], event.text)

    def text(self, level: int, text: str) -> None:
        """A status text the link sent (its MAV_SEVERITY is the syslog level), for the next run to log."""
        if self._session is not None:
            self._texts.append((level, text))

    def _wanted(self, armed: bool) -> bool:
        if self._rule == "ardupilot":
            return armed or self._params.get("LOG_DISARMED") >= 1
        mode = int(self._params.get("SDLOG_MODE"))
        if mode < 0:
            return False
        return armed or mode == 2 or (mode == 1 and not self._disarmed_once)

    def __call__(self, now_us: int) -> None:
        armed = self._fw.armed
        if self._was_armed and not armed:
            self._disarmed_once = True
        self._was_armed = armed
        wanted = self._wanted(armed)
        if wanted and self._session is None and not self._failed:
            self._start(now_us)
        session = self._session
        if session is None:
            return
        if self._params.generation != self._generation:
            self._log_param_changes(now_us, session)
        if self._texts:
            for level, text in self._texts:
                session.text(now_us, level, text)
            self._texts.clear()
        session.sample(now_us)
        if not wanted:  # the disarming's texts and state are the log's last records
            self.close()

    def _param_list(self) -> list[tuple[str, float, bool]]:
        values = self._params.values()
        return [(d.name, values[d.name], d.kind is ParamKind.INT32) for d in self._params]

    def _start(self, now_us: int) -> None:
        try:
            path = self._store.new_path(self._run_dir, self._boot_unix_us + now_us)
            params = self._param_list()
            self._session = self._open_session(path, now_us, params)
        except OSError as exc:  # a full disk must not take the vehicle down: no log this run
            print(f"slidequad: onboard log not written: {exc}", file=sys.stderr)
            self._failed = True
            return
        self._store.open_path = path
        self._generation = self._params.generation
        self._values = {name: value for name, value, _ in params}

    def _log_param_changes(self, now_us: int, session: Session) -> None:
        self._generation = self._params.generation
        for name, value, is_int in self._param_list():
            if self._values.get(name) != value:
                self._values[name] = value
                session.param(now_us, name, value, is_int)

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None
            self._store.open_path = None
            self._texts.clear()
