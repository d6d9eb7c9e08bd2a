"""What a vehicle does before its first HEARTBEAT, in order.

PX4 starts its MAVLink module after the flight stack (sensors, estimator, controllers, commander):
its first heartbeat already speaks for a running commander. So here: the compiled kernels are
loaded (compiled first after an install) before the vehicle's clock starts, and the first
HEARTBEAT leaves in a frame of the task table in which the flight code has already run.
"""

from __future__ import annotations

import socket

from firmware_sim import kernels, sitl_cli
from firmware_sim.mavlink.link import Link
from firmware_sim.sitl import Sitl


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _compiled_kernels_loaded() -> bool:
    if not kernels.numba_available():
        return True  # the reference backends: nothing to load
    from firmware_sim.sim import plant_kernel
    from slidequad_fc import estimator_kernel
    return estimator_kernel._warm and plant_kernel._warm


def test_the_first_heartbeat_follows_the_kernels_the_clock_and_the_flight_code(monkeypatch, tmp_path):
    events: list[tuple] = []
    started: list[Sitl] = []
    warm_up_all, start = kernels.warm_up_all, Sitl.start

    def warm_up_and_note(*args, **kwargs):
        warm_up_all(*args, **kwargs)
        events.append(("kernels ready", _compiled_kernels_loaded()))

    def start_and_note(self):
        if self.scheduler is None:
            events.append(("clock starts", self.firmware.estimator.backend, self.plant.backend))
            started.append(self)
        start(self)

    def note_heartbeats(messages):
        if any(m.get_type() == "HEARTBEAT" for m in messages) and not any(e[0] == "heartbeat" for e in events):
            if not started:
                events.append(("heartbeat", "before the clock"))
                return
            stats, bus = started[0].scheduler.stats, started[0].firmware.bus
            events.append(("heartbeat", stats["estimator"].runs > 0, stats["commander"].runs > 0,
                           stats["position_control"].runs > 0, bus.latest("vehicle_status") is not None))

    send, send_batch = Link.send, Link.send_batch
    monkeypatch.setattr(kernels, "warm_up_all", warm_up_and_note)
    monkeypatch.setattr(Sitl, "start", start_and_note)
    monkeypatch.setattr(Link, "send", lambda self, message, target=None: (note_heartbeats([message]),
                                                                           send(self, message, target))[1])
    monkeypatch.setattr(Link, "send_batch", lambda self, endpoint, messages: (note_heartbeats(messages),
                                                                              send_batch(self, endpoint, messages))[1])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        assert sitl_cli.main(["--lockstep", "--duration", "0.1", "--no-default-links", "--gcs",
                              "127.0.0.1:%d" % gcs.getsockname()[1], "--no-log", "--wipe", "--state-dir", str(tmp_path),
                              "--status-interval", "0"]) == 0
    compiled = "numba" if kernels.numba_available() else "python"
    first = {}
    for event in events:
        first.setdefault(event[0], event)
    assert list(first) == ["kernels ready", "clock starts", "heartbeat"]
    assert first["kernels ready"] == ("kernels ready", True)
    assert first["clock starts"] == ("clock starts", compiled, compiled)  # the clock starts on the compiled kernels
    # in the heartbeat's frame the estimator, the controllers and the commander had run already
    assert first["heartbeat"] == ("heartbeat", True, True, True, True)
