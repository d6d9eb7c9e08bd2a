"""A vehicle (or a swarm) for a test: started on free loopback ports, ready, stopped, its logs kept.

    with Vehicle(VehicleOptions(profile="ardupilot", speedup=4)) as vehicle:
        master = mavutil.mavlink_connection(vehicle.pymavlink_url)

    async with Vehicle() as vehicle:          # MAVSDK: the waits run off the event loop
        await mavsdk.add_any_connection(vehicle.mavsdk_url)

Entering starts `slidequad-sitl` and waits until every vehicle is ready (`readiness`); leaving
stops it (SIGTERM, then SIGKILL) and keeps its state dir and logs (`logs_of`, `describe`).
"""

from __future__ import annotations

import asyncio
import re
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path

from slidequad_testing import registry
from slidequad_testing.links import ClientLinks, LinkRequest
from slidequad_testing.logs import VehicleLogs, logs_from_banner
from slidequad_testing.options import DEFAULT_READY_TIMEOUT_S, DEFAULT_START_TIMEOUT_S, VehicleOptions
from slidequad_testing.ports import PortInUseError, is_free
from slidequad_testing.process import VehicleProcess, VehicleProcessError
from slidequad_testing.readiness import wait_ready
from slidequad_testing.watch import StatusText, VehicleWatch

ADDRESS_IN_USE = re.compile(r"Address already in use")
CONTROL_LINE = re.compile(r"control channel tcp 127\.0\.0\.1:(\d+)")


@dataclass(frozen=True)
class Member:
    """One vehicle of the run: its system id, its logs, and the URLs of a client that talks first to it."""

    system_id: int
    logs: VehicleLogs
    listen_port: int | None
    pymavlink_out_url: str | None
    mavsdk_out_url: str | None


class Vehicle:
    """`slidequad-sitl` for a test; `options.count` > 1 makes it a swarm under one supervisor."""

    def __init__(self, options: VehicleOptions | None = None, links: LinkRequest | None = None,
                 ready_timeout_s: float = DEFAULT_READY_TIMEOUT_S, until: str | None = None,
                 start_timeout_s: float = DEFAULT_START_TIMEOUT_S):
        self.options = options or VehicleOptions()
        self._request = links or LinkRequest()
        # a stepped vehicle gets no further than started until its test moves its time
        self.until = until or ("started" if self.options.stepped else "armable")
        self.ready_timeout_s, self.start_timeout_s = ready_timeout_s, start_timeout_s
        self.process: VehicleProcess | None = None
        self.links: ClientLinks | None = None
        self.state_dir: Path | None = None
        self.members: list[Member] = []
        self._watch: VehicleWatch | None = None
        self._serial: int | None = None

    # ------------------------------------------------------------------ life
    def start(self, wait: bool = True) -> Vehicle:
        """Start it; with `wait`, return once every vehicle is ready (see `wait_ready`)."""
        self._launch()
        if wait:
            self._until_ready()
        return self

    def _launch(self) -> None:
        if self.process is not None:
            raise RuntimeError(f"{self} has been started already")
        options = self.options
        self.state_dir = Path(options.state_dir) if options.state_dir else Path(tempfile.mkdtemp(prefix="slidequad-"))
        self._watch = VehicleWatch()
        try:
            self.links = ClientLinks.resolve(self._request, self._watch.port, options.count)
            self._watch.start()
            self.process = VehicleProcess(options.argv(self.state_dir) + self.links.argv())
        except BaseException:
            self._watch.close()
            raise
        self._serial = registry.add(self)

    def _until_ready(self) -> None:
        try:
            self._find_members()
            self.wait_ready()
        except BaseException:
            self.stop(check=False)
            raise

    def _find_members(self) -> None:
        count, stepped = self.options.count, self.options.stepped

        def banner(out: str):
            return logs_from_banner(out, count) if not stepped or CONTROL_LINE.search(out) else None
        try:
            found = self.process.wait_for(banner, self.start_timeout_s,
                                          f"banner of {count} vehicle{'s' if count > 1 else ''}")
        except VehicleProcessError as exc:
            if ADDRESS_IN_USE.search(self.process.output):
                taken = [(port, kind, role) for port, kind, role in self._bound_ports() if not is_free(port, kind)]
                if taken:
                    raise PortInUseError(*taken[0]) from exc
            raise
        base = min(found)
        self.members = [Member(sid, logs, self.links.listen_port_of(sid - base), self.links.pymavlink_out_url(sid - base),
                               self.links.mavsdk_out_url(sid - base)) for sid, logs in sorted(found.items())]

    def _bound_ports(self) -> list[tuple[int, int, str]]:
        """(port, socket kind, role) of every port the vehicle binds: the kit's listen ports, and the
        --listen and --tcp ports of `extra_args` (each shifted +k for vehicle k of a swarm)."""
        count, ports = self.options.count, []
        if self.links.listen_port is not None:
            ports += [(self.links.listen_port + k, socket.SOCK_DGRAM, f"vehicle {k + 1}'s listen port")
                      for k in range(count)]
        args = list(self.options.extra_args)
        for i, arg in enumerate(args):
            flag, _, value = arg.partition("=")
            if flag not in ("--listen", "--tcp") or not (value or i + 1 < len(args)):
                continue
            try:
                port = int((value or args[i + 1]).rpartition(":")[2])
            except ValueError:  # the vehicle refuses it itself, in words of its own
                continue
            kind = socket.SOCK_DGRAM if flag == "--listen" else socket.SOCK_STREAM
            ports += [(port + k, kind, f"{flag} {port} of vehicle {k + 1}") for k in range(count)]
        return ports

    def wait_ready(self, timeout_s: float | None = None, until: str | None = None) -> None:
        """Until every vehicle is heard, has a home and is armable (or the stage `until`);
        raises readiness.VehicleNotReady naming what is missing, with STATUSTEXTs and output."""
        if not self.members:
            self._find_members()
        wait_ready(self.system_ids, self._watch.system, lambda: self.process.running, self._watch.status_texts,
                   self.process.tail, self.ready_timeout_s if timeout_s is None else timeout_s,
                   until or self.until, where=f" [{self}; state in {self.state_dir}]")

    def stop(self, check: bool = True) -> str:
        """Stop the process (SIGTERM, then SIGKILL) and the watch; returns the vehicle's output.
        With `check`, raises if it had to be killed. Stopping twice is harmless."""
        if self._serial is not None:
            registry.remove(self._serial)
        output = ""
        try:
            if self.process is not None:
                try:
                    output = self.process.stop()
                except VehicleProcessError:
                    if check:
                        raise
                    output = self.process.output
        finally:
            if self._watch is not None:
                self._watch.close()
        return output

    def __enter__(self) -> Vehicle:
        return self if self.process is not None else self.start()  # start_vehicle(...) is started already

    def __exit__(self, *exc) -> None:
        self.stop(check=exc[0] is None)

    async def __aenter__(self) -> Vehicle:
        if self.process is not None:
            return self
        self._launch()  # on the loop's thread: it outlives the vehicle (see process.py)
        await asyncio.get_running_loop().run_in_executor(None, self._until_ready)
        return self

    async def __aexit__(self, *exc) -> None:
        await asyncio.get_running_loop().run_in_executor(None, lambda: self.stop(check=exc[0] is None))

    # ------------------------------------------------------------------ what clients need
    @property
    def system_ids(self) -> list[int]:
        return [m.system_id for m in self.members]

    @property
    def pymavlink_url(self) -> str | None:
        return self.links.pymavlink_url

    @property
    def mavsdk_url(self) -> str | None:
        return self.links.mavsdk_url

    @property
    def qgc_port(self) -> int | None:
        return self.links.qgc_port

    @property
    def control_port(self) -> int | None:
        """A stepped vehicle's control channel (loopback TCP), once it has said where; else None."""
        found = CONTROL_LINE.search(self.output)
        return int(found.group(1)) if found else None

    def stepper(self, reply_timeout_s: float = 600.0):
        """A client of a stepped vehicle's control channel (`gcs_scripts.step_client.StepClient`:
        run_for, run_until, pause, time, state); close it, or use it as a context manager."""
        from gcs_scripts.step_client import StepClient  # only stepped tests need it
        if self.control_port is None:
            raise RuntimeError(f"{self} is not stepped, or has not said where its control channel is")
        return StepClient(("127.0.0.1", self.control_port), reply_timeout_s=reply_timeout_s)

    @property
    def logs(self) -> VehicleLogs:
        """The first vehicle's logs (`members[k].logs` for a swarm's others)."""
        return self.members[0].logs

    # ------------------------------------------------------------------ what went on
    @property
    def running(self) -> bool:
        return self.process is not None and self.process.running

    @property
    def output(self) -> str:
        return self.process.output if self.process else ""

    def status_texts(self, system_id: int | None = None) -> list[StatusText]:
        return self._watch.status_texts(system_id) if self._watch else []

    def time_boot_ms(self, system_id: int | None = None) -> int | None:
        """The vehicle's simulated time since boot, from its last SYSTEM_TIME (None: none heard yet)."""
        sid = system_id if system_id is not None else (self.system_ids[0] if self.members else 1)
        return self._watch.system(sid).time_boot_ms if self._watch else None

    def describe(self, texts: int = 20, tail_lines: int = 30) -> str:
        """Where its logs are, its last STATUSTEXTs and the tail of its output (for a failure report)."""
        where = "\n".join(m.logs.describe() for m in self.members) or f"state in {self.state_dir} (no banner yet)"
        shown = "\n".join(f"  {t}" for t in self.status_texts()[-texts:]) or "  (none heard)"
        tail = self.process.tail(tail_lines) if self.process else ""
        return f"{self}\n{where}\n--- last STATUSTEXTs:\n{shown}\n--- output (tail):\n{tail}"

    def __repr__(self) -> str:
        pid = self.process.pid if self.process else "-"
        what = f"swarm of {self.options.count}" if self.options.count > 1 else "vehicle"
        return f"<slidequad {what}, {self.options.profile}, pid {pid}>"


def start_vehicle(ready_timeout_s: float = DEFAULT_READY_TIMEOUT_S, until: str | None = None,
                  links: LinkRequest | None = None, **options) -> Vehicle:
    """A vehicle started and ready: `start_vehicle(profile="ardupilot", speedup=4, params={...})`."""
    return Vehicle(VehicleOptions(**options), links, ready_timeout_s, until).start()


def start_swarm(count: int, ready_timeout_s: float = DEFAULT_READY_TIMEOUT_S, until: str | None = None,
                links: LinkRequest | None = None, **options) -> Vehicle:
    """`count` vehicles (system ids 1..count, 3 m apart eastwards) under one process, all ready."""
    return Vehicle(VehicleOptions(count=count, **options), links, ready_timeout_s, until).start()
