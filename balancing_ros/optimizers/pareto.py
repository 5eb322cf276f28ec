"""``pareto``: the whole Pareto front of a multi-objective model within a budget.

NSGA-II (pymoo, as ``nsga2``: SBX, polynomial mutation, rank and crowding survival) with an
archive: every design the run evaluates goes into a ``ParetoArchive``, and the result's
``front`` is that archive, every non-dominated feasible design evaluated, with its hypervolume
and per weight vector picks as for ``nsga2`` (options ``reference_point``, ``pick_weights``).
The final population of 50 (the default) holds only a small part of it: on the second seed's
arm at 10,000 evaluations the archive has about 2,700 designs. 50 designs per generation spread
the archive better than 20, 30, 100 or 300 (measured on seeds 0-2, 20-degree grid), and a
refinement phase of random steps around archive members lowered the hypervolume at the same
budget. ``x``, ``fun`` are the best design under the run's fitness, as for every method. On a
one-objective model it is ``nsga2`` on the fitness, without a front.
"""

from __future__ import annotations

from pymoo.algorithms.moo.nsga2 import NSGA2

from balancing_ros.optimizers import nsga2
from balancing_ros.optimizers.archive import ParetoArchive
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.pymoo_support import PymooAdapter, run_pymoo
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import MethodSpec, RunSettings


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run NSGA-II with the archive (see the module docstring)."""
    multi = problem.n_objectives > 1
    if multi:
        problem.archive = ParetoArchive(problem.n_variables, problem.n_objectives)
    run_pymoo(
        NSGA2(pop_size=settings.population_size),
        PymooAdapter(problem, multi_objective=multi),
        seed=settings.seed,
        generations=settings.generations,
        progress=progress,
    )
    if not multi:
        return progress.result(Status.GENERATIONS)
    archive = problem.archive
    assert archive is not None  # set by this run
    front = nsga2.front_of(problem, settings.options, archive.x, archive.objectives)
    return progress.result(Status.GENERATIONS, front=front)


SPEC = MethodSpec(
    run=run,
    options={"reference_point": None, "pick_weights": None},
    min_population=4,
    default_population=lambda n_variables: 50,
    default_generations=199,
    check_options=nsga2.check_options,
)
