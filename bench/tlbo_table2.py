"""TLBO on APR 20 at the paper's budget: 30 seeds per case beside Table 2 of the first seed.

Prints a Markdown table of fav (N): best, median, mean, worst and standard deviation over the
seeds, the evaluations used, and the published TLBO value (Table 2, the best of the authors' runs
on their model). Run: ``python bench/tlbo_table2.py [--seeds 30] [--evaluations 10000]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize

#: Table 2 of the first seed, TLBO column (fav in N).
PUBLISHED_TLBO = {1: 16.36783591, 2: 16.32845249, 3: 11.61893467}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--population", type=int, default=50)
    args = parser.parse_args()
    print(
        f"TLBO (as published: synchronous learner phase, Deb's rules, clipping), population "
        f"{args.population}, {args.evaluations} evaluations, seeds 0-{args.seeds - 1}, APR 20 "
        "with the deflection constraints, 4 corner points.\n"
    )
    print("| case | best | median | mean | worst | std | feasible | evaluations | s/run "
          "| published TLBO |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case in (1, 2, 3):
        model = get_model("apr20", case=case)
        start = time.perf_counter()
        runs = [
            minimize(
                model,
                "tlbo",
                seed=seed,
                max_evaluations=args.evaluations,
                population_size=args.population,
            )
            for seed in range(args.seeds)
        ]
        seconds = (time.perf_counter() - start) / args.seeds
        fav = np.array([r.fun for r in runs])
        feasible = sum(r.success for r in runs)
        nfev = sorted({r.nfev for r in runs})
        print(
            f"| {case} | {fav.min():.4g} | {np.median(fav):.4g} | {fav.mean():.4g} | "
            f"{fav.max():.4g} | {fav.std(ddof=1):.4g} | {feasible}/{len(runs)} | "
            f"{', '.join(map(str, nfev))} | {seconds:.3f} | {PUBLISHED_TLBO[case]:.4g} |"
        )


if __name__ == "__main__":
    main()
