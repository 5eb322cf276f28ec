"""Genetic algorithm: pymoo's ``GA`` (real-coded, SBX crossover, polynomial mutation, binary
tournament by violation then fitness, elitist survival), feasibility-first constraints.

Options: eliminate_duplicates (pymoo's, default True).
"""

from __future__ import annotations

from typing import Any

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.pymoo_support import pymoo_memory
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import MethodSpec, RunSettings, RunShape, as_bool


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run pymoo's GA on the problem's fitness."""
    from pymoo.algorithms.soo.nonconvex.ga import GA

    from balancing_ros.optimizers.pymoo_run import PymooAdapter, run_pymoo

    algorithm = GA(
        pop_size=settings.population_size,
        eliminate_duplicates=settings.options["eliminate_duplicates"],
    )
    run_pymoo(
        algorithm,
        PymooAdapter(problem),
        seed=settings.seed,
        generations=settings.generations,
        progress=progress,
    )
    return progress.result(Status.GENERATIONS)


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the GA's options or raise ValueError."""
    return {
        "eliminate_duplicates": as_bool("eliminate_duplicates", options["eliminate_duplicates"])
    }


def memory(shape: RunShape) -> dict[str, int]:
    """pymoo's individuals, and its pairwise distances with ``eliminate_duplicates``."""
    return pymoo_memory(shape, bool(shape.options.get("eliminate_duplicates", True)))


SPEC = MethodSpec(
    run=run,
    options={"eliminate_duplicates": True},
    min_population=2,
    default_population=lambda n_variables: 100,
    default_generations=100,
    check_options=check_options,
    memory=memory,
)
