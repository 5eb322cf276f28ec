"""Each process uses one BLAS thread unless its environment chose otherwise."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest

PROBE = """
import numpy  # before the package, as most scripts do
import ctypes
import balancing_ros
from balancing_ros.blas_threads import loaded_openblas
counts = []
for path in loaded_openblas():
    library = ctypes.CDLL(path)
    for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                 "openblas_get_num_threads"):
        getter = getattr(library, name, None)
        if getter is not None:
            counts.append(getter())
            break
print(counts, __import__("os").environ["OPENBLAS_NUM_THREADS"])
"""


def probe(**env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env={**clean, **env}, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.processes
def test_an_openblas_loaded_before_the_package_is_limited_to_one_thread() -> None:
    counts, variable = probe().rsplit(" ", 1)
    assert counts != "[]", "numpy's OpenBLAS was not found in the process"
    assert set(ast.literal_eval(counts)) == {1}
    assert variable == "1"  # and child processes inherit it


@pytest.mark.processes
def test_a_thread_count_chosen_in_the_environment_is_kept() -> None:
    assert probe(OPENBLAS_NUM_THREADS="2") == "[2] 2"
