"""Telling the user why the first start after an install is slow.

The flight kernels (plant, estimator, cascade) are compiled by numba the first time they are loaded
after an install or an upgrade, which takes tens of seconds on a small machine, and loaded from
numba's cache in well under a second afterwards. All of it happens while the vehicle is being
built, before simulated time starts: never inside the running loop. When the build takes longer
than a warm start would, this says so, once, and says when it is over.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time

NOTICE_AFTER_S = 2.0


@contextlib.contextmanager
def compile_notice(out=None):
    out = out or sys.stderr
    started = time.perf_counter()
    said = threading.Event()

    def say() -> None:
        said.set()
        print("slidequad-sitl: compiling the flight kernels for this machine (only the first start after an "
              "install or upgrade; later starts load them from numba's cache) ...", file=out, flush=True)
    timer = threading.Timer(NOTICE_AFTER_S, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if said.is_set():
            print(f"slidequad-sitl: flight kernels ready after {time.perf_counter() - started:.1f} s",
                  file=out, flush=True)
