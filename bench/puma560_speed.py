"""PUMA-560 objectives: designs per second of the previous implementation, the numpy engine and
the numba engine, side by side in one run (interleaved repeats, medians), same objectives.

Run: ``python bench/puma560_speed.py [--steps 1 20] [--sizes 1 4 100 1000] [--repeats 7]``;
writes the ``puma560_speed`` section of docs/results.md. One BLAS thread.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba
import numpy as np
from puma560_reference import ReferenceObjectives

from balancing_dev.results_md import write_section
from balancing_ros.models.puma560 import PUMA560Model

#: The previous implementation on this machine when idle (1-degree grid, 1000 designs).
IDLE_PREVIOUS = 3654


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+", default=[1.0, 20.0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 100, 1000])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rows, worst, speedup = [], np.inf, np.nan
    for step in args.steps:
        engines = {
            "previous (numpy, exact support at every column)": None,
            "numpy engine": PUMA560Model(step, engine="numpy"),
            "numba engine": PUMA560Model(step, engine="numba"),
        }
        reference = ReferenceObjectives(engines["numpy engine"])
        calls = {
            name: (reference if model is None else (lambda x, m=model: m.evaluate(x).objectives))
            for name, model in engines.items()
        }
        x = np.random.default_rng(0).uniform(
            PUMA560Model.lower_bounds, PUMA560Model.upper_bounds, (max(args.sizes), 4)
        )
        expected = reference(x)
        for name, call in calls.items():
            error = np.max(np.abs(call(x) / expected - 1.0))
            assert error <= 1e-12, f"{name}: relative difference {error}"
        for size in args.sizes:
            reps = max(args.repeats, 2000 // size)
            times = {name: [] for name in calls}
            for _ in range(args.repeats):
                for name, call in calls.items():
                    start = time.perf_counter()
                    for _ in range(max(1, reps // args.repeats)):
                        call(x[:size])
                    times[name].append((time.perf_counter() - start) / max(1, reps // args.repeats))
            base = np.median(times[next(iter(calls))])
            for name in calls:
                t = np.median(times[name])
                rows.append(f"| {step:g} | {size} | {name} | {t * 1e3:.3f} | {size / t:,.0f} | "
                            f"{base / t:.2f} |")  # fmt: skip
                if step == 1.0 and size == 1000 and name == "numba engine":
                    worst, speedup = size / t, base / t
                print(rows[-1], flush=True)
    table = "\n".join(rows)
    text = f"""## PUMA-560 objectives: previous implementation, numpy engine, numba engine

Written by `python bench/puma560_speed.py` (numpy {np.__version__}, numba {numba.__version__},
one BLAS thread, {args.repeats} interleaved repeats, medians, on a machine shared with other
work: compare the ratios). Every implementation gives the same objectives (checked here to
1e-12 relative; the tests check both engines against the brute-force max over every grid point
and state). The numpy engine takes the exact support (one atan2) only where an upper bound
can reach the row's max; the numba engine runs the same pruned closed form per design
without temporaries.

| grid (deg) | designs per call | implementation | ms per call | designs/s | speed-up |
|---|---:|---|---:|---:|---:|
{table}

Target (1-degree grid, population 1000, at least 2e4 designs/s): numba engine
{worst:,.0f} designs/s in this run -> {"met" if worst >= 2e4 else "not met"}; its speed-up
{speedup:.1f}x over the previous implementation applied to that implementation's
{IDLE_PREVIOUS:,} designs/s on this machine when idle (the throughput section before this
change): {speedup * IDLE_PREVIOUS:,.0f} designs/s.
"""
    write_section("puma560_speed", text)
    print(text)


if __name__ == "__main__":
    main()
