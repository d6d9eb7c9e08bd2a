"""Every compiled kernel of the stack, made ready before simulated time starts.

On a warm start each kernel module's `warm_up()` loads its kernels from numba's cache (about a
second, most of it numba's own start). After an install or an upgrade, or a change to a kernel's
source, they must be compiled first: some 20 s of CPU. `warm_up_all` then compiles the missing
entry points (`warm_up_calls()` of each module: one compilation unit each, with the helpers it
calls) longest first, in this process and in one helper process per other core, each taking the
next unit as it finishes one; the helpers leave theirs in numba's cache, from where this process
loads them. It says what it compiles, and how long that took, to `notice` (`compile_notice`).
Without numba there is nothing to do.

numba keeps its cache beside the sources, in `__pycache__/` (an editable install: the source
tree), or under NUMBA_CACHE_DIR when that is set; an index file per kernel says what is there.
"""

from __future__ import annotations

import collections
import importlib
import os
import subprocess
import sys
import threading
import time

# the longest to compile first, so that the others share the remaining cores meanwhile
MODULES = ("slidequad_fc.estimator_kernel", "slidequad_fc.cascade_kernel", "firmware_sim.sim.plant_kernel")
COMPILE_TIMEOUT_S = 900

_ready = False


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def units() -> list[tuple[str, str]]:
    """Every (module, entry point) to compile, in MODULES' order, each module's longest first."""
    return [(name, entry) for name in MODULES for entry in importlib.import_module(name).warm_up_calls()]


def is_cached(module_name: str, entry: str) -> bool:
    """Whether numba's cache holds an index for that kernel (a stale one, after the source changed,
    still counts: it then recompiles in this process, as it would anyway). True when the cache
    cannot be inspected, so that nothing is compiled twice."""
    kernel = getattr(importlib.import_module(module_name), entry)
    try:
        index_path = kernel._cache._cache_file._index_path
    except AttributeError:  # numba's cache layout changed: assume it is there
        return True
    return os.path.exists(index_path)


def warm_up_all(notice=None) -> None:
    """Compile what is missing (here and in helper processes), then load every kernel into this
    process. `notice`: told `compiling(units, processes)` and then `compiled(seconds)`, if anything
    had to be compiled. Once per process."""
    global _ready
    if _ready or not numba_available():
        return
    cold = [unit for unit in units() if not is_cached(*unit)]
    if cold:
        started = time.perf_counter()
        helpers = max(0, min((os.cpu_count() or 1) - 1, len(cold) - 1))
        if notice is not None:
            notice.compiling([f"{module.rsplit('.', 1)[-1]}.{entry}" for module, entry in cold], helpers + 1)
        compile_units(cold, helpers)
    for name in MODULES:
        importlib.import_module(name).warm_up()
    _ready = True
    if cold and notice is not None:
        notice.compiled(time.perf_counter() - started)


def compile_units(todo: list[tuple[str, str]], helpers: int) -> None:
    """Compile the units here and in `helpers` processes, each taking the next as it is free. A
    helper's failure is not reported: the warm-up in this process then compiles, and reports,
    the same thing."""
    queue = collections.deque(todo)
    deadline = time.monotonic() + COMPILE_TIMEOUT_S
    feeders = [threading.Thread(target=_feed_helper, args=(queue, deadline), daemon=True) for _ in range(helpers)]
    for feeder in feeders:
        feeder.start()
    while True:
        try:
            module, entry = queue.popleft()
        except IndexError:
            break
        importlib.import_module(module).warm_up_calls()[entry]()
    for feeder in feeders:
        feeder.join(max(0.0, deadline - time.monotonic()))


def _feed_helper(queue: collections.deque, deadline: float) -> None:
    """Run one helper process, handing it units until none is left (or the deadline passes)."""
    try:
        helper = subprocess.Popen([sys.executable, "-c", "from firmware_sim.kernels import serve; serve()"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    except OSError:
        return
    timer = threading.Timer(max(0.0, deadline - time.monotonic()), helper.kill)
    timer.daemon = True
    timer.start()
    try:
        while True:
            try:
                module, entry = queue.popleft()
            except IndexError:
                break
            helper.stdin.write(f"{module} {entry}\n")
            helper.stdin.flush()
            if not helper.stdout.readline():  # it died (or was killed): this process compiles the rest
                break
    except OSError:
        pass
    finally:
        timer.cancel()
        try:
            helper.stdin.close()
        except OSError:
            pass
        helper.wait()


def serve() -> None:
    """A helper process: compile each `module entry` line read from stdin, answer a line when done."""
    for line in sys.stdin:
        module, entry = line.split()
        try:
            importlib.import_module(module).warm_up_calls()[entry]()
        except Exception:  # the vehicle's own warm-up compiles it again and reports the error
            pass
        print("done", flush=True)
