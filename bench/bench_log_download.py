"""Onboard log download speed at 1x over UDP loopback: LOG_REQUEST_DATA / LOG_DATA and MAVLink FTP.

    python bench/bench_log_download.py [--mb 10] [--runs 2] [--profile px4]

One `slidequad-sitl` (paced at 1x, the default timing, `--listen` on a free loopback port, its log
dir in a temporary directory holding one run directory with a log of `--mb` megabytes of random
bytes, named as the profile names its logs), and one pymavlink ground station in this process:

- LOG_DATA: gcs_scripts.log_client, as `slidequad-gcs logs download` uses it (the whole log asked
  for at once, lost gaps asked for again);
- FTP: OpenFileRO of `@MAV_LOG/<run>/<log>` and BurstReadFile from where each burst ended, as
  pymavlink's, MAVSDK's and QGC's FTP clients do, gaps read with ReadFile.

Each copy is checked against the file byte for byte. Prints per method the MB/s of each run (MB =
10^6 bytes of log, from the request to the last byte) and the wire's share on top (MAVLink framing),
and /proc/loadavg. Figures depend on the machine: the vehicle streams at most 200 LOG_DATA (18 kB)
per 4 ms transmit tick (within 2 ms of it) and answers a burst of at most 256 FTP packets (61 kB)
per request; pymavlink packs about twice as fast with its `fastcrc` accelerator installed.
"""

from __future__ import annotations

import argparse
import os
import random
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from gcs_scripts import log_client  # noqa: E402
from gcs_scripts.mission_client import connect  # noqa: E402

mavlink = mavutil.mavlink
HEADER = struct.Struct("<HBBBBBBI")
OP_OPEN_FILE_RO, OP_READ_FILE, OP_TERMINATE, OP_BURST, OP_ACK, OP_NAK = 4, 5, 1, 15, 128, 129
DATA_MAX = 239
LOG_DATA_WIRE, FTP_WIRE = 12 + 97 + 2, 12 + 251  # MAVLink 2 packet sizes: header, payload, CRC
QUIET_S = 0.3


def free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def ftp_request(master, seq, opcode, session=0, data=b"", size=None, offset=0):
    header = HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset)
    master.mav.file_transfer_protocol_send(0, master.target_system, master.target_component,
                                           list((header + data).ljust(251, b"\0")))


def ftp_replies(master, timeout_s: float):
    while (msg := master.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=timeout_s)) is not None:
        payload = bytes(msg.payload)
        seq, session, opcode, size, req, complete, _, offset = HEADER.unpack_from(payload)
        yield opcode, req, complete, offset, payload[12:12 + size], session


def ftp_download(master, path: str) -> bytes:
    """The file, by bursts from where each ended and ReadFile for what a burst lost."""
    ftp_request(master, 1, OP_OPEN_FILE_RO, data=path.encode())
    for opcode, req, _, _, data, session in ftp_replies(master, 2.0):
        if req == OP_OPEN_FILE_RO:
            if opcode != OP_ACK:
                raise RuntimeError(f"open {path}: NAK {data!r}")
            size = struct.unpack("<I", data)[0]
            break
    else:
        raise RuntimeError(f"open {path}: no answer")
    content, have = bytearray(size), bytearray(-(-size // DATA_MAX))
    offset, seq = 0, 2
    while offset < size:
        ftp_request(master, seq, OP_BURST, session, size=DATA_MAX, offset=offset)
        seq += 1
        for opcode, req, complete, at, data, _ in ftp_replies(master, QUIET_S):
            if opcode == OP_ACK and req == OP_BURST and at % DATA_MAX == 0:
                content[at:at + len(data)] = data
                have[at // DATA_MAX] = 1
            if complete or opcode == OP_NAK:
                break
        offset = next((n * DATA_MAX for n in range(len(have)) if not have[n]), size)
        if offset < size and have[offset // DATA_MAX + 1:].count(1):  # a hole behind received data: read it
            ftp_request(master, seq, OP_READ_FILE, session, size=DATA_MAX, offset=offset)
            seq += 1
            for opcode, req, _, at, data, _ in ftp_replies(master, QUIET_S):
                if opcode == OP_ACK and req == OP_READ_FILE and at == offset:
                    content[at:at + len(data)] = data
                    have[at // DATA_MAX] = 1
                    break
            offset = next((n * DATA_MAX for n in range(len(have)) if not have[n]), size)
    ftp_request(master, seq, OP_TERMINATE, session)
    return bytes(content)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mb", type=float, default=10.0, help="log size [10^6 bytes]")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--profile", choices=("px4", "ardupilot"), default="px4")
    args = parser.parse_args()
    rng = random.Random(1)
    content = rng.randbytes(int(args.mb * 1e6))
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "logs" / "2026-01-01_10-00-00"
        run_dir.mkdir(parents=True)
        name = "10_00_00.ulg" if args.profile == "px4" else "00000001.BIN"
        (run_dir / name).write_bytes(content)
        port = free_port()
        vehicle = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--state-dir", f"{tmp}/state",
                                    "--log-dir", f"{tmp}/logs", "--no-default-links", "--listen",
                                    f"127.0.0.1:{port}", "--profile", args.profile, "--status-interval", "0"],
                                   cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        master = None
        try:
            master = connect(f"udpout:127.0.0.1:{port}", timeout_s=60.0)
            print(f"log of {len(content) / 1e6:.1f} MB, profile {args.profile}, 1x, UDP loopback;"
                  f" loadavg {open('/proc/loadavg').read().split()[:3]}")
            (entry,) = log_client.list_logs(master)
            for method in ("LOG_DATA", "FTP"):
                rates = []
                for _ in range(args.runs):
                    started = time.monotonic()
                    if method == "LOG_DATA":
                        data = log_client.download_log(master, entry)
                    else:
                        data = ftp_download(master, f"@MAV_LOG/{run_dir.name}/{name}")
                    seconds = time.monotonic() - started
                    if data != content:
                        raise RuntimeError(f"{method}: the copy differs from the log")
                    rates.append(len(content) / 1e6 / seconds)
                wire = LOG_DATA_WIRE / 90 if method == "LOG_DATA" else FTP_WIRE / DATA_MAX
                print(f"  {method:8s} " + "  ".join(f"{r:5.2f}" for r in rates) + " MB/s"
                      f"  (x{wire:.2f} on the wire)")
            print(f"loadavg after {open('/proc/loadavg').read().split()[:3]}")
        finally:
            if master is not None:
                master.close()
            vehicle.terminate()
            vehicle.wait(timeout=15)
    return 0


if __name__ == "__main__":
    sys.exit(main())
