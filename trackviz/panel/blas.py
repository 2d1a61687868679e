"""Single-threaded BLAS for the panel's runs.

The solver's matrices are small and banded; with OpenBLAS's default thread pool on a loaded
2-core machine, one Cholesky factorisation of the jointed model was seen to take 2–3 s instead of
10 ms (threads spinning against the viser server and the viewer). The thread count can only be
set through the environment *before* numpy is imported, so the panel calls the libraries' own
``*_set_num_threads`` on whatever OpenBLAS builds are already loaded (numpy's and scipy's wheels
each carry one). Best effort: anything unexpected leaves BLAS as it was.
"""

from __future__ import annotations

import ctypes
import sys

_SETTERS = ("openblas_set_num_threads", "openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "scipy_openblas_set_num_threads64_")


def _loaded_openblas() -> list[str]:
    if not sys.platform.startswith("linux"):
        return []
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            return sorted({line.split()[-1] for line in f if "openblas" in line.lower() and "/" in line})
    except OSError:
        return []


def limit_blas_threads(n: int = 1) -> int:
    """Set the thread count of every loaded OpenBLAS to ``n``; returns how many libraries were set."""
    done = 0
    for path in _loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.argtypes = [ctypes.c_int]
                fn(n)
                done += 1
                break
    return done
