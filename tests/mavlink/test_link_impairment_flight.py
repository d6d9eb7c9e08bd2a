"""A bad radio changes what the ground station sees, never the flight: same seed, same trajectory."""

from __future__ import annotations

import socket

from firmware_sim.mavlink.impairment import ImpairmentSpec, LinkImpairment
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint


TRACE_RATE_HZ = 50
BAD = ImpairmentSpec(loss=0.3, delay_ms=20, jitter_ms=10, dup=0.1, reorder=0.1)


def _fly(impairment: LinkImpairment | None, gcs_port: int, seed: int = 5):
    link = LinkConfig(default_links=False, gcs=(("127.0.0.1", gcs_port),),
                      **({} if impairment is None else {"impairment": impairment}))
    trace = []
    with Sitl(SitlConfig(timing="lockstep", seed=seed, link=link)) as sitl:
        sitl.add_task(Task("trace", lambda now: trace.append(tuple(sitl.plant.state)), TRACE_RATE_HZ, 500, 90))
        sitl.run_for(2.0)
        sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, (0.3, 0.0, -1.0))
        sitl.firmware.arm(sitl.now_us())
        sitl.run_for(3.0)
        counts = sitl.summary()["link_impairment"]
        final = (tuple(sitl.plant.state), sitl.firmware.bus.latest("vehicle_state"))
    return trace, final, counts


def test_the_flight_is_bit_identical_with_zero_or_heavy_impairment():
    # GIVEN a ground station socket the vehicle sends its telemetry to (send first)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        port = gcs.getsockname()[1]
        # WHEN the same seeded flight runs unimpaired, with an impairment of zeros, and through a bad radio
        plain = _fly(None, port)
        zeros = _fly(LinkImpairment(ImpairmentSpec(), ImpairmentSpec()), port)
        bad = _fly(LinkImpairment(BAD, BAD), port)
    # THEN the truth is the same, sample for sample, to the last bit, and the estimate at the end too
    assert len(plain[0]) == TRACE_RATE_HZ * 5
    assert plain[0] == zeros[0] == bad[0]
    assert plain[1] == zeros[1] == bad[1]
    # AND the zeros impaired nothing, while the bad radio really did drop, delay, duplicate, reorder
    assert plain[2] == zeros[2] == {}
    down = bad[2]["gcs1"]["down"]
    assert down["dropped"] > 0 and down["delayed"] > 0 and down["duplicated"] > 0 and down["reordered"] > 0
