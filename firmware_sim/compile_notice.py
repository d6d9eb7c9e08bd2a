"""Telling the user why the first start after an install is slow.

The flight kernels (plant, estimator, cascade) are compiled by numba the first time they are loaded
after an install or an upgrade, some seconds on a small machine, and loaded from numba's cache in
about a second afterwards. All of it happens while the vehicle is being built, before simulated
time starts: never inside the running loop. `firmware_sim.kernels.warm_up_all` knows when it
compiles and what; this says so, before it starts and when it is over.
"""

from __future__ import annotations

import sys


class CompileNotice:
    def __init__(self, out=None):
        self.out = out or sys.stderr

    def compiling(self, units: dict[str, tuple[str, ...]], processes: int) -> None:
        """`units`: module -> the entry points of it to compile."""
        count = sum(len(entries) for entries in units.values())
        listed = "; ".join(f"{module}: {', '.join(entries)}" for module, entries in units.items())
        print(f"slidequad-sitl: compiling {count} flight kernels for this machine in {processes} "
              f"process{'es' if processes > 1 else ''} (only the first start after an install or upgrade; later "
              f"starts load them from numba's cache): {listed} ...", file=self.out, flush=True)

    def compiled(self, seconds: float) -> None:
        print(f"slidequad-sitl: flight kernels ready after {seconds:.1f} s", file=self.out, flush=True)
