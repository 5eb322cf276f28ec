"""``exact``: the global optimum of static counterweight problems, as a linear programme.

For a model whose loads are a static ``CounterweightBasis`` of torques (no springs, no
reaction forces, no speed profile), the weighted min-max of the objectives (criterion
"minmax", the run's weights and ideal) or one objective alone is minimised exactly by
``counterweight_lp.solve`` (HiGHS, cutting planes over the grid points), optionally with the
total added mass capped (option ``max_added_mass``, kg). The ideal "model" is the exact minimum
of each objective alone (one programme each). The optimum's design is evaluated once through
the run's model (one evaluation, one generation: 0), and the result carries the proof:
``bound`` (a ``LowerBound``, source "lp": HiGHS's dual objective), ``lp_status``, ``lp_value``,
``lp_dual_bound``, ``lp_optimal``, ``lp_rounds``, ``lp_points`` and ``lp_violation``.

Any other problem is refused before it runs (``NotExact``, code INVALID_REQUEST) with the reason,
and so is an ideal above an objective's exact minimum (|f0_i - f_i| is then not convex).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.models.counterweight_basis import CounterweightBasis, basis_of, has_springs
from balancing_ros.optimizers import counterweight_lp
from balancing_ros.optimizers.counterweight_lp import Fitness, Infeasible, LpSolution
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.scalarisation import Scalarisation
from balancing_ros.optimizers.settings import MethodSpec, RunSettings, RunShape, as_float
from balancing_ros.service.bounds import LowerBound
from balancing_ros.service.refusals import ErrorCode, Refused


class NotExact(Refused, ValueError):
    """A problem ``exact`` cannot solve exactly (code INVALID_REQUEST)."""

    def __init__(self, message: str) -> None:
        super().__init__(ErrorCode.INVALID_REQUEST, message)


def static_basis(model: BalancingModel) -> CounterweightBasis:
    """The model's static torque basis, or NotExact saying why there is none."""
    if has_springs(model):
        raise NotExact("exact solves counterweight problems; this model has springs")
    try:
        basis = basis_of(model)
    except ValueError as exc:
        raise NotExact(f"exact cannot use this model: {exc}") from None
    if basis is None:
        raise NotExact(
            f"exact needs a counterweight model evaluated in this process; {model.name!r} "
            "does not expose its counterweight basis (a remote evaluator or another model)"
        )
    if not basis.static:
        raise NotExact(
            "exact solves static problems; this model has a speed profile (max_speed or "
            "max_acceleration above 0), whose m s^2 terms make the problem non-linear"
        )
    if any(len(group) != 1 for group in basis.groups):
        raise NotExact(
            "exact minimises torques; this model has reaction-force objectives (norms of "
            "force vectors), which a linear programme cannot hold"
        )
    return basis


def check_problem(model: BalancingModel, scalarisation: Mapping[str, Any]) -> None:
    """Refuse (NotExact) what a linear programme cannot solve exactly."""
    static_basis(model)
    criterion = scalarisation.get("criterion")
    if criterion is not None and criterion != "minmax":
        raise NotExact(f"exact solves the weighted min-max (criterion 'minmax'), not {criterion!r}")


def exact_ideal(model: BalancingModel) -> np.ndarray:
    """Each objective's exact minimum (max |torque| of its optimal design), (k,); NotExact when
    one is 0 (to the programme's tolerance of the unbalanced torque)."""
    basis = static_basis(model)
    values = np.array(
        [_solve(basis, Fitness(objective=i)).objectives[i] for i in range(len(basis.groups))]
    )
    unbalanced = np.abs(basis.loads[:, [g[0] for g in basis.groups], 0]).max(axis=0)
    zero = values <= counterweight_lp.TOL * np.maximum(unbalanced, 1.0)
    if np.any(zero):
        zero = [model.objective_names[i] for i in np.flatnonzero(zero)]
        raise NotExact(
            f"{', '.join(zero)} can be balanced exactly (minimum 0), so the relative "
            "criterion has no ideal; give the ideal as numbers"
        )
    return values


def _solve(basis: CounterweightBasis, fitness: Fitness, cap: float | None = None) -> LpSolution:
    try:
        return counterweight_lp.solve(basis, fitness, cap)
    except Infeasible as exc:
        raise NotExact(str(exc)) from None


def _fitness(problem: Problem) -> Fitness:
    s = problem.fitness_of
    if not isinstance(s, Scalarisation):
        raise NotExact("exact needs a fitness built from the model's objectives")
    if s.objective_index is not None:
        return Fitness(objective=s.objective_index)
    if s.criterion != "minmax":
        raise NotExact(
            f"exact solves the weighted min-max (criterion 'minmax'), not {s.criterion!r}"
        )
    return Fitness(criterion="minmax", weights=s.weights, ideal=s.ideal)


def _check_ideal(basis: CounterweightBasis, fitness: Fitness, problem: Problem) -> None:
    """Refuse an ideal above an objective's exact minimum (the criterion is then not convex)."""
    if fitness.objective is not None:
        return
    assert fitness.ideal is not None
    for i in fitness.active(len(basis.groups)):
        lowest = _solve(basis, Fitness(objective=i)).objectives[i]
        if fitness.ideal[i] > lowest * (1 + 1e-9) + 1e-12:
            raise NotExact(
                f"the ideal {fitness.ideal[i]:.6g} of {problem.model.objective_names[i]} is above "
                f"its exact minimum {lowest:.6g}: |f0 - f| is then not convex and exact cannot "
                "prove an optimum; use ideal 'model' (the exact minima) or values at or below them"
            )


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Solve the programme, evaluate its design once, report generation 0 (see the module)."""
    basis = static_basis(problem.model)
    fitness = _fitness(problem)
    _check_ideal(basis, fitness, problem)
    solution = _solve(basis, fitness, settings.options["max_added_mass"])
    batch = problem.evaluate(solution.design[None, :])
    progress.report(0, batch.fitness)
    return progress.result(
        Status.CONVERGED if solution.optimal else Status.GENERATIONS,
        bound=LowerBound(min(solution.dual_bound, solution.value), "lp"),
        lp_status=solution.status,
        lp_value=solution.value,
        lp_dual_bound=solution.dual_bound,
        lp_optimal=solution.optimal,
        lp_rounds=solution.rounds,
        lp_points=solution.points,
        lp_violation=solution.violation,
    )


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """``max_added_mass``: None or kg >= 0."""
    out = dict(options)
    if out["max_added_mass"] is not None:
        out["max_added_mass"] = as_float("max_added_mass", out["max_added_mass"], 0.0, 1e9)
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """The basis (points x load components x design quantities) and its loads at a solution,
    a few copies."""
    quantities = 1 + 3 * max(1, shape.variables // 2)
    return {"counterweight basis": shape.points * shape.loads * (quantities + 4) * 8 * 4}


SPEC = MethodSpec(
    run=run,
    options={"max_added_mass": None},
    min_population=1,
    default_population=lambda n_variables: 1,
    default_generations=1,
    check_options=check_options,
    memory=memory,
    general=False,
    check_problem=check_problem,
    ideal=exact_ideal,
)
