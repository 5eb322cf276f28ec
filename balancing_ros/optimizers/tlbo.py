"""Teaching-learning-based optimisation as published (Rao and Waghmare, section 2 and Appendix).

One generation of a class of n learners (designs) and m subjects (variables):

1. Teacher phase (eqs. 1-3). The teacher is the best learner under Deb's rules, M the class mean
   per subject. Every learner k gets the candidate X_k + r_k * (X_teacher - TF_k M), r_k uniform
   in [0, 1]^m, TF_k = round(1 + rand) in {1, 2} (eq. 2). The n candidates are evaluated as one
   batch; each replaces its learner if better under Deb's rules (greedy acceptance).
2. Learner phase (eqs. 4a, 4b). Every learner P is paired with a random other learner Q of the
   class as it stands after the teacher phase (a synchronous update: the Appendix pairs learner
   4 with learner 1 of Table A3, not of Table A4). The candidate is X_P + r (X_P - X_Q) if P is
   better than Q (Deb's rules) and X_P + r (X_Q - X_P) otherwise (ties move toward Q); one batch,
   greedy acceptance.

A generation costs 2n evaluations, the initial class n (pop 50 x 100 generations = 10,000 plus
the initial 50; with ``max_evaluations`` the last phase is truncated so the budget is never
exceeded: only the first candidates of that batch are evaluated).

Random numbers come from a ``TLBORandom`` (option ``random_numbers``): by default every learner
draws its own r and TF (eq. 1 indexes the difference by learner); ``shared_random=True`` draws one
r vector and one TF per phase for the whole class, as the Appendix's demonstration does.

Bounds (option ``bounds``): "clip" (default) clips every candidate to the bounds; "none" leaves it
where it lands, so the model's bounds violation makes it infeasible under Deb's rules (the
Appendix's Table A4 keeps x1 = -110.3 outside [-100, 100]).

Options from published TLBO variants, off by default: ``elite_size`` (elitist TLBO: the elite_size
best learners at the start of a generation replace the worst ones at its end) and
``remove_duplicates`` (after every generation each learner identical to an earlier one gets one
random subject redrawn uniformly within the bounds and is re-evaluated, counted in the budget).

Extra result fields: population (n, m), population_fitness (n,), population_violation (n,).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.feasibility import deb_best, deb_better, deb_order
from balancing_ros.optimizers.problem import Batch, Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import (
    MethodSpec,
    RunSettings,
    RunShape,
    as_bool,
    as_choice,
    as_int,
)

BOUNDS_HANDLING = ("clip", "none")


class TLBORandom:
    """Every random number TLBO uses. Subclass and override methods to script a run.

    Draws come from ``rng`` (numpy Generator); with ``shared`` one r vector and one TF serve the
    whole class in a phase.
    """

    def __init__(self, rng: np.random.Generator, shared: bool = False) -> None:
        self.rng = rng
        self.shared = shared

    def initial_population(self, n: int, m: int) -> np.ndarray:
        """Uniform [0, 1) fractions of the bounds' ranges, (n, m)."""
        return self.rng.random((n, m))

    def _vectors(self, n: int, m: int) -> np.ndarray:
        if self.shared:
            return np.broadcast_to(self.rng.random(m), (n, m))
        return self.rng.random((n, m))

    def teacher_r(self, n: int, m: int) -> np.ndarray:
        """r of eq. (1), (n, m) in [0, 1]."""
        return self._vectors(n, m)

    def teaching_factor(self, n: int) -> np.ndarray:
        """TF of eq. (2), (n,) in {1, 2}."""
        size = 1 if self.shared else n
        return np.broadcast_to(np.round(1.0 + self.rng.random(size)), (n,))

    def partners(self, n: int) -> np.ndarray:
        """Index of the learner each learner interacts with, (n,), never itself."""
        return (np.arange(n) + self.rng.integers(1, n, size=n)) % n

    def learner_r(self, n: int, m: int) -> np.ndarray:
        """r of eqs. (4a, 4b), (n, m) in [0, 1]."""
        return self._vectors(n, m)

    def duplicate_mutation(self, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """For k duplicates: the subject to redraw (k,) and its new fraction of the range (k,)."""
        return self.rng.integers(0, m, size=k), self.rng.random(k)


def teacher_candidates(X: np.ndarray, teacher: int, r: np.ndarray, tf: np.ndarray) -> np.ndarray:
    """Eqs. (1, 3): X + r * (X_teacher - TF * mean(X)), X (n, m), r (n, m), tf (n,)."""
    return X + r * (X[teacher] - tf[:, None] * X.mean(axis=0))


def learner_candidates(
    X: np.ndarray, partners: np.ndarray, better: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """Eqs. (4a, 4b): step away from the partner where ``better`` (n,), toward it elsewhere."""
    step = np.where(better[:, None], X - X[partners], X[partners] - X)
    return X + r * step


def accept(
    X: np.ndarray, fitness: np.ndarray, violation: np.ndarray, batch: Batch
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy acceptance under Deb's rules of the first len(batch) learners' candidates."""
    k = len(batch)
    take = np.zeros(len(X), dtype=bool)
    take[:k] = deb_better(batch.fitness, batch.violation, fitness[:k], violation[:k])
    X, fitness, violation = X.copy(), fitness.copy(), violation.copy()
    X[take] = batch.designs[take[:k]]
    fitness[take] = batch.fitness[take[:k]]
    violation[take] = batch.violation[take[:k]]
    return X, fitness, violation


def _into_bounds(candidates: np.ndarray, problem: Problem, bounds: str) -> np.ndarray:
    if bounds == "clip":
        return np.clip(candidates, problem.lower, problem.upper)
    return candidates


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run TLBO on ``problem`` (see the module docstring)."""
    o = settings.options
    n, m = settings.population_size, problem.n_variables
    rand = o["random_numbers"] or TLBORandom(
        np.random.default_rng(settings.seed), o["shared_random"]
    )
    span = problem.upper - problem.lower
    if o["initial_population"] is None:
        X0 = problem.lower + rand.initial_population(n, m) * span
    else:
        X0 = o["initial_population"]
    batch = problem.evaluate(X0)
    X, f, v = batch.designs, batch.fitness, batch.violation
    stop = progress.report(0, f)
    generation = 0
    while not stop and not problem.exhausted:
        if settings.generations is not None and generation >= settings.generations:
            break
        generation += 1
        elite = deb_order(f, v)[: o["elite_size"]]
        elite_X, elite_f, elite_v = X[elite], f[elite], v[elite]

        teacher = deb_best(f, v)
        candidates = teacher_candidates(X, teacher, rand.teacher_r(n, m), rand.teaching_factor(n))
        batch = problem.evaluate(_into_bounds(candidates, problem, o["bounds"]), partial=True)
        X, f, v = accept(X, f, v, batch)

        if not problem.exhausted:
            partners = rand.partners(n)
            better = deb_better(f, v, f[partners], v[partners])
            candidates = learner_candidates(X, partners, better, rand.learner_r(n, m))
            batch = problem.evaluate(_into_bounds(candidates, problem, o["bounds"]), partial=True)
            X, f, v = accept(X, f, v, batch)

        if len(elite):
            worst = deb_order(f, v)[::-1][: len(elite)]
            X[worst], f[worst], v[worst] = elite_X, elite_f, elite_v
        if o["remove_duplicates"] and not problem.exhausted:
            X, f, v = _redraw_duplicates(problem, X, f, v, rand)
        stop = progress.report(generation, f)
    return progress.result(
        Status.GENERATIONS,
        population=X,
        population_fitness=f,
        population_violation=v,
    )


def _redraw_duplicates(
    problem: Problem, X: np.ndarray, f: np.ndarray, v: np.ndarray, rand: TLBORandom
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _, first = np.unique(X, axis=0, return_index=True)
    duplicate = np.ones(len(X), dtype=bool)
    duplicate[first] = False
    index = np.flatnonzero(duplicate)
    if index.size == 0:
        return X, f, v
    subjects, u = rand.duplicate_mutation(index.size, X.shape[1])
    changed = X[index].copy()
    rows = np.arange(index.size)
    changed[rows, subjects] = (
        problem.lower[subjects] + u * (problem.upper - problem.lower)[subjects]
    )
    batch = problem.evaluate(changed, partial=True)
    done = index[: len(batch)]
    X, f, v = X.copy(), f.copy(), v.copy()
    X[done], f[done], v[done] = batch.designs, batch.fitness, batch.violation
    return X, f, v


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise TLBO's options or raise ValueError."""
    out = dict(options)
    out["bounds"] = as_choice("bounds", out["bounds"], BOUNDS_HANDLING)
    out["shared_random"] = as_bool("shared_random", out["shared_random"])
    out["remove_duplicates"] = as_bool("remove_duplicates", out["remove_duplicates"])
    out["elite_size"] = as_int("elite_size", out["elite_size"], 0)
    if out["elite_size"] >= population_size:
        raise ValueError(
            f"elite_size must be below population_size ({population_size}), got {out['elite_size']}"
        )
    if out["random_numbers"] is not None and not isinstance(out["random_numbers"], TLBORandom):
        raise ValueError("random_numbers must be a TLBORandom (or None)")
    if out["initial_population"] is not None:
        X0 = np.asarray(out["initial_population"], dtype=np.float64)
        if X0.shape != (population_size, model.n_variables) or not np.all(np.isfinite(X0)):
            raise ValueError(
                f"initial_population must be finite with shape ({population_size}, "
                f"{model.n_variables}), got {X0.shape}"
            )
        out["initial_population"] = X0
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """The elite and the sorted copies of ``remove_duplicates`` (population-sized arrays)."""
    p, m = shape.population, shape.variables
    return {"elite and duplicate search": p * (m + 2) * 8 * 4}


SPEC = MethodSpec(
    run=run,
    options={
        "bounds": "clip",
        "shared_random": False,
        "elite_size": 0,
        "remove_duplicates": False,
        "random_numbers": None,
        "initial_population": None,
    },
    min_population=2,
    default_population=lambda n_variables: 50,
    default_generations=100,
    check_options=check_options,
    memory=memory,
)
