"""NSGA-II: pymoo's ``NSGA2`` (SBX, polynomial mutation, rank and crowding survival),
feasibility-first constraints.

On a one-objective model it minimises the fitness. On several objectives it
works on the raw objectives and the result gains ``front``, a ``ParetoFront`` of the final
population's non-dominated feasible designs with

- its hypervolume: objectives divided by the reference point, against (1, ..., 1), i.e. the
  dominated fraction of the box [0, reference]. The reference is the one the model's registry
  entry declares (``REFERENCE_POINTS``; for the second seed's arm one above every value of its
  Table 1), option ``reference_point`` overrides it, none: no hypervolume;
- per weight vector (option ``pick_weights``, default the front weights the model's registry
  entry declares, e.g. Table 1's 15, else the run's
  weights) the member minimising the run's criterion with the run's ideal vector.

``x``, ``fun`` stay the best design evaluated under the run's fitness (as for every method).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.models.registry import REGISTRY, published_front_weights, reference_points
from balancing_ros.optimizers import minmax
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.pymoo_support import pymoo_memory
from balancing_ros.optimizers.result import OptimizeResult, ParetoFront, Status
from balancing_ros.optimizers.scalarisation import Scalarisation
from balancing_ros.optimizers.settings import MethodSpec, RunSettings, RunShape

REFERENCE_POINTS: dict[str, np.ndarray] = reference_points()
"""Model name -> the hypervolume reference point its registry entry declares."""


def table1_weights() -> np.ndarray:
    """The 15 weight vectors of Table 1 in printed order, shape (15, 4)."""
    return published_front_weights("table1")


def default_pick_weights(model: BalancingModel, run_weights: np.ndarray) -> np.ndarray:
    """The weight vectors a front reports picks for: the model's published ones, else the run's."""
    spec = REGISTRY.get(model.name)
    if spec is not None and spec.front_weights:
        return np.array(next(iter(spec.front_weights.values())), dtype=np.float64)
    return run_weights[None, :]


def hypervolume(objectives: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume of objectives (p, k) / reference (k,) against (1, ..., 1); 0 for no points."""
    from pymoo.indicators.hv import HV  # imported when used

    if len(objectives) == 0:
        return 0.0
    scaled = np.asarray(objectives, dtype=np.float64) / reference
    return float(HV(ref_point=np.ones(len(reference)))(scaled))


def pareto_front(
    x: np.ndarray,
    objectives: np.ndarray,
    weights: np.ndarray,
    criterion: str,
    ideal: np.ndarray,
    reference: np.ndarray | None,
) -> ParetoFront:
    """A ``ParetoFront`` of designs x (p, m) with objectives (p, k), picks per weights (q, k)."""
    values = minmax.criterion_values(objectives[:, None, :], weights[None, :, :], ideal, criterion)
    picks = values.argmin(axis=0) if len(x) else np.zeros(0, dtype=np.int64)
    pick_values = values[picks, np.arange(len(weights))] if len(x) else np.zeros(0)
    return ParetoFront(
        x=x,
        objectives=objectives,
        hypervolume=None if reference is None else hypervolume(objectives, reference),
        reference_point=reference,
        weights=weights,
        criterion=criterion,
        picks=picks,
        pick_values=pick_values,
    )


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run pymoo's NSGA-II (see the module docstring)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    from balancing_ros.optimizers.pymoo_run import PymooAdapter, run_pymoo

    multi = problem.n_objectives > 1
    adapter = PymooAdapter(problem, multi_objective=multi)
    algorithm = NSGA2(pop_size=settings.population_size)
    run_pymoo(
        algorithm,
        adapter,
        seed=settings.seed,
        generations=settings.generations,
        progress=progress,
    )
    if not multi:
        return progress.result(Status.GENERATIONS)
    opt = algorithm.opt
    feasible = opt.get("CV")[:, 0] <= 0.0
    front = front_of(problem, settings.options, opt.get("X")[feasible], opt.get("F")[feasible])
    return progress.result(Status.GENERATIONS, front=front)


def front_of(
    problem: Problem, options: Mapping[str, Any], x: np.ndarray, objectives: np.ndarray
) -> ParetoFront:
    """The ``ParetoFront`` of feasible designs x (p, m) with objectives (p, k) for a run's
    options ``pick_weights`` and ``reference_point`` (see the module docstring)."""
    scalarisation = problem.fitness_of
    assert isinstance(scalarisation, Scalarisation)
    assert scalarisation.weights is not None and scalarisation.ideal is not None
    assert scalarisation.criterion is not None
    if options["pick_weights"] is not None:
        weights = options["pick_weights"]
    else:
        weights = default_pick_weights(problem.model, scalarisation.weights)
    reference = options["reference_point"]
    if reference is None:
        reference = REFERENCE_POINTS.get(problem.model.name)
    return pareto_front(
        x, objectives, weights, scalarisation.criterion, scalarisation.ideal, reference
    )


def pick_count(options: Mapping[str, Any]) -> int:
    """Weight vectors a front reports picks for: the given ones, else at most the largest set a
    model's registry entry declares (or the run's weights)."""
    if options.get("pick_weights") is not None:
        return len(np.atleast_2d(options["pick_weights"]))
    declared = [len(w) for spec in REGISTRY.values() for w in spec.front_weights.values()]
    return max([1, *declared])


def front_memory(shape: RunShape, members: int) -> dict[str, int]:
    """A front of up to ``members`` designs and its picks: the criterion of every member for
    every pick weight vector, (members, weights, objectives) floats and its temporaries."""
    k = shape.objectives
    if k < 2:
        return {}
    return {
        "front": members * (shape.variables + k) * 8 * 2,
        "front picks": members * pick_count(shape.options) * k * 8 * 4,
    }


def memory(shape: RunShape) -> dict[str, int]:
    """pymoo's individuals and pairwise distances (duplicate elimination), the final front."""
    return {**pymoo_memory(shape, True), **front_memory(shape, shape.population)}


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise NSGA-II's options or raise ValueError."""
    out = dict(options)
    k = model.n_objectives
    if out["reference_point"] is not None:
        reference = np.asarray(out["reference_point"], dtype=np.float64)
        if reference.shape != (k,) or not np.all(np.isfinite(reference)) or np.any(reference <= 0):
            raise ValueError(f"reference_point must be {k} finite numbers > 0, got {reference}")
        out["reference_point"] = reference
    if out["pick_weights"] is not None:
        w = np.atleast_2d(np.asarray(out["pick_weights"], dtype=np.float64))
        out["pick_weights"] = np.array([minmax.check_weights(row, k) for row in w])
    return out


SPEC = MethodSpec(
    run=run,
    options={"reference_point": None, "pick_weights": None},
    min_population=4,
    default_population=lambda n_variables: 100,
    default_generations=100,
    check_options=check_options,
    memory=memory,
)
