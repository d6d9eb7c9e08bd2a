"""Drive `slidequad-gcs` as a user does: a process per command, against vehicles on loopback ports."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from conftest import E2E_SPEEDUP, free_port

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
SCENARIOS = EXAMPLES / "scenarios"


def gcs(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run one `slidequad-gcs` command to completion."""
    return subprocess.run([sys.executable, "-m", "gcs_scripts.cli", *args], capture_output=True, text=True,
                          timeout=timeout_s)


@dataclass
class Vehicle:
    instance: int
    port: int
    process: object

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"


def start_vehicles(sitl_process, count: int, extra: tuple[str, ...] = ()) -> list[Vehicle]:
    """`count` emulators on distinct instances (system ids) and loopback ports, waiting for a GCS."""
    vehicles = []
    for instance in range(count):
        port = free_port()
        process = sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--instance", str(instance),
                                "--listen", f"127.0.0.1:{port}", "--seed", str(instance + 1), *extra])
        vehicles.append(Vehicle(instance, port, process))
    return vehicles


def run_scenarios_in_parallel(vehicles: list[Vehicle], scenarios: list[str], out_dir: Path,
                              timeout_s: float = 240.0) -> list[tuple[int, dict, str]]:
    """`slidequad-gcs test` of each scenario on its own vehicle, all at once; (status, report, output)."""
    runs = []
    for vehicle, name in zip(vehicles, scenarios, strict=True):
        result_dir = out_dir / name
        command = [sys.executable, "-m", "gcs_scripts.cli", "--connect", vehicle.url, "test",
                   str(SCENARIOS / f"{name}.toml"), "--out", str(result_dir), "--no-progress"]
        runs.append((subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
                     result_dir))
    results = []
    for process, result_dir in runs:
        try:
            output, _ = process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
        report_file = result_dir / "report.json"
        report = json.loads(report_file.read_text()) if report_file.exists() else {}
        results.append((process.returncode, report, output))
    return results
