"""The compile notice: what is compiled, on how many processes, and when it is over."""

from __future__ import annotations

import io

from firmware_sim.compile_notice import CompileNotice


def test_the_notice_names_every_kernel_it_compiles_and_how_long_it_took():
    out = io.StringIO()
    notice = CompileNotice(out)
    notice.compiling({"slidequad_fc.estimator_kernel": ("fuse_gps", "integrate"),
                      "firmware_sim.sim.plant_kernel": ("advance",)}, 2)
    notice.compiled(6.25)
    first, last = out.getvalue().splitlines()
    assert first.startswith("slidequad-sitl: compiling 3 flight kernels for this machine in 2 processes")
    assert "slidequad_fc.estimator_kernel: fuse_gps, integrate; firmware_sim.sim.plant_kernel: advance" in first
    assert last == "slidequad-sitl: flight kernels ready after 6.2 s"
