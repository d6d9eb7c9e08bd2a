"""`slidequad-gcs joystick` as a person uses it: in a terminal (tmux, keys sent with send-keys, the
screen read with capture-pane), flying a real `slidequad-sitl` in PX4's Position mode: take off on
the throttle, fly forward on the pitch key, land, and quit with q or Ctrl-C, the terminal restored."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
import uuid

import pytest
from gcs_cli import REPO, start_vehicles

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")

NED = re.compile(r"NED\s+(-?\d+\.\d+)\s+(-?\d+\.\d+)\s+(-?\d+\.\d+) m")
ALT = re.compile(r"alt\s+(-?\d+\.\d+) m")


class Terminal:
    """A tmux session of its own (its own server socket), 160 x 20, running one command."""

    def __init__(self, command: str):
        self.socket = f"slidequad-test-{uuid.uuid4().hex[:8]}"
        self._tmux("new-session", "-d", "-x", "160", "-y", "20", "-c", str(REPO),
                   f"{command}; echo EXIT=$?; sleep 120")

    def _tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True, text=True, check=True,
                              timeout=10).stdout

    def keys(self, *keys: str, gap_s: float = 0.0) -> None:
        for key in keys:
            self._tmux("send-keys", key)
            time.sleep(gap_s)

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p")

    def alternate_screen(self) -> bool:
        """Whether a full-screen program (curses) holds the terminal."""
        return self._tmux("display-message", "-p", "#{alternate_on}").strip() == "1"

    def wait_for(self, predicate, what: str, timeout_s: float = 60.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            screen = self.screen()
            if predicate(screen):
                return screen
            time.sleep(0.1)
        size = self._tmux("display-message", "-p", "#{window_width}x#{window_height}").strip()
        raise AssertionError(f"no {what} within {timeout_s} s; the screen ({size}):\n{self.screen()}")

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True, timeout=10)


def _status(screen: str) -> str:
    lines = screen.splitlines()
    return lines[1] if len(lines) > 1 else ""


def _altitude_m(screen: str) -> float:
    match = ALT.search(_status(screen))
    return float(match.group(1)) if match else float("nan")


def _north_m(screen: str) -> float:
    match = NED.search(_status(screen))
    return float(match.group(1)) if match else float("nan")


@pytest.fixture
def terminal():
    opened = []

    def start(command: str) -> Terminal:
        opened.append(Terminal(command))
        return opened[-1]
    yield start
    for term in opened:
        term.close()


def _joystick_command(url: str) -> str:
    return f"{sys.executable} -m gcs_scripts.cli --connect {url} joystick"


def test_a_person_takes_off_flies_forward_and_lands_in_position_mode_then_quits(sitl_process, terminal):
    vehicle = start_vehicles(sitl_process, 1)[0]
    term = terminal(_joystick_command(vehicle.url))
    # GIVEN the panel showing the vehicle, disarmed, its checks passed, on the keyboard's sticks
    term.wait_for(lambda s: "MANUAL_CONTROL at 25 Hz" in s and " ready " in _status(s), "ready vehicle")
    assert term.alternate_screen()
    # WHEN Position mode is asked for and the vehicle armed
    term.keys("p")
    term.wait_for(lambda s: _status(s).startswith("POSCTL"), "Position mode")
    term.keys("A")
    term.wait_for(lambda s: "ARMED" in _status(s) and "arm: ACCEPTED" in s, "arming")
    # AND the throttle pushed to 0.8: it climbs (Position mode: mid stick holds, above climbs)
    term.keys(*["Up"] * 16)
    term.wait_for(lambda s: "throttle 0.80" in s, "throttle at 0.8", timeout_s=5)
    term.wait_for(lambda s: _altitude_m(s) > 1.5, "climb above 1.5 m")
    # AND at mid throttle it holds its altitude while the pitch key, held (auto-repeat), flies it north
    term.keys("m")
    held = _altitude_m(term.wait_for(lambda s: "throttle 0.50" in s, "mid throttle", timeout_s=5))
    term.keys(*["w"] * 20, gap_s=0.05)
    screen = term.wait_for(lambda s: _north_m(s) > 2.0, "flight north")
    assert abs(_altitude_m(screen) - held) < 1.0
    # AND the stick springs back to centre once the key is quiet, and Land lands and disarms
    term.wait_for(lambda s: "pitch +0.00" in s, "pitch back at centre", timeout_s=5)
    term.keys("l")
    term.wait_for(lambda s: "Land: ACCEPTED" in s, "Land accepted", timeout_s=10)
    landed = term.wait_for(lambda s: "disarmed" in _status(s), "landing and disarming")
    assert _altitude_m(landed) < 0.3 and _north_m(landed) > 2.0
    # THEN q ends the program with status 0 and gives the terminal back
    term.keys("q")
    screen = term.wait_for(lambda s: "EXIT=" in s, "exit")
    assert "EXIT=0" in screen and not term.alternate_screen()
    assert re.search(r"joystick: \d+ stick messages sent; last seen LOITER\s+disarmed", screen), screen


def test_ctrl_c_ends_the_joystick_cleanly(sitl_process, terminal):
    vehicle = start_vehicles(sitl_process, 1)[0]
    term = terminal(_joystick_command(vehicle.url))
    term.wait_for(lambda s: "MANUAL_CONTROL at 25 Hz" in s and "disarmed" in s, "panel")
    assert term.alternate_screen()
    term.keys("C-c")
    screen = term.wait_for(lambda s: "EXIT=" in s, "exit")
    assert "EXIT=0" in screen and "Traceback" not in screen and not term.alternate_screen()
    assert "stick messages sent" in screen
