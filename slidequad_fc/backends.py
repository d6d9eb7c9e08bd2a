"""Choosing between a pure-Python reference and its numba-compiled twin.

The plant, the estimator and the cascade each keep their readable Python code as the reference
and a kernel module compiled by numba (an optional dependency) beside it, with tests that the two
agree. `backend` picks one: "python", "numba" (an error without numba) or "auto" (numba when
it is installed).
"""

from __future__ import annotations

import importlib

BACKENDS = ("auto", "python", "numba")


def load_kernel(owner: str, backend: str, module_name: str):
    """The kernel module `module_name` for `backend`, or None for the reference. The module is
    imported only when it may be used: importing it imports numba."""
    if backend not in BACKENDS:
        raise ValueError(f"{owner} backend must be one of {BACKENDS}, not {backend!r}")
    if backend == "python":
        return None
    kernel = importlib.import_module(module_name)
    if kernel.NUMBA_AVAILABLE:
        return kernel
    if backend == "numba":
        raise RuntimeError(f"{owner}(backend='numba') needs numba, which is not installed: "
                           "pip install 'numba>=0.59' (the project's 'fast' extra), or use backend='python'")
    return None
