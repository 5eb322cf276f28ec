"""One BLAS thread per process, set when the package is imported.

The models' array operations gain nothing from a second BLAS thread, and OpenBLAS threads that
spin beside another busy process (a second optimiser node, a pool worker, the recorder) made
each of two concurrent runs of a model 3-10 times slower on 2 cores. ``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` default to 1 (values set in the environment are
kept); an OpenBLAS that numpy loaded before this package is set to one thread too, unless the
environment chose its count.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_SETTERS = ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_",
            "openblas_set_num_threads")  # fmt: skip


def loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries mapped into this process (Linux; [] elsewhere)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    return sorted({line.split()[-1] for line in maps.splitlines() if "openblas" in line.lower()})


def use_one_thread() -> None:
    """Default the BLAS thread variables to 1 and limit an OpenBLAS already loaded."""
    chosen = "OPENBLAS_NUM_THREADS" in os.environ or "OMP_NUM_THREADS" in os.environ
    for variable in VARIABLES:
        os.environ.setdefault(variable, "1")
    if chosen:
        return
    for path in loaded_openblas():
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(library, name, None)
            if setter is not None:
                setter(1)
                break
