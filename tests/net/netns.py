"""Two "hosts" on one Linux machine: network namespaces joined by a veth pair (root and iproute2 only).

    with TwoHosts.create() as hosts:        # namespaces sq<pid>a<n> and sq<pid>b<n>, a /30 between them
        vehicle = hosts.start(hosts.a, [sys.executable, "-m", "firmware_sim.sitl_cli", ...])
        result = hosts.run(hosts.b, [sys.executable, "-m", "gcs_scripts.fly_mission", ...], timeout_s=180)

Each namespace has its own loopback and one veth end with an address; nothing else (no route to the
machine's real network, no 127.0.0.1 shared with the other host). Processes run inside with
`ip netns exec NAME ...`; `close()` (and the context manager, even when the body raises) stops
every process it started (SIGTERM, then SIGKILL after a timeout), kills anything still inside the
namespaces, deletes them (which removes the veth pair) and checks that nothing is left.

Names carry this process's pid and a counter, so parallel runs never share one; the /30 is derived
from the same numbers (namespaces have their own routing tables, so this is belt and braces).
"""

from __future__ import annotations

import atexit
import functools
import ipaddress
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

IFNAMSIZ = 15  # Linux interface names: at most 15 characters (the veth ends are named like the namespaces)
COMMAND_TIMEOUT_S = 20.0
_counter = itertools.count()
_open: list["TwoHosts"] = []  # closed at interpreter exit if a run is cut short (Ctrl-C, a crash)


def name_prefix() -> str:
    """Every namespace this process creates starts with this (the leftover check looks for it)."""
    return f"sq{os.getpid()}"


def find_ip() -> str | None:
    """The iproute2 `ip` binary: on PATH, or in the sbin directories a non-login PATH may lack."""
    found = shutil.which("ip")
    if found:
        return found
    for candidate in ("/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip"):
        if os.access(candidate, os.X_OK):
            return candidate
    return None


def _ip(*args: str, timeout_s: float = COMMAND_TIMEOUT_S, check: bool = True) -> subprocess.CompletedProcess:
    ip = find_ip()
    if ip is None:
        raise RuntimeError("iproute2 `ip` not found")
    result = subprocess.run([ip, *args], capture_output=True, text=True, timeout=timeout_s)
    if check and result.returncode != 0:
        raise RuntimeError(f"`ip {' '.join(args)}` failed ({result.returncode}): "
                           f"{(result.stderr or result.stdout).strip()}")
    return result


def list_namespaces() -> list[str]:
    """Names of the machine's named network namespaces (`ip netns list`, ids stripped)."""
    out = _ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


@functools.lru_cache(maxsize=1)
def unavailable_reason() -> str | None:
    """Why two namespaces and a veth pair cannot be made here (None: they can). Probes once per
    process: creates a namespace, a veth pair inside it, runs a command in it, deletes it."""
    if not sys.platform.startswith("linux"):
        return f"network namespaces need Linux (this is {sys.platform})"
    if find_ip() is None:
        return "iproute2 `ip` not found (apt-get install iproute2)"
    who = "root" if os.geteuid() == 0 else f"uid {os.geteuid()}, not root"
    probe = f"{name_prefix()}p"
    _remove_stale(probe)
    try:
        _ip("netns", "add", probe)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        return f"cannot create a network namespace ({who}): {exc}"
    try:
        _ip("-n", probe, "link", "add", f"{probe}x", "type", "veth", "peer", "name", f"{probe}y")
        _ip("netns", "exec", probe, "true")
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        return f"network namespaces only partly usable here ({who}): {exc}"
    finally:
        _ip("netns", "del", probe, check=False)
    if probe in list_namespaces():
        return f"could not delete the probe namespace {probe}"
    return None


def _remove_stale(name: str) -> None:
    """A namespace with one of our names left by an earlier run whose pid this process now has
    (a run cannot share its pid with a live one): deleted if nothing runs in it."""
    if name in list_namespaces() and not _ip("netns", "pids", name, check=False).stdout.split():
        _ip("netns", "del", name, check=False)


def leftovers() -> list[str]:
    """Namespaces of this process still present (should be none once every `TwoHosts` is closed)."""
    if not sys.platform.startswith("linux") or find_ip() is None:
        return []
    mine = re.compile(rf"{name_prefix()}[abp][0-9]*")
    return [name for name in list_namespaces() if mine.fullmatch(name)]


class NetnsProcess:
    """A command running inside a namespace, stdout and stderr captured by reader threads."""

    def __init__(self, label: str, namespace: str, argv: list[str], env: dict[str, str] | None = None):
        self.label, self.namespace, self.argv = label, namespace, argv
        env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([find_ip(), "netns", "exec", namespace, *argv], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
        self._out: list[str] = []
        self._err: list[str] = []
        self._readers = [threading.Thread(target=self._read, args=(stream, lines), daemon=True)
                         for stream, lines in ((self.proc.stdout, self._out), (self.proc.stderr, self._err))]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line)

    @property
    def stdout(self) -> str:
        return "".join(self._out)

    @property
    def stderr(self) -> str:
        return "".join(self._err)

    def describe(self) -> str:
        rc = self.proc.poll()
        state = "running" if rc is None else f"exit {rc}"
        return (f"--- {self.label} in {self.namespace} ({state}): {' '.join(self.argv)}\n"
                f"--- stdout:\n{self.stdout}--- stderr:\n{self.stderr}")

    def wait_for_output(self, text: str, timeout_s: float) -> None:
        """Until `text` appears on stdout (raises with the output if it exits or the time runs out)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.stdout:
                return
            if self.proc.poll() is not None:
                self._join()
                raise AssertionError(f"{self.label} exited before printing {text!r}\n{self.describe()}")
            time.sleep(0.05)
        raise AssertionError(f"{self.label} did not print {text!r} within {timeout_s:g} s\n{self.describe()}")

    def wait(self, timeout_s: float) -> int:
        """Its exit status; stopped (and AssertionError) if it runs longer than `timeout_s`."""
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError(f"{self.label} still running after {timeout_s:g} s\n{self.describe()}") from None
        self._join()
        return rc

    def stop(self, timeout_s: float = 15.0) -> int:
        """SIGTERM (the emulator exits cleanly on it), SIGKILL to its process group if that is ignored."""
        if self.proc.poll() is None:
            self.proc.terminate()  # `ip netns exec` execs the command: this is the command itself
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)  # its own session: only what it started
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout=timeout_s)
        self._join()
        return self.proc.returncode

    def _join(self) -> None:
        for reader in self._readers:
            reader.join(timeout=5.0)


@dataclass(frozen=True)
class Host:
    namespace: str
    ifname: str  # its veth end
    ip: str


# Asks one question over MAVLink and prints the answer as JSON: did an autopilot HEARTBEAT arrive
# within the time, and from which address. Plain sockets (the address is the kernel's, from
# recvfrom / getpeername), pymavlink to pack and parse. "udpin:H:P" binds and only listens (the
# vehicle must send first); "udpout:H:P" and "tcp:H:P" send GCS heartbeats until it answers.
_PROBE = r"""
import json, os, socket, sys, time
os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink
url, timeout_s = sys.argv[1], float(sys.argv[2])
kind, host, port = url.split(":")
address = (host, int(port))
mav = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
mav.robust_parsing = True
beat = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
answer = {"heartbeat": False}
deadline = time.monotonic() + timeout_s
sock = None
try:
    if kind == "tcp":
        sock = socket.create_connection(address, timeout=max(0.1, timeout_s))
    else:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if kind == "udpin":
            sock.bind(address)
    next_beat = 0.0
    while time.monotonic() < deadline and not answer["heartbeat"]:
        if kind != "udpin" and time.monotonic() >= next_beat:
            next_beat = time.monotonic() + 0.5
            try:
                if kind == "tcp":
                    sock.sendall(beat)
                else:
                    sock.sendto(beat, address)
            except OSError:
                pass  # ICMP port unreachable from an earlier datagram: nobody there (yet)
        sock.settimeout(max(0.01, min(0.25, deadline - time.monotonic())))
        try:
            if kind == "tcp":
                data, source = sock.recv(65536), sock.getpeername()
                if not data:
                    break
            else:
                data, source = sock.recvfrom(65536)
        except (socket.timeout, ConnectionRefusedError):
            continue
        for msg in mav.parse_buffer(data) or ():
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                answer = {"heartbeat": True, "sysid": msg.get_srcSystem(), "address": list(source)}
                break
except OSError as exc:
    answer["error"] = str(exc)
finally:
    if sock is not None:
        sock.close()
print(json.dumps(answer))
"""


@dataclass(eq=False)
class TwoHosts:
    a: Host
    b: Host
    prefixlen: int = 30
    processes: list[NetnsProcess] = field(default_factory=list)
    closed: bool = False

    @classmethod
    def create(cls) -> "TwoHosts":
        """Namespaces A and B, a veth pair A<->B with a /30, loopback and veth up in both."""
        n = next(_counter)
        names = [f"{name_prefix()}{side}{n}" for side in "ab"]
        for name in names:
            if len(name) > IFNAMSIZ:
                raise RuntimeError(f"namespace/interface name {name!r} is longer than {IFNAMSIZ} characters")
        # a /30 in 10.0.0.0/8 from (pid, counter): 2**22 of them
        index = (os.getpid() * 64 + n) % (1 << 22)
        network = ipaddress.ip_network((int(ipaddress.ip_address("10.0.0.0")) + 4 * index, 30))
        first, second = (str(address) for address in network.hosts())
        hosts = cls(Host(names[0], names[0], first), Host(names[1], names[1], second))
        try:
            for host in (hosts.a, hosts.b):
                _remove_stale(host.namespace)
                _ip("netns", "add", host.namespace)
            # made inside A with its peer straight in B: the root namespace never sees either end
            _ip("-n", hosts.a.namespace, "link", "add", hosts.a.ifname, "type", "veth",
                "peer", "name", hosts.b.ifname, "netns", hosts.b.namespace)
            for host in (hosts.a, hosts.b):
                _ip("-n", host.namespace, "addr", "add", f"{host.ip}/{hosts.prefixlen}", "dev", host.ifname)
                _ip("-n", host.namespace, "link", "set", "lo", "up")
                _ip("-n", host.namespace, "link", "set", host.ifname, "up")
        except BaseException:
            try:
                hosts.close()
            except Exception as exc:  # noqa: BLE001 - the set-up error is the one to report
                print(f"netns: while undoing a failed set-up: {exc}", file=sys.stderr)
            raise
        _open.append(hosts)
        return hosts

    def __enter__(self) -> "TwoHosts":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self, host: Host, argv: list[str], label: str | None = None) -> NetnsProcess:
        """Start `argv` inside `host`; stopped by `close()` at the latest."""
        process = NetnsProcess(label or os.path.basename(argv[0]), host.namespace, argv)
        self.processes.append(process)
        return process

    def run(self, host: Host, argv: list[str], timeout_s: float, label: str | None = None) -> NetnsProcess:
        """Run `argv` inside `host` to the end (stopped, AssertionError, after `timeout_s`)."""
        process = self.start(host, argv, label)
        process.wait(timeout_s)
        return process

    def probe_heartbeat(self, host: Host, url: str, timeout_s: float) -> dict:
        """From `host`, open `url` (udpin:H:P, udpout:H:P or tcp:H:P) and wait up to `timeout_s` for
        an autopilot HEARTBEAT: {"heartbeat": bool, "sysid": int, "address": [ip, port]}."""
        process = self.run(host, [sys.executable, "-c", _PROBE, url, str(timeout_s)], timeout_s + 30.0,
                           label=f"probe {url}")
        lines = process.stdout.strip().splitlines()
        if process.proc.returncode != 0 or not lines:
            raise AssertionError(f"the MAVLink probe failed\n{process.describe()}")
        return json.loads(lines[-1])

    def veth_packets(self, host: Host) -> dict[str, int]:
        """{"rx": n, "tx": n} packets counted on `host`'s veth end so far."""
        counts = {}
        for direction in ("rx", "tx"):
            path = f"/sys/class/net/{host.ifname}/statistics/{direction}_packets"
            result = _ip("netns", "exec", host.namespace, "cat", path)  # the namespace's own sysfs
            counts[direction] = int(result.stdout.strip())
        return counts

    def outputs(self) -> str:
        """Everything every started process printed (for failure messages)."""
        return "\n".join(process.describe() for process in self.processes)

    def close(self) -> None:
        """Stop the processes, empty and delete both namespaces (the veth pair goes with them), check."""
        if self.closed:
            return
        self.closed = True
        if self in _open:
            _open.remove(self)
        problems = []
        for process in self.processes:
            try:
                process.stop()
            except (OSError, subprocess.TimeoutExpired) as exc:
                problems.append(f"could not stop {process.label}: {exc}")
        for host in (self.a, self.b):
            # anything still inside is ours (the names are unique to this run): kill it by pid
            pids = _ip("netns", "pids", host.namespace, check=False).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            if pids:
                problems.append(f"processes {pids} were still running in {host.namespace}")
        for host in (self.a, self.b):
            _ip("netns", "del", host.namespace, check=False)
        deadline = time.monotonic() + 10.0
        while True:
            present = set(list_namespaces())
            left = [host.namespace for host in (self.a, self.b) if host.namespace in present]
            # the veth ends never were in the root namespace; check they are not there now either
            left += [host.ifname for host in (self.a, self.b)
                     if _ip("link", "show", "dev", host.ifname, check=False).returncode == 0]
            if not left or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        if left:
            problems.append(f"left behind after teardown: {left}")
        if problems:
            raise RuntimeError("; ".join(problems))


@atexit.register
def _close_forgotten() -> None:
    for hosts in list(_open):
        try:
            hosts.close()
        except Exception as exc:  # noqa: BLE001 - at exit: report, go on with the next
            print(f"netns: {exc}", file=sys.stderr)
