"""What a test asks of its vehicle (profile, parameters, home, seed, timing, count, where state goes),
and the `slidequad-sitl` command line that gives it.

The timing is one choice among the modes the vehicle has: paced lockstep at `speedup` times the wall
clock (the default, 1x like PX4 SITL), `lockstep` flat out, or `stepped`: simulated time moves only
when the test says so on the vehicle's control channel (docs/timing.md; `Vehicle.control_port`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

DEFAULT_START_TIMEOUT_S = 180.0  # wall seconds to the banner: a first start after an install compiles the kernels
DEFAULT_READY_TIMEOUT_S = 60.0   # wall seconds from the banner to ready (home and the estimate take a few)
PROFILES = ("ardupilot", "generic", "px4")  # slidequad-sitl --profile (tests/testing checks them against the vehicle's)


class OptionsError(ValueError):
    """The options cannot describe a vehicle; the message says which one and why."""


@dataclass(frozen=True)
class VehicleOptions:
    profile: str = "px4"
    count: int = 1                          # more than 1: a swarm, system ids 1..count under one supervisor
    speedup: float | None = None            # simulated seconds per wall second (None: the vehicle's 1x)
    lockstep: bool = False                  # flat out, no pacing (deterministic; no speed-up then)
    stepped: bool = False                   # time moves only when told (--stepped, a free control port)
    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)  # NAME -> value at boot (--param)
    home: tuple[float, float, float] | None = None  # lat_deg, lon_deg, alt_m (None: PX4 SITL's Zurich)
    spacing_m: float | None = None          # swarm: metres east between vehicles (None: the vehicle's 3)
    state_dir: Path | None = None           # parameters, missions and logs; None: a new temporary directory
    log_dir: Path | None = None             # None: <state_dir>/logs
    logs: bool = True                       # False: --no-log (no tlog, truth.csv, onboard log)
    extra_args: tuple[str, ...] = ()        # anything else of slidequad-sitl's, passed as it is

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise OptionsError(f"profile {self.profile!r}: one of {', '.join(PROFILES)}")
        if not isinstance(self.count, int) or self.count < 1:
            raise OptionsError(f"count {self.count!r}: 1 or more vehicles")
        if self.speedup is not None and not (math.isfinite(self.speedup) and self.speedup > 0):
            raise OptionsError(f"speedup {self.speedup!r}: a positive number")
        if self.lockstep and self.speedup is not None:
            raise OptionsError("lockstep runs flat out: it takes no speedup")
        if self.stepped and (self.lockstep or self.speedup is not None or self.count != 1):
            raise OptionsError("stepped runs only when told: one vehicle, no speedup, no lockstep")
        if self.home is not None and len(self.home) != 3:
            raise OptionsError(f"home {self.home!r}: (lat_deg, lon_deg, alt_m)")
        for name, value in self.params.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise OptionsError(f"parameter {name}: {value!r} is not a finite number")

    def with_(self, **changes) -> VehicleOptions:
        return replace(self, **changes)

    def timing_args(self) -> list[str]:
        if self.stepped:
            return ["--stepped"]
        if self.lockstep:
            return ["--lockstep"]
        return [] if self.speedup is None else ["--speedup", repr(float(self.speedup))]

    def argv(self, state_dir: Path) -> list[str]:
        """The vehicle's own options (the links are added by `links.ClientLinks`)."""
        argv = ["--profile", self.profile, "--seed", str(self.seed), "--state-dir", str(state_dir),
                "--status-interval", "0", *self.timing_args()]
        if self.count > 1:
            argv += ["--count", str(self.count)]
            if self.spacing_m is not None:
                argv += ["--spacing", repr(float(self.spacing_m))]
        for name, value in self.params.items():
            argv += ["--param", f"{name}={value!r}"]
        if self.home is not None:
            argv.append("--home=" + ",".join(repr(float(v)) for v in self.home))
        if not self.logs:
            argv.append("--no-log")
        elif self.log_dir is not None:
            argv += ["--log-dir", str(self.log_dir)]
        return argv + list(self.extra_args)
