"""The general `urdf` model against the `puma560` model's fastest engine on the same problem:
the PUMA-560 two-link URDF with config/urdf_puma560.yaml's profile, side by side in one run.

Each round times every implementation on the same random designs (best of ``--repeats``,
interleaved) and prints the ratio of the urdf model's designs per second to the puma560 numba
engine's; the rounds show how much the ratio moves on a shared machine.

Run: ``python bench/urdf_speed.py [--step 1] [--designs 1000] [--repeats 3] [--rounds 5]``;
writes the ``urdf_speed`` section of docs/results.md. One BLAS thread.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba
import numpy as np

from balancing_dev.results_md import write_section
from balancing_dev.urdf_models import puma_settings
from balancing_ros.models import get_model

TARGET = 0.5  # urdf designs/s over the puma560 numba engine's


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=1.0)
    parser.add_argument("--designs", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    start = time.perf_counter()
    urdf = get_model("urdf", **puma_settings(args.step))
    setup = time.perf_counter() - start
    plain = get_model("urdf", **puma_settings(args.step))
    plain._kernel = None  # the numpy path the model takes without numba
    models = {
        "urdf (numba kernel)": urdf,
        "urdf (numpy, without numba)": plain,
        "puma560, numba engine": get_model("puma560", step_deg=args.step, engine="numba"),
        "puma560, numpy engine": get_model("puma560", step_deg=args.step, engine="numpy"),
    }
    x = np.random.default_rng(0).uniform(urdf.lower_bounds, urdf.upper_bounds, (args.designs, 4))
    reference = models["puma560, numba engine"].evaluate(x).objectives
    difference = max(
        float(np.max(np.abs(m.evaluate(x).objectives / reference - 1))) for m in models.values()
    )
    rates: dict[str, list[float]] = {name: [] for name in models}
    ratios = []
    for round_ in range(args.rounds):
        best = {name: np.inf for name in models}
        for _ in range(args.repeats):
            for name, model in models.items():
                t0 = time.perf_counter()
                model.evaluate(x)
                best[name] = min(best[name], time.perf_counter() - t0)
        for name in models:
            rates[name].append(args.designs / best[name])
        ratios.append(best["puma560, numba engine"] / best["urdf (numba kernel)"])
        print(f"round {round_ + 1}: " + ", ".join(f"{n} {args.designs / t:,.0f}/s"
              for n, t in best.items()) + f"; urdf / puma560 numba {ratios[-1]:.2f}",
              flush=True)  # fmt: skip
    fastest = "puma560, numba engine"
    rows = "\n".join(
        f"| {name} | {statistics.median(r):,.0f} | {min(r):,.0f} - {max(r):,.0f} | "
        f"{statistics.median(a / b for a, b in zip(r, rates[fastest], strict=True)):.2f} |"
        for name, r in rates.items()
    )
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    ratio = statistics.median(ratios)
    text = f"""## The general model against the special one (`bench/urdf_speed.py`)

Written by `python bench/urdf_speed.py --step {args.step:g} --designs {args.designs} --repeats
{args.repeats} --rounds {args.rounds}` (numpy {np.__version__}, numba {numba.__version__}, one
BLAS thread): the `urdf` model on config/puma560_two_link.urdf with config/urdf_puma560.yaml's
profile at {args.step:g} degree(s), beside the `puma560` model on the same problem, on
{args.designs:,} random designs, best of {args.repeats} interleaved calls per round, {args.rounds}
rounds. Load average after the run: {load} on {os.cpu_count()} cores. All give the same
objectives (largest relative difference here {difference:.1e}). The urdf model's set-up took
{setup:.2f} s.

| implementation | designs/s (median of rounds) | range | / puma560 numba (median) |
|---|---:|---:|---:|
{rows}

The urdf model's ratio per round: {", ".join(f"{r:.2f}" for r in ratios)}; target at least
{TARGET}x: **{"met" if ratio >= TARGET else "missed"}** (median {ratio:.2f}x).
"""
    write_section("urdf_speed", text)
    print(text)


if __name__ == "__main__":
    main()
