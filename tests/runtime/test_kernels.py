"""Making the compiled kernels ready: what is compiled, where, and said so (firmware_sim.kernels)."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap

import pytest

from firmware_sim import kernels


class Notice:
    def __init__(self):
        self.said = []

    def compiling(self, units, processes):
        self.said.append(("compiling", units, processes))

    def compiled(self, seconds):
        self.said.append(("compiled", seconds))


@pytest.fixture
def fake_kernels(tmp_path, monkeypatch):
    """A kernel module whose two units each append 'unit pid' to a file, importable by helpers too."""
    record = tmp_path / "compiled.txt"
    (tmp_path / "fake_kernel_module.py").write_text(textwrap.dedent(f"""
        import os

        def _unit(name):
            def compile_it():
                with open({str(record)!r}, "a") as f:
                    f.write(f"{{name}} {{os.getpid()}}\\n")
            return compile_it

        def warm_up_calls():
            return {{("a1", "a2"): _unit("a"), ("b",): _unit("b"), ("c",): _unit("c")}}
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path)] + sys.path))
    importlib.invalidate_caches()
    sys.modules.pop("fake_kernel_module", None)
    yield record
    sys.modules.pop("fake_kernel_module", None)


def test_every_unit_is_compiled_exactly_once_between_this_process_and_its_helper(fake_kernels):
    units = [("fake_kernel_module", entries) for entries in (("a1", "a2"), ("b",), ("c",))]
    kernels.compile_units(units, helpers=1)
    names = fake_kernels.read_text().split()[0::2]
    assert sorted(names) == ["a", "b", "c"]


def test_without_helpers_every_unit_is_compiled_here(fake_kernels):
    kernels.compile_units([("fake_kernel_module", ("b",)), ("fake_kernel_module", ("c",))], helpers=0)
    assert fake_kernels.read_text().split() == ["b", str(os.getpid()), "c", str(os.getpid())]


def test_a_helper_compiles_what_it_is_handed_and_answers_even_when_a_unit_fails(fake_kernels):
    # GIVEN a helper process handed a unit its module does not have, then a real one
    done = subprocess.run([sys.executable, "-c", "from firmware_sim.kernels import serve; serve()"],
                          input="fake_kernel_module no_such_unit\nfake_kernel_module a1 a2\n", capture_output=True,
                          text=True, timeout=60)
    # THEN it answered both (the failure is left to the vehicle's own warm-up, which reports it) and compiled the second
    assert done.returncode == 0 and done.stdout.split() == ["done", "done"]
    name, pid = fake_kernels.read_text().split()
    assert name == "a" and int(pid) != os.getpid()


pytestmark_numba = pytest.mark.skipif(not kernels.numba_available(), reason="numba is not installed")


@pytestmark_numba
def test_a_start_with_every_kernel_cached_compiles_nothing_and_says_nothing(monkeypatch):
    monkeypatch.setattr(kernels, "_ready", False)
    monkeypatch.setattr(kernels, "compile_units", lambda todo, helpers: pytest.fail("compiled on a warm start"))
    monkeypatch.setattr(kernels, "is_cached", lambda module, entries: True)
    notice = Notice()
    kernels.warm_up_all(notice)
    assert notice.said == [] and kernels._ready


@pytestmark_numba
def test_a_cold_start_says_what_it_compiles_first_and_compiles_just_that(monkeypatch):
    # GIVEN a cache missing the estimator's fusions and the plant
    cold = {("slidequad_fc.estimator_kernel", ("fuse_gps", "fuse_baro", "fuse_heading")),
            ("firmware_sim.sim.plant_kernel", ("advance", "outputs"))}
    monkeypatch.setattr(kernels, "_ready", False)
    monkeypatch.setattr(kernels, "is_cached", lambda module, entries: (module, entries) not in cold)
    notice, compiled = Notice(), []
    monkeypatch.setattr(kernels, "compile_units", lambda todo, helpers: compiled.append((todo, helpers, list(notice.said))))
    kernels.warm_up_all(notice)
    # THEN it said so before compiling, naming those kernels, then compiled those two units only
    todo, helpers, said_before = compiled[0]
    assert set(todo) == cold and helpers == min(kernels._cores() - 1, 1)
    assert said_before == [("compiling", {"slidequad_fc.estimator_kernel": ("fuse_gps", "fuse_baro", "fuse_heading"),
                                          "firmware_sim.sim.plant_kernel": ("advance", "outputs")}, helpers + 1)]
    assert notice.said[-1][0] == "compiled" and len(notice.said) == 2


@pytestmark_numba
def test_the_units_cover_every_kernel_the_flight_code_calls():
    from slidequad_fc import cascade_kernel, estimator_kernel
    listed = {(module, entry) for module, entries in kernels.units() for entry in entries}
    assert {("slidequad_fc.estimator_kernel", k.__name__) for k in estimator_kernel.KERNELS} <= listed
    assert {("slidequad_fc.cascade_kernel", k) for k in ("mass_properties", "position", "attitude", "arms")} <= listed
    assert {("firmware_sim.sim.plant_kernel", k) for k in ("advance", "outputs")} <= listed


@pytestmark_numba
def test_skipping_numbas_blas_probe_leaves_scipy_linalg_and_np_dot_working():
    # in a process of its own, numba not loaded yet: the kernels loaded, then np.dot compiled and scipy.linalg imported
    program = textwrap.dedent("""
        import numpy as np, numba, sys
        from firmware_sim import kernels
        kernels.warm_up_all()
        import numba.np.arraymath
        assert numba.np.arraymath._HAVE_BLAS is False and "scipy.linalg" not in sys.modules
        dot = numba.njit(lambda a, b: np.dot(a, b))
        assert dot(np.ones(3), np.ones(3)) == 3.0
        import scipy.linalg
        print(scipy.linalg.det(np.eye(2)))
        """)
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1.0"]
