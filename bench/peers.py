"""The project's TLBO (and hybrid) beside the public implementations a user would pick instead.

Same model (APR 20, exact statics, 4 corners, deflection constraints), budget and seeds for:
the project's ``tlbo`` and ``hybrid`` (``minimize``), mealpy's ``OriginalTLO`` (population 50,
100 epochs), ``scipy.optimize.differential_evolution`` with its default settings
(vectorized=True with updating="deferred", and vectorized=False), and pymoo's ``GA`` (its
defaults, the violation as its inequality constraint). mealpy and scipy get the objective
fav + 1e6 v (v: total violation; mealpy has no constraint handling, scipy's would evaluate the
model twice): mealpy and the unvectorised DE evaluate one design per call. Reports, per case,
the median fav of the best design, the median wall time of a run (the optimiser call, model
built beforehand) and both as ratios to the project's TLBO, into the ``peers`` section of
docs/results.md.

Run: ``python bench/peers.py [--seeds 30] [--cases 1 2 3] [--workers 1]`` (mealpy is a
bench-only dependency: tools/requirements-bench.txt).
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from results_md import write_section

from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import minimize

PENALTY = 1e6
PEERS = ("tlbo", "hybrid", "mealpy_tlo", "scipy_de_vectorized", "scipy_de", "pymoo_ga")
LABELS = {
    "tlbo": "project `tlbo` (50 x 100)",
    "hybrid": "project `hybrid`",
    "mealpy_tlo": "mealpy `OriginalTLO` (50 x 100)",
    "scipy_de_vectorized": "scipy `differential_evolution`, vectorized",
    "scipy_de": "scipy `differential_evolution`, not vectorized",
    "pymoo_ga": "pymoo `GA`",
}


@dataclass(frozen=True)
class PeerRun:
    case: int
    peer: str
    seed: int
    fav: float
    feasible: bool
    nfev: int
    seconds: float


class Objective:
    """fav + PENALTY v of one design (n,) or, vectorised, of designs (n, S) -> (S,); counts."""

    def __init__(self, model: BalancingModel) -> None:
        self.model = model
        self.count = 0

    def one(self, x: np.ndarray) -> float:
        self.count += 1
        e = self.model.evaluate(x)
        return float(e.objectives[0, 0] + PENALTY * e.violations[0])

    def columns(self, X: np.ndarray) -> np.ndarray:
        self.count += X.shape[1]
        e = self.model.evaluate(X.T)
        return e.objectives[:, 0] + PENALTY * e.violations


def _project(method: str) -> Callable[[BalancingModel, int, int], tuple[np.ndarray, int]]:
    def run(model: BalancingModel, seed: int, budget: int) -> tuple[np.ndarray, int]:
        result = minimize(model, method, seed=seed, max_evaluations=budget)
        return result.x, result.nfev

    return run


def _mealpy_tlo(model: BalancingModel, seed: int, budget: int) -> tuple[np.ndarray, int]:
    from mealpy import TLO, FloatVar

    f = Objective(model)
    problem = {
        "obj_func": f.one,
        "bounds": FloatVar(lb=model.lower_bounds.tolist(), ub=model.upper_bounds.tolist()),
        "minmax": "min",
        "log_to": None,
    }
    best = TLO.OriginalTLO(epoch=100, pop_size=50).solve(problem, seed=seed)
    return np.asarray(best.solution), f.count


def _scipy_de(vectorized: bool) -> Callable[[BalancingModel, int, int], tuple[np.ndarray, int]]:
    from scipy.optimize import differential_evolution

    def run(model: BalancingModel, seed: int, budget: int) -> tuple[np.ndarray, int]:
        f = Objective(model)
        population = 15 * model.n_variables  # scipy's default popsize=15 per variable
        extra = {"vectorized": True, "updating": "deferred"} if vectorized else {}
        result = differential_evolution(
            f.columns if vectorized else f.one,
            list(zip(model.lower_bounds, model.upper_bounds, strict=True)),
            maxiter=budget // population - 1,
            polish=False,
            rng=np.random.default_rng(seed),
            **extra,
        )
        return result.x, f.count

    return run


def _pymoo_ga(model: BalancingModel, seed: int, budget: int) -> tuple[np.ndarray, int]:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize as pymoo_minimize

    class APR20(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=model.n_variables, n_obj=1, n_ieq_constr=1,
                             xl=model.lower_bounds, xu=model.upper_bounds)  # fmt: skip
            self.count = 0

        def _evaluate(self, X: np.ndarray, out: dict, *args: object, **kwargs: object) -> None:
            self.count += len(X)
            e = model.evaluate(X)
            out["F"] = e.objectives
            out["G"] = e.violations[:, None]

    problem = APR20()
    result = pymoo_minimize(problem, GA(), ("n_eval", budget), seed=seed, verbose=False)
    x = result.X if result.X is not None else result.pop.get("X")[0]
    return np.asarray(x, dtype=np.float64).reshape(-1), problem.count


RUNNERS = {
    "tlbo": _project("tlbo"),
    "hybrid": _project("hybrid"),
    "mealpy_tlo": _mealpy_tlo,
    "scipy_de_vectorized": _scipy_de(True),
    "scipy_de": _scipy_de(False),
    "pymoo_ga": _pymoo_ga,
}


def run_one(task: tuple[int, str, int, int]) -> PeerRun:
    case, peer, seed, budget = task
    model = get_model("apr20", case=case)
    start = time.perf_counter()
    x, nfev = RUNNERS[peer](model, seed, budget)
    seconds = time.perf_counter() - start
    e = model.evaluate(x)
    return PeerRun(case, peer, seed, float(e.objectives[0, 0]), bool(e.violations[0] <= 0.0),
                   nfev, seconds)  # fmt: skip


def table(runs: list[PeerRun], case: int) -> str:
    def of(peer: str) -> list[PeerRun]:
        return [r for r in runs if r.case == case and r.peer == peer]

    ref = of("tlbo")
    ref_fav = np.median([r.fav for r in ref])
    ref_s = np.median([r.seconds for r in ref])
    lines = [
        f"Case {case}:\n",
        "| implementation | median fav (N) | fav / tlbo | feasible | evaluations "
        "| median s/run | time / tlbo |",
        "|---|---|---|---|---|---|---|",
    ]
    for peer in PEERS:
        rs = of(peer)
        fav, s = np.median([r.fav for r in rs]), np.median([r.seconds for r in rs])
        nfev = sorted({r.nfev for r in rs})
        used = str(nfev[0]) if len(nfev) == 1 else f"{nfev[0]}-{nfev[-1]}"
        lines.append(
            f"| {LABELS[peer]} | {fav:.4g} | {fav / ref_fav:.3g} | "
            f"{sum(r.feasible for r in rs)}/{len(rs)} | {used} | {s:.4f} | {s / ref_s:.3g} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="seeds 0..N-1 (default 30)")
    parser.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=1,
                        help="processes (default 1: timings without a competing run)")  # fmt: skip
    args = parser.parse_args()
    tasks = [(case, peer, seed, args.evaluations) for case in args.cases
             for seed in range(args.seeds) for peer in PEERS]  # fmt: skip
    start = time.perf_counter()
    if args.workers > 1:
        with multiprocessing.Pool(args.workers) as pool:
            runs = pool.map(run_one, tasks, chunksize=1)
    else:
        runs = [run_one(task) for task in tasks]
    elapsed = time.perf_counter() - start
    mealpy_ratio = {
        case: np.median([r.seconds for r in runs if r.case == case and r.peer == "mealpy_tlo"])
        / np.median([r.seconds for r in runs if r.case == case and r.peer == "tlbo"])
        for case in args.cases
    }
    worst = min(mealpy_ratio.values())
    tables = "\n\n".join(table(runs, case) for case in args.cases)
    cases = " ".join(map(str, args.cases))
    processes = "one process" if args.workers == 1 else f"{args.workers} processes"
    text = f"""## Peers: the project's TLBO beside mealpy, scipy and pymoo (APR 20)

Written by `python bench/peers.py --seeds {args.seeds} --cases {cases}` ({elapsed:.0f} s,
{processes}, the implementations taking turns seed by seed). Budget {args.evaluations}
evaluations (mealpy's `OriginalTLO` stops only at the end of an epoch: 50 x 100 = 10,050),
seeds 0-{args.seeds - 1}; fav of the returned design evaluated afterwards. mealpy and
scipy minimise fav + {PENALTY:g} v (v: total constraint violation, m), pymoo gets v as its
inequality constraint, the project's methods use Deb's rules. scipy DE: its defaults
(popsize 15 per variable = 180, best1bin, tol 0.01) with polish=False and maxiter
{args.evaluations // 180 - 1} to stay within the budget. Wall time: the optimiser call alone,
median over the seeds, on this machine; ratios are to the project's `tlbo`.

{tables}

Speed target, project `tlbo` at least 20 x faster than mealpy `OriginalTLO` on the same
objective and budget: measured {", ".join(f"{v:.0f} x (case {c})" for c, v in mealpy_ratio.items())}
-> {"met" if worst >= 20 else "not met"}.
"""
    write_section("peers", text)
    print(text)


if __name__ == "__main__":
    main()
