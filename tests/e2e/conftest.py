"""Fixtures for end-to-end tests: `slidequad-sitl` as its own process on free loopback ports."""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

# The vehicles run paced lockstep at this speed-up: faster than real time where the machine can, and
# slower, flying the same flights, where it cannot (a loaded CI runner, the other test worker).
E2E_SPEEDUP = "4"


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class SitlProcess:
    """A running emulator; `stop()` ends it with SIGTERM (clean exit) and returns its output."""

    def __init__(self, args: list[str], state_dir: Path):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--state-dir", str(state_dir),
                                      "--status-interval", "0", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self._lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def wait_until_serving(self, timeout_s: float = 120.0) -> None:
        """Until the banner has listed the endpoints (they are bound by then)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"slidequad-sitl exited:\n{self.stop()}")
            lines = list(self._lines)
            if any("state in" in line for line in lines) and any(line.startswith("  ") for line in lines):
                return
            time.sleep(0.05)
        raise AssertionError(f"slidequad-sitl did not start within {timeout_s} s:\n{self.output}")

    def stop(self, timeout_s: float = 15.0) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"slidequad-sitl did not stop within {timeout_s} s:\n{self.output}")
        finally:
            self._reader.join(timeout=5.0)
            self.proc.stdout.close()
        return self.output


def _process_starter(new_state_dir):
    """`start(args, state_dir=None) -> SitlProcess`, serving, and `stop_all()`; `new_state_dir()` gives
    the state directory of a start that names none."""
    started = []

    def start(args: list[str], state_dir: Path | None = None) -> SitlProcess:
        process = SitlProcess(args, state_dir or new_state_dir())
        started.append(process)
        process.wait_until_serving()
        return process

    def stop_all() -> None:
        for process in started:
            process.stop()
    return start, stop_all


@pytest.fixture
def sitl_process(tmp_path):
    """Start `slidequad-sitl` with extra args: `start(args) -> SitlProcess`, serving; stopped afterwards."""
    numbers = itertools.count()
    start, stop_all = _process_starter(lambda: tmp_path / f"state{next(numbers)}")
    yield start
    stop_all()


@pytest.fixture(scope="module")
def module_sitl_process(tmp_path_factory):
    """`sitl_process` for a vehicle a whole module shares (tests that reset its state between them):
    `start(args) -> SitlProcess`; every process started is stopped after the module's last test."""
    start, stop_all = _process_starter(lambda: tmp_path_factory.mktemp("state"))
    yield start
    stop_all()
