"""The compile notice: silent on a quick start, said once (and its end) on a slow one."""

from __future__ import annotations

import io
import time

from firmware_sim import compile_notice as notice


def test_a_quick_build_says_nothing():
    out = io.StringIO()
    with notice.compile_notice(out):
        pass
    assert out.getvalue() == ""


def test_a_slow_build_says_so_once_and_says_when_it_is_over(monkeypatch):
    monkeypatch.setattr(notice, "NOTICE_AFTER_S", 0.01)
    out = io.StringIO()
    with notice.compile_notice(out):
        deadline = time.monotonic() + 5.0
        while "compiling" not in out.getvalue() and time.monotonic() < deadline:
            time.sleep(0.01)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "compiling the flight kernels" in lines[0] and "ready after" in lines[1]
