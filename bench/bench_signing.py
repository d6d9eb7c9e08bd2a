"""What MAVLink 2 signing costs the vehicle per packet: packing (the link's encoder) and parsing plus
the signing policy (a peer's parser and `Signing.admit`), unsigned versus signed.

    python bench/bench_signing.py [--packets 20000] [--repeats 7]

Prints the median microseconds per packet of each (and min, max over the repeats), the signed to
unsigned ratio, and the load average before and after. A vehicle at PX4's default rates sends a
few hundred packets a second on each link.

Measured on the shared 2-core machine (load average 4.8-4.9, 5 x 5000 packets): pack 24.0 -> 51.4 us
a packet (x2.14), parse and admit 56.1 -> 104.2 us (x1.86): signing adds about 27 us to each packet
sent, about 1.4 % of a core at 500 packets a second.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.link import Peer, _Encoder, _parser
from firmware_sim.mavlink.signing import Signing, SigningConfig, key_from_passphrase


class _Endpoint:
    name, signing = "bench", None


def _attitude(k: int):
    return mavlink.MAVLink_attitude_message(k, 0.01, -0.02, 1.5, 0.001, 0.002, 0.003)


def pack_us(signing: Signing | None, packets: int) -> float:
    encoder = _Encoder(1, 1)
    if signing is not None:
        encoder.sign_with(signing, 0)
    messages = [_attitude(k) for k in range(packets)]
    start = time.perf_counter_ns()
    for message in messages:
        encoder.pack(message, False)
    return (time.perf_counter_ns() - start) / packets / 1000


def parse_us(signing: Signing | None, packets: int) -> float:
    sender = mavlink.MAVLink(None, 255, 190)
    if signing is not None:
        sender.signing.secret_key, sender.signing.sign_outgoing = key_from_passphrase("bench"), True
        sender.signing.timestamp = signing.timestamp()
    data = b"".join(_attitude(k).pack(sender) for k in range(packets))
    endpoint = _Endpoint()
    endpoint.signing = signing
    peer = Peer(endpoint, ("127.0.0.1", 1), _parser(signing))
    start = time.perf_counter_ns()
    admitted = [m for m in peer.parser.parse_buffer(data) or () if signing is None or signing.admit(m, peer)]
    elapsed = time.perf_counter_ns() - start
    assert len(admitted) == packets, len(admitted)
    return elapsed / packets / 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--packets", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    results: dict[str, list[float]] = {}
    for _ in range(args.repeats):  # alternating, so a change of load hits both alike
        for name, measure in (("pack", pack_us), ("parse+admit", parse_us)):
            for signed in (False, True):
                signing = Signing(SigningConfig(key_from_passphrase("bench"))) if signed else None
                results.setdefault(f"{name} {'signed' if signed else 'unsigned'}", []).append(
                    measure(signing, args.packets))
    for name, values in results.items():
        print(f"{name:22s} median {statistics.median(values):6.2f} us/packet  (min {min(values):.2f}, "
              f"max {max(values):.2f}, {args.repeats} x {args.packets})")
    for name in ("pack", "parse+admit"):
        ratio = statistics.median(results[f"{name} signed"]) / statistics.median(results[f"{name} unsigned"])
        print(f"{name}: signed / unsigned = {ratio:.2f}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
