"""A child process forked from this one, with the part of `subprocess.Popen`'s interface a
supervisor needs (pid, stdout/stderr pipes, poll, wait, send_signal, kill).

Why fork rather than start a new interpreter: the parent has already imported the flight stack and
loaded its compiled kernels, so a child starts flying at once, and until they are written to, the
child shares those pages (the interpreter, numpy, numba, pymavlink, our modules) with its siblings.

The child runs `target()` in its own session (a terminal's Ctrl-C reaches it only through the
parent), with fd 1 and 2 on the pipes, Python's default signal handlers, and exits with the
status `target` returns (1 on an exception, whose traceback goes to its stderr). Fork before
starting threads: a fork copies only the calling thread, and a lock another thread held would
stay held in the child.
"""

from __future__ import annotations

import io
import os
import signal
import sys
import traceback
from typing import Callable


class ForkedProcess:
    def __init__(self, target: Callable[[], int], reset_signals: tuple[int, ...] = ()):
        out_read, out_write = os.pipe()
        err_read, err_write = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(out_read)
            os.close(err_read)
            _run_child(target, out_write, err_write, reset_signals)
        os.close(out_write)
        os.close(err_write)
        self.pid = pid
        self.stdout = open(out_read, encoding="utf-8", errors="replace")
        self.stderr = open(err_read, encoding="utf-8", errors="replace")
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """The exit status as Popen gives it (-N when killed by signal N), None while running."""
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self) -> int:
        if self.returncode is None:
            _, status = os.waitpid(self.pid, 0)
            self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, signum)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _run_child(target: Callable[[], int], out_fd: int, err_fd: int, reset_signals: tuple[int, ...]) -> None:
    status = 1
    try:
        os.setsid()
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        os.close(out_fd)
        os.close(err_fd)
        for signum in reset_signals:
            signal.signal(signum, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding="utf-8", line_buffering=True)
        sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding="utf-8", line_buffering=True)
        status = target()
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(status)
