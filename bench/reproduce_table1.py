"""Table 1 of the second seed redone: PUMA-560, the ideal vector and the 15 weight vectors.

Per weight vector of Table 1 the project's designs: ``minmax_ga`` (the paper's GA, population
100, 50 generations, on the paper's 20-degree grid; ``--sweep`` adds its 81-run sweep of the
crossover and mutation probabilities), ``hybrid`` (the project's best method, 10,000 evaluations
on the 1-degree grid, several seeds) and the pick from one NSGA-II front (population 100, 100
generations on the 1-degree grid). One-hot weight vectors minimise their objective alone (the
rows of the ideal vector); the others minimise eq. (13) as printed with Table 1's ideal vector
f0. Every design is evaluated on the 1-degree grid (Table 1's values come from one) beside
Koski's and the GA's printed rows and those rows' designs evaluated in the model. Table 1's
measure: L_p of eq. (14) with Table 1's f0, or f_i - f0_i for a one-hot weight vector; the
front's pick is the member with the lowest measure. "<= GA" allows half a unit of the printed
row's last digit; "<= GA in model" compares with the GA row's design evaluated in the model.
The front's pairwise objective projections, with the Table 1 designs (evaluated in the model)
and the hybrid designs marked, go to docs/table1_front.png; its hypervolume is taken against
the fixed reference point of ``balancing_ros.optimizers.nsga2``.

With ``--through-ros`` the hybrid and minmax_ga runs go through ``balancing-campaign --launch
WORKERS`` (one optimiser node per worker, every run recorded; the grid step and variant as node
parameters, ``ideal`` and ``objective`` as goal options), the NSGA-II front in this process (a
front does not travel in a RunResult); the same seeds give the same designs.

Run: ``python bench/reproduce_table1.py [--seeds 5] [--workers 2] [--sweep] [--quick]
[--variant koski1990] [--hybrid-population N] [--through-ros]``. Only a full run on the exact
model writes the ``table1`` section of docs/results.md and the figure; every run prints the section.
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
import time
from dataclasses import dataclass, replace
from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from balancing_dev.results_md import ROOT, write_section
from balancing_dev.table1_runs import (
    FINE_STEP,
    QUICK,
    WEIGHTS,
    Budget,
    Outcome,
    Task,
    model,
    run_task,
    run_through_ros,
)
from balancing_ros.models.puma560_table1 import TABLE1, Table1Row
from balancing_ros.optimizers.minmax import (
    TABLE1_IDEAL,
    lp_deviation,
    single_objective_deviation,
)
from balancing_ros.optimizers.nsga2 import REFERENCE_POINTS, hypervolume

FIGURE = ROOT / "docs" / "table1_front.png"
OBJECTIVES = ("f1 = max|M_t1| (N m)", "f2 = max|M_t2| (N m)", "f3 = max R1 (N)", "f4 = max R2 (N)")


def deviation(objectives: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Table 1's measure: L_p (eq. 14) with Table 1's f0, or f_i - f0_i for one-hot weights."""
    if weights.max() == 1.0:
        return single_objective_deviation(objectives, weights, TABLE1_IDEAL)
    return lp_deviation(objectives, weights, TABLE1_IDEAL)


def printed_tolerance(row: Table1Row) -> float:
    """Half a unit of the last printed digit: of f (2 decimals) on one-hot rows, else of L_p."""
    if row.is_single_objective:
        return 0.005
    return 0.5 * 10.0 ** -len(f"{row.lp}".split(".")[1])


@dataclass(frozen=True)
class Entry:
    """One design: its label, x, f on the 1-degree grid and Table 1's measure (``score``)."""

    label: str
    x: np.ndarray
    f: np.ndarray
    score: float


@dataclass(frozen=True)
class WeightRow:
    """Everything shown for one weight vector; ``hybrid`` is sorted by score, best first."""

    weights: np.ndarray
    printed: tuple[Table1Row, Table1Row]
    koski: Entry
    ga: Entry
    minmax_ga: Entry
    nsga2: Entry
    hybrid: list[Entry]

    @property
    def median(self) -> Entry:
        return self.hybrid[(len(self.hybrid) - 1) // 2]

    @property
    def limit(self) -> float:
        """The GA row's printed measure plus half a unit of its last printed digit."""
        return self.printed[1].lp + printed_tolerance(self.printed[1])


def _v(values: np.ndarray, digits: int) -> str:
    return " | ".join(f"{v:.{digits}f}" for v in values)


def _w(weights: np.ndarray) -> str:
    return ", ".join(f"{w:g}" for w in weights)


def _seeds(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _yes(flag: bool) -> str:
    return "yes" if flag else "**no**"


class Report:
    """The runs' outcomes on the 1-degree grid beside Table 1: tables and the front's figure."""

    def __init__(self, outcomes: list[Outcome], variant: str, seeds: list[int]) -> None:
        self.fine = model(FINE_STEP, variant)
        self.seeds = seeds
        self.outcomes = outcomes
        self.front = next(o for o in outcomes if o.task.method == "nsga2")
        self.rows = [self._row(k) for k in range(len(WEIGHTS))]

    def _entry(self, label: str, x: np.ndarray, k: int) -> Entry:
        f = self.fine.evaluate(np.atleast_2d(x)).objectives[0]
        return Entry(label, np.asarray(x), f, float(deviation(f, WEIGHTS[k])))

    def _row(self, k: int) -> WeightRow:
        w = WEIGHTS[k]
        koski, ga = (r for r in TABLE1 if r.weights == tuple(w))
        runs = [o for o in self.outcomes if o.task.weight_index == k]
        ga_run = next(o for o in runs if o.task.method == "minmax_ga")
        hybrid = [
            self._entry(f"hybrid, seed {o.task.seed}", o.x, k)
            for o in runs
            if o.task.method == "hybrid"
        ]
        pick = int(np.argmin(deviation(self.front.front_f, w)))
        return WeightRow(
            weights=w,
            printed=(koski, ga),
            koski=self._entry("Koski, in model", np.array(koski.x), k),
            ga=self._entry("GA, in model", np.array(ga.x), k),
            minmax_ga=self._entry("minmax_ga (20° grid)", ga_run.x, k),
            nsga2=self._entry("NSGA-II front pick", self.front.front_x[pick], k),
            hybrid=sorted(hybrid, key=lambda e: e.score),
        )

    def counts(self) -> dict[str, int]:
        """How many weight vectors pass each "no worse than" check."""
        checks = {
            "median": lambda r: r.median.score <= r.limit,
            "worst": lambda r: r.hybrid[-1].score <= r.limit,
            "median_in_model": lambda r: r.median.score <= r.ga.score,
            "worst_in_model": lambda r: r.hybrid[-1].score <= r.ga.score,
            "minmax_ga": lambda r: r.minmax_ga.score <= r.limit,
            "nsga2": lambda r: r.nsga2.score <= r.limit,
            "koski_beats_ga_in_model": lambda r: r.koski.score < r.ga.score,
        }
        return {name: sum(bool(check(r)) for r in self.rows) for name, check in checks.items()}

    def summary(self) -> str:
        """Per weight vector: every design's measure and the "no worse than the GA row" checks."""
        lines = [
            "| w | GA printed | GA in model | Koski in model | minmax_ga | NSGA-II pick | "
            "hybrid median | hybrid worst | hybrid ≤ GA printed | hybrid ≤ GA in model |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            worst = r.hybrid[-1].score
            lines.append(
                f"| {_w(r.weights)} | {r.printed[1].lp:.4g} | {r.ga.score:.4g} | "
                f"{r.koski.score:.4g} | {r.minmax_ga.score:.4g} | {r.nsga2.score:.4g} | "
                f"{r.median.score:.4g} | {worst:.4g} | {_yes(worst <= r.limit)} | "
                f"{_yes(worst <= r.ga.score)} |"
            )
        return "\n".join(lines)

    def details(self) -> str:
        """Per weight vector: the printed rows, their designs in the model and the project's."""
        lines = [
            "| w | design | x1 (m) | x2 (m) | x3 (kg) | x4 (kg) | f1 | f2 | f3 | f4 | L_p |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            w = _w(r.weights)
            for source, row in zip(("Koski", "GA"), r.printed, strict=True):
                note = " (x mis-copied)" if row.note else ""
                lines.append(
                    f"| {w} | {source}, printed{note} | {_v(np.array(row.x), 4)} | "
                    f"{_v(np.array(row.f), 2)} | {row.lp:.4g} |"
                )
            for e in (r.koski, r.ga, r.minmax_ga, r.nsga2, r.median):
                label = f"{e.label} (median)" if e is r.median else e.label
                lines.append(f"| {w} | {label} | {_v(e.x, 4)} | {_v(e.f, 2)} | {e.score:.4g} |")
        return "\n".join(lines)

    def ideal(self) -> str:
        """The ideal vector: Table 1's f0 beside each method's single-objective optimum."""
        lines = [
            "| f0 | Table 1 | GA row's design in model | minmax_ga | NSGA-II front min | "
            "hybrid (best seed) |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            if r.weights.max() < 1.0:
                continue
            i = int(np.argmax(r.weights))
            values = (r.ga.f[i], r.minmax_ga.f[i], self.front.front_f[:, i].min(), r.hybrid[0].f[i])
            lines.append(f"| f{i + 1} | {TABLE1_IDEAL[i]:.2f} | {_v(np.array(values), 2)} |")
        return "\n".join(lines)

    def hypervolumes(self) -> str:
        reference = REFERENCE_POINTS["puma560"]
        sets = {
            "NSGA-II front": self.front.front_f,
            "Koski's 15 designs in model": np.array([r.koski.f for r in self.rows]),
            "GA's 15 designs in model": np.array([r.ga.f for r in self.rows]),
            "hybrid's 15 designs (median seed)": np.array([r.median.f for r in self.rows]),
        }
        values = "; ".join(f"{name} {hypervolume(f, reference):.4f}" for name, f in sets.items())
        return f"Hypervolume against {reference.tolist()}: {values}."

    def timing(self) -> str:
        parts = []
        for method in ("hybrid", "minmax_ga", "nsga2"):
            runs = [o for o in self.outcomes if o.task.method == method]
            seconds = np.mean([o.seconds for o in runs])
            nfev = np.mean([o.nfev for o in runs])
            parts.append(f"{method} {seconds:.2f} s ({nfev:.0f} evaluations)")
        cpu = sum(o.cpu_seconds for o in self.outcomes)
        return (
            "Mean wall time per run: "
            + ", ".join(parts)
            + f". CPU time of all {len(self.outcomes)}"
            f" runs (the worker processes, model construction included): {cpu:.0f} s, i.e. "
            f"{cpu / 2:.0f} s on 2 cores if nothing else runs."
        )

    def plot(self, path: Path) -> None:
        """Pairwise projections of the front with the Table 1 and hybrid designs marked."""
        front = self.front.front_f
        marks = (
            ("Koski (Table 1) in model", [r.koski.f for r in self.rows], "s", "tab:blue"),
            ("GA (Table 1) in model", [r.ga.f for r in self.rows], "^", "tab:orange"),
            ("hybrid (median seed)", [r.median.f for r in self.rows], "x", "tab:red"),
        )
        fig, axes = plt.subplots(2, 3, figsize=(12, 7.8))
        for ax, (i, j) in zip(axes.flat, combinations(range(4), 2), strict=True):
            ax.scatter(front[:, i], front[:, j], s=8, c="0.6", label=f"NSGA-II ({len(front)})")
            for label, values, marker, color in marks:
                f = np.array(values)
                colors = (
                    {"c": color} if marker == "x" else {"facecolors": "none", "edgecolors": color}
                )
                ax.scatter(f[:, i], f[:, j], s=30, marker=marker, label=label, **colors)
            ax.set_xlabel(OBJECTIVES[i])
            ax.set_ylabel(OBJECTIVES[j])
            ax.grid(True, alpha=0.3)
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=9)
        fig.suptitle(
            f"PUMA-560, 1-degree grid: NSGA-II front (hypervolume {self.front.hypervolume:.4f}) "
            "and the 15 weight vectors' designs"
        )
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        fig.savefig(path, dpi=110)
        plt.close(fig)


def tasks(seeds: list[int], budget: Budget, variant: str, sweep: bool) -> list[Task]:
    """All runs, the slowest first so that the pool's workers finish together."""
    ks = range(len(WEIGHTS))
    ga = [Task("minmax_ga", k, seeds[0], budget, variant, sweep) for k in ks]
    hybrid = [Task("hybrid", k, s, budget, variant) for s in seeds for k in ks]
    first = [Task("nsga2", 0, seeds[0], budget, variant)]
    return first + (ga + hybrid if sweep else hybrid + ga)


def section(report: Report, args: argparse.Namespace, budget: Budget, elapsed: float) -> str:
    """The Markdown section: settings, summary, ideal vector, designs, front."""
    c, n, seeds = report.counts(), len(WEIGHTS), report.seeds
    how = "optimiser nodes through balancing-campaign" if args.through_ros else "worker processes"
    flags = ["--quick"] if args.quick else [f"--seeds {len(seeds)}"]
    flags += ["--sweep"] * args.sweep + ["--through-ros"] * args.through_ros
    if args.variant != "exact":
        flags.append(f"--variant {args.variant}")
    ga_runs = "the 81-run sweep of pc, pm in 0.1..0.9" if args.sweep else "pc 0.9, pm 0.1"
    f0 = ", ".join(f"{v:.2f}" for v in TABLE1_IDEAL)
    met = "met" if c["worst"] == n else f"missed for {n - c['worst']} weight vector(s)"
    front = report.front
    population = "default settings"
    if budget.hybrid_population is not None:
        flags.append(f"--hybrid-population {budget.hybrid_population}")
        population = f"population {budget.hybrid_population}, otherwise default settings"
    why = ""
    if args.variant == "exact":
        why = (
            " (the authors' model differs from the exact physics for large x4, see"
            " `docs/puma560_model.md`)"
        )
    return f"""## Table 1 of the second seed, redone (PUMA-560)

Written by `python bench/reproduce_table1.py {" ".join(flags)}` ({elapsed:.0f} s wall,
{args.workers} {how}, on a loaded machine; the CPU time below is the campaign's own cost).
Model variant `{args.variant}`; every design evaluated on the 1-degree grid,
as Table 1. L_p is eq. (14) with Table 1's ideal vector f0 = ({f0}); for the four one-hot
weight vectors (the ideal vector's rows) the column holds Table 1's measure f_i - f0_i in N m or
N (negative: below Table 1's f0). Compromise weight vectors minimise eq. (13) as printed.

- `minmax_ga`, the paper's GA: population {budget.ga_population}, {budget.ga_generations}
  generations, {ga_runs}, on the paper's 20-degree grid; seed {seeds[0]}.
- `hybrid`, the project's best method: {budget.hybrid_evaluations} evaluations on the 1-degree
  grid, {population}; seeds {_seeds(seeds)} (median and worst seed).
- NSGA-II: population {budget.nsga2_population}, {front.nfev} evaluations on the 1-degree grid,
  seed {seeds[0]}; front of {len(front.front_f)} designs; the pick has the lowest measure.
- *GA printed*: Table 1's GA row (the authors' model); *in model*: the row's design evaluated
  here. "≤ GA printed" allows half a unit of the row's last printed digit; both checks use the
  worst hybrid seed.

{report.timing()}

### Table 1's measure per weight vector

{report.summary()}

Target (hybrid, L_p no worse than Table 1's GA row for all {n} weight vectors): {met}
(worst seed {c["worst"]}/{n}, median seed {c["median"]}/{n}). Against the GA rows' designs
evaluated in the model: worst seed {c["worst_in_model"]}/{n}, median {c["median_in_model"]}/{n}.
No worse than the GA row: minmax_ga {c["minmax_ga"]}/{n}, NSGA-II pick {c["nsga2"]}/{n}.
Koski's design evaluated in the model beats the GA's for {c["koski_beats_ga_in_model"]}/{n}
weight vectors{why}.

### Ideal vector (single-objective optima, 1-degree grid)

{report.ideal()}

### Designs (f1, f2 in N m; f3, f4 in N; 1-degree grid)

{report.details()}

### NSGA-II Pareto front

{report.hypervolumes()}

![PUMA-560 front](table1_front.png)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="hybrid seeds 0..N-1 (default 5)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--sweep", action="store_true", help="minmax_ga's 81-run sweep")
    parser.add_argument("--quick", action="store_true", help="small budgets, 1 seed, no files")
    parser.add_argument("--variant", default="exact", choices=("exact", "koski1990"))
    parser.add_argument("--hybrid-population", type=int, help="hybrid's class size (default 50)")
    parser.add_argument("--through-ros", action="store_true", help="run through balancing-campaign")
    args = parser.parse_args()
    budget = replace(QUICK if args.quick else Budget(), hybrid_population=args.hybrid_population)
    seeds = list(range(1 if args.quick else args.seeds))
    print(f"seeds: hybrid {seeds}, minmax_ga {seeds[0]}, nsga2 {seeds[0]}", flush=True)
    start = time.perf_counter()
    todo = tasks(seeds, budget, args.variant, args.sweep)
    if args.through_ros:
        remote = [t for t in todo if t.method != "nsga2"]
        with tempfile.TemporaryDirectory(prefix="table1-") as folder:
            by_task = dict(
                zip(remote, run_through_ros(remote, args.workers, Path(folder)), strict=True)
            )
        outcomes = [by_task[t] if t in by_task else run_task(t) for t in todo]
    else:
        with multiprocessing.Pool(args.workers) as pool:
            outcomes = pool.map(run_task, todo, chunksize=1)
    report = Report(outcomes, args.variant, seeds)
    text = section(report, args, budget, time.perf_counter() - start)
    if not args.quick and args.variant == "exact":
        write_section("table1", text)
        report.plot(FIGURE)
    print(text)


if __name__ == "__main__":
    main()
