"""`slidequad-sitl` as a child process: started, its output kept, stopped cleanly, never orphaned.

Started as `python -m firmware_sim.sitl_cli` through a two-line bootstrap that, on Linux, asks the
kernel to send the vehicle SIGTERM when the thread that started it dies (PR_SET_PDEATHSIG, kept
across exec), so a test process that is killed (a timeout's hard exit, a crashed xdist worker)
takes its vehicles with it. Start vehicles from a thread that outlives them (the main thread, an
event loop's thread). Stopping is SIGTERM (the vehicle flushes its logs and prints its summary),
then SIGKILL after a grace period; a swarm's supervisor forwards SIGTERM to its vehicles, and
when it has to be killed its vehicles are killed first (their pids are in its output).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

PR_SET_PDEATHSIG = 1
BOOTSTRAP = (
    "import os, signal, sys\n"
    "try:\n"
    "    import ctypes; ctypes.CDLL(None, use_errno=True).prctl(%d, int(signal.SIGTERM))\n"
    "except (OSError, AttributeError):\n"
    "    pass\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    sys.exit('slidequad_testing: the test process ended before the vehicle started')\n"
    "os.execv(sys.executable, [sys.executable, '-m', 'firmware_sim.sitl_cli', *sys.argv[2:]])\n"
) % PR_SET_PDEATHSIG
STOP_GRACE_S = 20.0  # beyond the swarm supervisor's own 15 s for its vehicles
POLL_S = 0.05
SWARM_CHILD = re.compile(r"^slidequad-sitl: vehicle sysid \d+: pid (\d+)$", re.M)


class VehicleProcessError(RuntimeError):
    """The vehicle's process did not do what was asked (start, keep running, stop)."""


class VehicleProcess:
    """A running `slidequad-sitl ARGV`; its output (stdout and stderr, in order) is kept whole."""

    def __init__(self, argv: list[str], cwd: Path | None = None, env: dict | None = None):
        self.argv = list(argv)
        environment = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-c", BOOTSTRAP, str(os.getpid()), *self.argv],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, errors="replace", cwd=cwd, env=environment)
        self.pid = self.proc.pid
        self._lines: list[str] = []
        self._reader = threading.Thread(target=self._read, name=f"slidequad-sitl-{self.pid}-output", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def tail(self, lines: int = 40) -> str:
        return "".join(self._lines[-lines:])

    @property
    def running(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def wait_for(self, found: Callable[[str], object], timeout_s: float, what: str):
        """Until `found(output)` is truthy (returned); raises if the process exits or time runs out."""
        deadline = time.monotonic() + timeout_s
        while True:
            result = found(self.output)
            if result:
                return result
            if not self.running:
                self._reader.join(timeout=2.0)
                result = found(self.output)
                if result:
                    return result
                raise VehicleProcessError(f"slidequad-sitl exited with status {self.returncode} before {what}; "
                                          f"its output:\n{self.tail()}")
            if time.monotonic() > deadline:
                raise VehicleProcessError(f"slidequad-sitl: no {what} within {timeout_s:g} s; its output:\n{self.tail()}")
            time.sleep(POLL_S)

    def swarm_children(self) -> list[int]:
        """The pids of a swarm supervisor's vehicles, as it announced them."""
        return [int(pid) for pid in SWARM_CHILD.findall(self.output)]

    def stop(self, grace_s: float = STOP_GRACE_S) -> str:
        """SIGTERM, then (after `grace_s`) SIGKILL of the vehicles and the process; returns the output.
        Raises VehicleProcessError if it had to be killed."""
        killed = False
        if self.running:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                killed = True
                for pid in self.swarm_children():
                    _kill_if_child_of(pid, self.pid)
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5.0)
        self.proc.stdout.close()
        if killed:
            raise VehicleProcessError(f"slidequad-sitl did not stop within {grace_s:g} s of SIGTERM: killed; "
                                      f"its output:\n{self.tail()}")
        return self.output


def _kill_if_child_of(pid: int, parent: int) -> None:
    """SIGKILL `pid` if it is still `parent`'s child (not a reused pid)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return
    if ppid == parent:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
