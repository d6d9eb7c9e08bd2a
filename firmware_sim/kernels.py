"""Every compiled kernel of the stack, made ready before simulated time starts.

On a warm start each kernel module's `warm_up()` loads its kernels from numba's cache (about a
second, most of it numba's own start). After an install or an upgrade, or a change to a kernel's
source, they must be compiled first: some 20 s of CPU. `warm_up_all` then compiles the missing
units (`warm_up_calls()` of each module: entry points that share helpers, compiled together)
longest first, in this process and in one helper process per other core, each taking the
next unit as it finishes one; the helpers leave theirs in numba's cache, from where this process
loads them. It says what it compiles, and how long that took, to `notice` (`compile_notice`).
Without numba there is nothing to do.

numba keeps its cache beside the sources, in `__pycache__/` (an editable install: the source
tree), or under NUMBA_CACHE_DIR when that is set; an index file per kernel says what is there.
"""

from __future__ import annotations

import collections
import contextlib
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


def units() -> list[tuple[str, tuple[str, ...]]]:
    """Every compilation unit, (module, its entry points): the modules' first units, then their
    second ones, and so on (each module lists its longest first)."""
    listed = [list(importlib.import_module(name).warm_up_calls()) for name in MODULES]
    return [(name, entries[k]) for k in range(max(map(len, listed))) for name, entries in zip(MODULES, listed)
            if k < len(entries)]


def is_cached(module_name: str, entries: tuple[str, ...]) -> bool:
    """Whether numba's cache holds an index for each of these kernels (a stale one, after the source
    changed, still counts: it then recompiles in this process, as it would anyway). True when the
    cache cannot be inspected, so that nothing is compiled twice."""
    module = importlib.import_module(module_name)
    for entry in entries:
        try:
            index_path = getattr(module, entry)._cache._cache_file._index_path
        except AttributeError:  # numba's cache layout changed: assume it is there
            return True
        if not os.path.exists(index_path):
            return False
    return True


def warm_up_all(notice=None) -> None:
    """Compile what is missing (here and in helper processes), then load every kernel into this
    process. `notice`: told `compiling(units, processes)` and then `compiled(seconds)`, if anything
    had to be compiled. Once per process."""
    global _ready
    if _ready or not numba_available():
        return
    cold = [unit for unit in units() if not is_cached(*unit)]
    with skipped_blas_probe():
        if cold:
            started = time.perf_counter()
            helpers = max(0, min(_cores() - 1, len(cold) - 1))
            if notice is not None:
                listed: dict[str, tuple[str, ...]] = {}
                for module, entries in cold:
                    listed[module] = listed.get(module, ()) + entries
                notice.compiling(listed, helpers + 1)
            compile_units(cold, helpers)
        for name in MODULES:
            importlib.import_module(name).warm_up()
    _ready = True
    if cold and notice is not None:
        notice.compiled(time.perf_counter() - started)


def _cores() -> int:
    """The cores this process may run on (a container's or taskset's share, not the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def skipped_blas_probe():
    """While numba's array library loads (with the first kernel), its probe for BLAS imports
    scipy.linalg, a third of a warm start's kernel loading; it only chooses how np.correlate and
    np.convolve are compiled, which no kernel calls (np.dot and np.linalg check for BLAS again
    when compiled). So the probe is answered "no BLAS" by scipy.linalg being unavailable until the
    library has loaded, unless either is loaded already."""
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        yield
        return
    sys.modules["scipy.linalg"] = None
    try:
        yield
    finally:
        if "scipy.linalg" in sys.modules and sys.modules["scipy.linalg"] is None:
            del sys.modules["scipy.linalg"]


def compile_units(todo: list[tuple[str, tuple[str, ...]]], helpers: int) -> None:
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
            module, entries = queue.popleft()
        except IndexError:
            break
        importlib.import_module(module).warm_up_calls()[entries]()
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
                module, entries = queue.popleft()
            except IndexError:
                break
            helper.stdin.write(f"{module} {' '.join(entries)}\n")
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
    """A helper process: compile each `module entry...` line read from stdin, answer a line when done."""
    with skipped_blas_probe():
        for line in sys.stdin:
            module, *entries = line.split()
            try:
                importlib.import_module(module).warm_up_calls()[tuple(entries)]()
            except Exception:  # the vehicle's own warm-up compiles it again and reports the error
                pass
            print("done", flush=True)
