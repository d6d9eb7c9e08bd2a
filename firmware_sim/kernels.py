"""Every compiled kernel of the stack, made ready before simulated time starts.

On a warm start each kernel module's `warm_up()` loads its kernels from numba's cache, in well
under a second. After an install or an upgrade they must be compiled first: about a minute of CPU
on the 2-core machine, most of it the estimator's. `warm_up_all` then compiles the modules whose
cache is missing side by side, each in a process of its own (no more at once than there are
cores), which leaves them in the cache, and loads them from there: the first start takes the
longest module's time rather than the sum. Without numba there is nothing to do.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import time

# the longest to compile first, so that the others share the remaining cores meanwhile
MODULES = ("slidequad_fc.estimator_kernel", "slidequad_fc.cascade_kernel", "firmware_sim.sim.plant_kernel")
COMPILE_TIMEOUT_S = 900
POLL_S = 0.1


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def is_cached(module_name: str) -> bool:
    """Whether numba's cache holds an index for every kernel of the module (a stale one, after the
    source changed, still counts: the module then recompiles in this process, as it would anyway).
    True when the cache cannot be inspected, so that nothing is compiled twice."""
    from numba.core.dispatcher import Dispatcher
    module = importlib.import_module(module_name)
    for kernel in vars(module).values():
        if isinstance(kernel, Dispatcher):
            try:
                index_path = kernel._cache._cache_file._index_path
            except AttributeError:  # numba's cache layout changed: assume it is there
                return True
            if not os.path.exists(index_path):
                return False
    return True


def warm_up_all() -> None:
    """Compile what is missing (in parallel processes), then load every kernel into this process."""
    if not numba_available():
        return
    cold = [name for name in MODULES if not is_cached(name)]
    if len(cold) > 1:
        _compile_in_parallel(cold)
    for name in MODULES:
        importlib.import_module(name).warm_up()


def _compile_in_parallel(module_names: list[str]) -> None:
    """Each module's warm-up in a process of its own, at most one per core at a time. A failure
    here is not reported: the warm-up in this process then compiles, and reports, the same thing."""
    pending = list(module_names)
    running: list[subprocess.Popen] = []
    cores = max(1, os.cpu_count() or 1)
    deadline = time.monotonic() + COMPILE_TIMEOUT_S
    try:
        while (pending or running) and time.monotonic() < deadline:
            while pending and len(running) < cores:
                name = pending.pop(0)
                running.append(subprocess.Popen([sys.executable, "-c", f"import {name} as k; k.warm_up()"],
                                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            time.sleep(POLL_S)
            running = [proc for proc in running if proc.poll() is None]
    finally:
        for proc in running:
            proc.kill()
            proc.wait()
