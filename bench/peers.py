"""The project's TLBO (and hybrid) beside the public implementations a user would pick instead.

Same model (APR 20, exact statics, 4 corners, deflection constraints), budget and seeds for:
the project's ``tlbo`` and ``hybrid`` (``minimize``; ``hybrid_tlbo_first`` is hybrid with the
settings it had before: TLBO on 30 % of the budget first, then scipy "trf" polishes, penalty
1e3, unscaled variables), mealpy's ``OriginalTLO`` (population 50, 100 epochs),
``scipy.optimize.differential_evolution`` with its default settings (vectorized=True with
updating="deferred", and vectorized=False), pymoo's ``GA`` (its defaults, the violation as its
inequality constraint) and multi-start ``scipy.optimize.least_squares`` (``scipy_lsq``: from
uniform random starts in the bounds, "trf" with the bounds, its 2-point Jacobian, i.e. 12
evaluations per Jacobian, on the 8 force components; each restart ends after at most 200
function calls by scipy's count, ``max_nfev=200``, which leaves out the Jacobian's; the
deflection constraints are checked on each restart's result, whose fav
counts only if it is feasible). mealpy and scipy DE get the objective fav + 1e6 v (v: total
violation; mealpy has no constraint handling, scipy's would evaluate the model twice): mealpy
and the unvectorised DE evaluate one design per call. Every model call counts its designs as
evaluations. Reports, per case, the median fav of the best design, the evaluations until a
feasible fav below 1e-6 N and 0.01 N was first reached (median over the seeds that reached it,
and how many did), the median wall time of a run (the optimiser call, model built beforehand)
and ratios to the project's TLBO, into the ``peers`` section of docs/results.md.

Run: ``python bench/peers.py [--seeds 30] [--cases 1 2 3] [--peers ...] [--workers 1]`` (mealpy
is a bench-only dependency: tools/requirements-bench.txt).
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from balancing_dev.results_md import write_section
from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import minimize

PENALTY = 1e6
THRESHOLDS = (1e-6, 1e-2)
LSQ_RESTART_CALLS = 200
PEERS = ("tlbo", "hybrid", "hybrid_tlbo_first", "scipy_lsq", "mealpy_tlo",
         "scipy_de_vectorized", "scipy_de", "pymoo_ga")  # fmt: skip
LABELS = {
    "tlbo": "project `tlbo` (50 x 100)",
    "hybrid": "project `hybrid`",
    "hybrid_tlbo_first": "project `hybrid`, previous settings (TLBO on 30 % first)",
    "scipy_lsq": "scipy `least_squares`, multi-start",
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
    hits: tuple[int | None, ...]  # evaluations to a feasible fav below each of THRESHOLDS


class Tracker:
    """Counts evaluations and the first count at which a feasible fav fell below each threshold."""

    def __init__(self) -> None:
        self.count = 0
        self.hits: list[int | None] = [None] * len(THRESHOLDS)

    def seen(self, fav: np.ndarray, violation: np.ndarray) -> None:
        """Designs evaluated in this order (fav, violation of each); counts them."""
        for k, threshold in enumerate(THRESHOLDS):
            ok = np.flatnonzero((violation <= 0.0) & (fav < threshold))
            if self.hits[k] is None and len(ok):
                self.hits[k] = self.count + int(ok[0]) + 1
        self.count += len(fav)

    def result(self, fav: float, feasible: bool) -> None:
        """A result checked after ``count`` evaluations (not itself counted)."""
        for k, threshold in enumerate(THRESHOLDS):
            if self.hits[k] is None and feasible and fav < threshold:
                self.hits[k] = self.count


class Objective(Tracker):
    """fav + PENALTY v of one design (n,) or, vectorised, of designs (n, S) -> (S,); counts."""

    def __init__(self, model: BalancingModel) -> None:
        super().__init__()
        self.model = model

    def one(self, x: np.ndarray) -> float:
        e = self.model.evaluate(x)
        self.seen(e.objectives[:, 0], e.violations)
        return float(e.objectives[0, 0] + PENALTY * e.violations[0])

    def columns(self, X: np.ndarray) -> np.ndarray:
        e = self.model.evaluate(X.T)
        self.seen(e.objectives[:, 0], e.violations)
        return e.objectives[:, 0] + PENALTY * e.violations


Runner = Callable[[BalancingModel, int, int], tuple[np.ndarray, int, list[int | None]]]


def _project(method: str, **options: object) -> Runner:
    def run(model: BalancingModel, seed: int, budget: int) -> tuple:
        result = minimize(model, method, seed=seed, max_evaluations=budget, **options)
        h = result.history
        hits = []
        for threshold in THRESHOLDS:
            ok = np.flatnonzero((h.violation <= 0.0) & (h.fun < threshold))
            hits.append(int(h.nfev[ok[0]]) if len(ok) else None)
        return result.x, result.nfev, hits

    return run


class _RestartDone(Exception):
    """The budget ended during a least_squares restart."""


def _scipy_lsq(model: BalancingModel, seed: int, budget: int) -> tuple:
    """Multi-start least_squares (see the module docstring); the best feasible restart result."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(seed)
    tracker = Tracker()
    lower, upper = model.lower_bounds, model.upper_bounds
    state: dict[str, object] = {"last": None}

    def residuals(x: np.ndarray) -> np.ndarray:
        if tracker.count >= budget:
            raise _RestartDone
        tracker.count += 1
        state["last"] = x.copy()
        r = model.evaluate(x, return_loads=True).loads.ravel()
        return np.where(np.isfinite(r), r, 1e150)

    best_x, best = None, (False, -np.inf)
    while tracker.count < budget:
        try:
            start = rng.uniform(lower, upper)
            x = least_squares(residuals, start, bounds=(lower, upper), method="trf",
                              jac="2-point", max_nfev=LSQ_RESTART_CALLS).x  # fmt: skip
        except _RestartDone:
            x = state["last"]
        if x is None:
            break
        e = model.evaluate(x)  # the result's check; x itself was evaluated by the restart
        fav, feasible = float(e.objectives[0, 0]), bool(e.violations[0] <= 0.0)
        tracker.result(fav, feasible)
        if (feasible, -fav) > best:
            best_x, best = x, (feasible, -fav)
    return best_x, tracker.count, tracker.hits


def _mealpy_tlo(model: BalancingModel, seed: int, budget: int) -> tuple:
    from mealpy import TLO, FloatVar

    f = Objective(model)
    problem = {
        "obj_func": f.one,
        "bounds": FloatVar(lb=model.lower_bounds.tolist(), ub=model.upper_bounds.tolist()),
        "minmax": "min",
        "log_to": None,
    }
    best = TLO.OriginalTLO(epoch=100, pop_size=50).solve(problem, seed=seed)
    return np.asarray(best.solution), f.count, f.hits


def _scipy_de(vectorized: bool) -> Runner:
    from scipy.optimize import differential_evolution

    def run(model: BalancingModel, seed: int, budget: int) -> tuple:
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
        return result.x, f.count, f.hits

    return run


def _pymoo_ga(model: BalancingModel, seed: int, budget: int) -> tuple:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize as pymoo_minimize

    class APR20(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=model.n_variables, n_obj=1, n_ieq_constr=1,
                             xl=model.lower_bounds, xu=model.upper_bounds)  # fmt: skip
            self.tracker = Tracker()

        def _evaluate(self, X: np.ndarray, out: dict, *args: object, **kwargs: object) -> None:
            e = model.evaluate(X)
            self.tracker.seen(e.objectives[:, 0], e.violations)
            out["F"] = e.objectives
            out["G"] = e.violations[:, None]

    problem = APR20()
    result = pymoo_minimize(problem, GA(), ("n_eval", budget), seed=seed, verbose=False)
    x = result.X if result.X is not None else result.pop.get("X")[0]
    return np.asarray(x, dtype=np.float64).reshape(-1), problem.tracker.count, problem.tracker.hits


RUNNERS = {
    "tlbo": _project("tlbo"),
    "hybrid": _project("hybrid"),
    "hybrid_tlbo_first": _project(
        "hybrid", global_fraction=0.3, penalty=1e3, x_scale="none", polish="least_squares"
    ),
    "scipy_lsq": _scipy_lsq,
    "mealpy_tlo": _mealpy_tlo,
    "scipy_de_vectorized": _scipy_de(True),
    "scipy_de": _scipy_de(False),
    "pymoo_ga": _pymoo_ga,
}


def run_one(task: tuple[int, str, int, int]) -> PeerRun:
    case, peer, seed, budget = task
    model = get_model("apr20", case=case)
    start = time.perf_counter()
    x, nfev, hits = RUNNERS[peer](model, seed, budget)
    seconds = time.perf_counter() - start
    e = model.evaluate(x)
    return PeerRun(case, peer, seed, float(e.objectives[0, 0]), bool(e.violations[0] <= 0.0),
                   nfev, seconds, tuple(hits))  # fmt: skip


def _hits(rs: list[PeerRun], k: int) -> str:
    reached = [r.hits[k] for r in rs if r.hits[k] is not None]
    median = f"{np.median(reached):.0f}" if reached else "-"
    return f"{median} ({len(reached)}/{len(rs)})"


def table(runs: list[PeerRun], case: int, peers: list[str]) -> str:
    def of(peer: str) -> list[PeerRun]:
        return [r for r in runs if r.case == case and r.peer == peer]

    ref = of("tlbo") or of(peers[0])
    ref_fav = np.median([r.fav for r in ref])
    ref_s = np.median([r.seconds for r in ref])
    name = "tlbo" if of("tlbo") else peers[0]
    lines = [
        f"Case {case}:\n",
        f"| implementation | median fav (N) | fav / {name} | feasible | evaluations | to < 1e-6 N "
        f"| to < 0.01 N | median s/run | time / {name} |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for peer in peers:
        rs = of(peer)
        fav, s = np.median([r.fav for r in rs]), np.median([r.seconds for r in rs])
        nfev = sorted({r.nfev for r in rs})
        used = str(nfev[0]) if len(nfev) == 1 else f"{nfev[0]}-{nfev[-1]}"
        lines.append(
            f"| {LABELS[peer]} | {fav:.4g} | {fav / ref_fav:.3g} | "
            f"{sum(r.feasible for r in rs)}/{len(rs)} | {used} | {_hits(rs, 0)} | "
            f"{_hits(rs, 1)} | {s:.4f} | {s / ref_s:.3g} |"
        )
    return "\n".join(lines)


def versions(peers: list[str]) -> str:
    """The peers' library versions."""
    from importlib.metadata import version

    libraries = {"numpy", "scipy"}
    if "mealpy_tlo" in peers:
        libraries.add("mealpy")
    if "pymoo_ga" in peers:
        libraries.add("pymoo")
    return ", ".join(f"{name} {version(name)}" for name in sorted(libraries))


def verdicts(runs: list[PeerRun], cases: list[int], peers: list[str]) -> str:
    """The targets: hybrid's evaluations to 1e-6 N and its fav at the budget; mealpy's speed."""
    lines = []
    if "hybrid" in peers:
        parts, met = [], True
        for case in cases:
            rs = [r for r in runs if r.case == case and r.peer == "hybrid"]
            hits = [r.hits[0] for r in rs]
            reached = all(h is not None for h in hits)
            median = np.median([h if h is not None else np.inf for h in hits])
            others = [np.median([r.fav for r in runs if r.case == case and r.peer == p])
                      for p in peers if p != "hybrid"]  # fmt: skip
            best = np.median([r.fav for r in rs]) <= min(others, default=np.inf)
            met &= reached and median <= 1000 and best
            verdict = "best" if best else "not the best"
            parts.append(f"case {case}: median {median:.0f} evaluations, "
                         f"{sum(h is not None for h in hits)}/{len(rs)} seeds, "
                         f"{verdict} median fav at the budget")  # fmt: skip
        lines.append(
            "Target (hybrid: a feasible fav below 1e-6 N after a median of at most 1,000 "
            "evaluations on every seed, and the best median fav at the budget): "
            f"{'; '.join(parts)} -> {'met' if met else 'not met'}."
        )
    if "mealpy_tlo" in peers and "tlbo" in peers:
        ratio = {
            case: np.median([r.seconds for r in runs if r.case == case and r.peer == "mealpy_tlo"])
            / np.median([r.seconds for r in runs if r.case == case and r.peer == "tlbo"])
            for case in cases
        }
        lines.append(
            "Speed target, project `tlbo` at least 20 x faster than mealpy `OriginalTLO` on the "
            f"same objective and budget: measured "
            f"{', '.join(f'{v:.0f} x (case {c})' for c, v in ratio.items())} -> "
            f"{'met' if min(ratio.values()) >= 20 else 'not met'}."
        )
    return "\n\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="seeds 0..N-1 (default 30)")
    parser.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--peers", nargs="+", default=list(PEERS), choices=PEERS)
    parser.add_argument("--section", default="peers", help="docs/results.md section written")
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=1,
                        help="processes (default 1: timings without a competing run)")  # fmt: skip
    args = parser.parse_args()
    peers = [p for p in PEERS if p in args.peers]
    tasks = [(case, peer, seed, args.evaluations) for case in args.cases
             for seed in range(args.seeds) for peer in peers]  # fmt: skip
    start = time.perf_counter()
    if args.workers > 1:
        with multiprocessing.Pool(args.workers) as pool:
            runs = pool.map(run_one, tasks, chunksize=1)
    else:
        runs = [run_one(task) for task in tasks]
    elapsed = time.perf_counter() - start
    tables = "\n\n".join(table(runs, case, peers) for case in args.cases)
    cases = " ".join(map(str, args.cases))
    processes = "one process" if args.workers == 1 else f"{args.workers} processes"
    flags = "" if peers == list(PEERS) else f" --peers {' '.join(peers)} --section {args.section}"
    text = f"""## Peers: the project's methods beside mealpy, scipy and pymoo (APR 20)

Written by `python bench/peers.py --seeds {args.seeds} --cases {cases}{flags}` ({elapsed:.0f}
s, {processes}, the implementations taking turns seed by seed, on a machine shared with other
work: wall times are noisy, compare the ratios). Versions: {versions(peers)}. Budget
{args.evaluations} evaluations (mealpy's `OriginalTLO` stops only at the end of an epoch: 50 x
100 = 10,050), seeds 0-{args.seeds - 1}; fav of the returned design evaluated afterwards. mealpy
and scipy DE minimise fav + {PENALTY:g} v (v: total constraint violation, m), pymoo gets v as
its inequality constraint, the project's methods use Deb's rules, scipy `least_squares`
restarts from uniform random starts (trf, bounds, 2-point Jacobian = 12 evaluations, at most
{LSQ_RESTART_CALLS} calls per restart by scipy's count) and keeps a restart's result only if it
is feasible.
scipy DE: its defaults (popsize 15 per variable = 180, best1bin, tol 0.01) with polish=False
and maxiter {args.evaluations // 180 - 1} to stay within the budget. "to < 1e-6 N": evaluations
until a feasible fav below 1e-6 N was first reached (median over the seeds that reached it
within the budget, and how many did; per generation for the project's methods, per restart
result for `least_squares`). Wall time: the optimiser call alone, median over the seeds.

{tables}

{verdicts(runs, args.cases, peers)}
"""
    write_section(args.section, text)
    print(text)


if __name__ == "__main__":
    main()
