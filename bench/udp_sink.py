"""A UDP socket on loopback that reads and drops whatever is sent to it, so a vehicle's telemetry
is built, packed and sent (not refused by ICMP) without a GCS; shared by the benchmarks.

The sink drains in a process of its own: a reader thread in the benchmark's process would take
the GIL from the vehicle for every datagram and add its CPU to the vehicle's figures.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys

_DRAIN = """
import socket, sys
sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
sink.bind(("127.0.0.1", 0))
print(sink.getsockname()[1], flush=True)
while True:
    sink.recv(65535)
"""


@contextlib.contextmanager
def telemetry_sink():
    """Yields the sink's (host, port); its process is ended on exit."""
    proc = subprocess.Popen([sys.executable, "-c", _DRAIN], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        yield "127.0.0.1", port
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
