"""Table 2 of the first seed redone: APR 20 cases 1-3, every method of the table plus hybrid.

Every method runs through ``balancing_ros.optimizers.minimize`` with its default settings at
the paper's budget (10,000 evaluations) for each seed; the statistics of fav (N) over the seeds
go beside the published values into the ``table2`` section of docs/results.md, and one
convergence plot per case into docs/table2_case{1,2,3}.png (best feasible fav against
evaluations: median and 10-90 % band over the seeds, from the callback history).

With ``--through-ros`` the same runs go through ``balancing-campaign --launch WORKERS`` (one
optimiser node per worker, every run recorded): fav, evaluations and wall time come from the
campaign's rows, the convergence history from each run's bag (its generation reports), so the
same seeds give the same numbers as in-process.

Run: ``python bench/reproduce_table2.py [--seeds 30] [--workers 2] [--through-ros]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from balancing_dev.results_md import ROOT, write_section
from balancing_dev.table2_runs import Run, run_one, run_through_ros

METHODS = ("nm", "cg", "ga", "nsga2", "de", "tlbo", "hybrid")
LABELS = {"nm": "NM", "cg": "CGM", "ga": "GA", "nsga2": "NSGA-II", "de": "DE", "tlbo": "TLBO",
          "hybrid": "hybrid"}  # fmt: skip

#: Table 2 of the first seed: best fav (N) per case and method, as printed.
PUBLISHED = {
    1: {"nm": 26.38839785, "cg": 26.37021773, "ga": 16.8278733, "nsga2": 16.7774657,
        "de": 16.52231619, "tlbo": 16.36783591},
    2: {"nm": 21.74875683, "cg": 21.84766492, "ga": 17.42968778, "nsga2": 16.6944685,
        "de": 16.48118857, "tlbo": 16.32845249},
    3: {"nm": 26.05045689, "cg": 22.35298544, "ga": 12.17495621, "nsga2": 12.01782274,
        "de": 11.9821382, "tlbo": 11.61893467},
}  # fmt: skip


def best_so_far(run: Run, grid: np.ndarray) -> np.ndarray:
    """Best feasible fav after each number of evaluations in grid (inf before the first)."""
    index = np.searchsorted(run.history_nfev, grid, side="right") - 1
    values = run.history_fav[np.maximum(index, 0)]
    return np.where((index >= 0) & np.isfinite(values), values, np.inf)


def table(runs: list[Run], seeds: int, budget: int) -> str:
    lines = [
        "| case | method | best | median | mean | worst | std | feasible | evaluations "
        "| s/run | published (best) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in (1, 2, 3):
        for method in METHODS:
            rs = [r for r in runs if r.case == case and r.method == method]
            fav = np.array([r.fav for r in rs])
            nfev = sorted({r.nfev for r in rs})
            used = str(nfev[0]) if len(nfev) == 1 else f"{nfev[0]}-{nfev[-1]}"
            published = PUBLISHED[case].get(method)
            lines.append(
                f"| {case} | {LABELS[method]} | {fav.min():.4g} | {np.median(fav):.4g} | "
                f"{fav.mean():.4g} | {fav.max():.4g} | {fav.std(ddof=1) if len(fav) > 1 else 0:.3g}"
                f" | {sum(r.feasible for r in rs)}/{len(rs)} | {used} | "
                f"{np.mean([r.seconds for r in rs]):.2f} | "
                f"{'-' if published is None else f'{published:.4f}'} |"
            )
    return "\n".join(lines)


def plot(runs: list[Run], case: int, budget: int, path: Path) -> None:
    """Median and 10-90 % band over the seeds of the best feasible fav, per method."""
    grid = np.unique(np.linspace(1, budget, 500).astype(int))
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for method in METHODS:
        rs = [r for r in runs if r.case == case and r.method == method]
        curves = np.array([best_so_far(r, grid) for r in rs])
        low, median, high = np.quantile(curves, [0.1, 0.5, 0.9], axis=0, method="inverted_cdf")
        shown = np.isfinite(median)
        line = ax.step(grid[shown], median[shown], where="post", label=LABELS[method], lw=1.5)[0]
        band = np.isfinite(high)
        ax.fill_between(grid[band], low[band], high[band], step="post", color=line.get_color(),
                        alpha=0.15, lw=0)  # fmt: skip
    seeds = len({r.seed for r in runs})
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best feasible fav (N)")
    ax.set_title(f"APR 20 case {case}: median and 10-90 % band over {seeds} seeds")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(ncol=4, fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Rough cost order, slowest first, so that the pool's two workers finish together.
COST_ORDER = ("nm", "nsga2", "ga", "hybrid", "de", "cg", "tlbo")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="seeds 0..N-1 (default 30)")
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--through-ros", action="store_true", help="run through balancing-campaign")
    args = parser.parse_args()
    tasks = [(case, method, seed, args.evaluations) for method in COST_ORDER
             for case in (1, 2, 3) for seed in range(args.seeds)]  # fmt: skip
    start = time.perf_counter()
    how = f"{args.workers} worker processes"
    if args.through_ros:
        with tempfile.TemporaryDirectory(prefix="table2-") as folder:
            runs, rows = run_through_ros(tasks, args.workers, Path(folder))
        complete = sum(r["bag_check"] == "complete" for r in rows)
        how = (f"through `balancing-campaign --launch {args.workers}` ({args.workers} optimiser "
               f"nodes), {complete}/{len(rows)} bags complete")  # fmt: skip
    else:
        with multiprocessing.Pool(args.workers) as pool:
            runs = pool.map(run_one, tasks, chunksize=1)
    elapsed = time.perf_counter() - start
    runs.sort(key=lambda r: (r.case, METHODS.index(r.method), r.seed))
    hybrid = {c: np.median([r.fav for r in runs if r.case == c and r.method == "hybrid"])
              for c in (1, 2, 3)}  # fmt: skip
    flag = " --through-ros" * args.through_ros
    text = f"""## Table 2 of the first seed, redone (APR 20, cases 1-3)

Written by `python bench/reproduce_table2.py --seeds {args.seeds}{flag}` ({elapsed:.0f} s,
{how}). Model: APR 20 with exact statics, the 4 corner points and the
spring deflection limits as constraints. Every method through `minimize` with its default
settings, {args.evaluations} evaluations, seeds 0-{args.seeds - 1}; fav in N of the best design
(Deb's rules). *published (best)* is Table 2 of the first seed: the best value the authors
report, on their model (its printed designs do not give these values in the exact model, see
`docs/apr20_published.md`). s/run: mean wall time of one run.

{table(runs, args.seeds, args.evaluations)}

Hybrid (batched Levenberg-Marquardt polishes of the per-point forces from the best of
50 random designs, restarts): median fav
{", ".join(f"case {c}: {v:.2g} N" for c, v in hybrid.items())};
target below 0.01 N in every case: {"met" if max(hybrid.values()) < 0.01 else "not met"}.

Convergence (best feasible fav against evaluations; median line, 10-90 % band):
![case 1](table2_case1.png) ![case 2](table2_case2.png) ![case 3](table2_case3.png)
"""
    write_section("table2", text)
    for case in (1, 2, 3):
        plot(runs, case, args.evaluations, ROOT / "docs" / f"table2_case{case}.png")
    print(text)


if __name__ == "__main__":
    main()
