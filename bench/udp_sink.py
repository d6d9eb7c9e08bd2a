"""A UDP socket on loopback that reads and drops whatever is sent to it, so a vehicle's telemetry
is built, packed and sent (not refused by ICMP) without a GCS; shared by the benchmarks."""

from __future__ import annotations

import contextlib
import socket
import threading


@contextlib.contextmanager
def telemetry_sink():
    """Yields the sink's (host, port); the socket and its reader thread are closed on exit."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.2)
    stop = threading.Event()

    def drain():
        while not stop.is_set():
            try:
                sink.recv(65535)
            except socket.timeout:
                pass
    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        yield sink.getsockname()
    finally:
        stop.set()
        reader.join(timeout=2.0)
        sink.close()
