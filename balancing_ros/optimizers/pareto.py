"""``pareto``: the whole Pareto front of a multi-objective model within a budget.

NSGA-II (pymoo, as ``nsga2``: SBX, polynomial mutation, rank and crowding survival, population
100 by default) with two additions:

- an archive: every design the run evaluates goes into a ``ParetoArchive``, and the result's
  ``front`` is that archive, every non-dominated feasible design evaluated, with its
  hypervolume and per weight vector picks as for ``nsga2`` (options ``reference_point``,
  ``pick_weights``). The final population holds only a small part of it (on the second seed's
  arm at 10,000 evaluations the archive has about 2,700 designs);
- a boundary repair (``pymoo_run.BoundarySnap``): every variable of every new design (the initial
  population and each generation's offspring) that lies within ``snap_distance`` of a bound,
  in the unit cube, is set to that bound with probability ``snap_probability``. SBX and
  polynomial mutation reach a bound only asymptotically, and on the second seed's arm the
  non-dominated designs lie on faces of the design box: every non-dominated design of a 24^4
  grid has a variable at a bound (a counterweight at its largest radius, or none).

Measured on that arm against the limit front of the front benchmark in ``bench/`` (10,000
evaluations, seeds 0-5, hypervolume / limit on the worst seed, mean):

===============================================  ==============  ==============
run                                              20-degree grid  1-degree grid
===============================================  ==============  ==============
population 50, no repair (the previous default)  0.9954, 0.9959  0.9943, 0.9955
population 50, repair                            0.9980, 0.9982  0.9982, 0.9984
population 100, repair (the default)             0.9985, 0.9989  0.9983, 0.9987
===============================================  ==============  ==============

(seeds 6-11, 20 degrees, the default: 0.9983, 0.9987). The repair at probability 0 draws the
same random numbers and gives 0.9938, 0.9950 (population 50) and 0.9944, 0.9949 (100) at 20
degrees: without it the seeds spread as much as the populations differ. With population 50 at
20 degrees, distances 0.15-0.25 with probabilities 0.15-0.35 gave 0.9965-0.9980 on the worst
seed; snapping always (probability 1) within 0.1 gave 0.9940 on seeds 0-2. What lowered the
hypervolume at the same budget (population 50, no repair, seeds 0-2, 20 degrees): random steps
around archive members; a last phase breeding by interpolation or extrapolation between archive
members that are neighbours in objective or design space, the first drawn by sparsity (mean
distance to its 4 nearest in normalised objectives): 0.9945 on the worst seed with 30% of the
budget, less with more; SBX and mutation from archive parents instead of the population
(0.96-0.995). With the repair (population 50, seeds 0-5), Latin-hypercube sampling and SBX
(5, 30) or mutation (10, 40) indexes other than pymoo's (15, 20) changed the worst seed by less
than the seeds spread.

``x``, ``fun`` are the best design under the run's fitness, as for every method. On a
one-objective model it is the same NSGA-II with the repair on the fitness, without a front.
"""

from __future__ import annotations

from typing import Any

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import nsga2
from balancing_ros.optimizers.archive import ParetoArchive, archive_memory
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.pymoo_support import pymoo_memory
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import MethodSpec, RunSettings, RunShape, as_float


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run NSGA-II with the archive and the boundary repair (see the module docstring)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    from balancing_ros.optimizers.pymoo_run import BoundarySnap, PymooAdapter, run_pymoo

    multi = problem.n_objectives > 1
    if multi:
        problem.archive = ParetoArchive(problem.n_variables, problem.n_objectives)
    options = settings.options
    snap = BoundarySnap(options["snap_distance"], options["snap_probability"])
    run_pymoo(
        NSGA2(pop_size=settings.population_size, repair=snap),
        PymooAdapter(problem, multi_objective=multi),
        seed=settings.seed,
        generations=settings.generations,
        progress=progress,
    )
    if not multi:
        return progress.result(Status.GENERATIONS)
    archive = problem.archive
    assert archive is not None  # set by this run
    front = nsga2.front_of(problem, options, archive.x, archive.objectives)
    return progress.result(Status.GENERATIONS, front=front)


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the options (``nsga2``'s and the repair's) or raise ValueError."""
    out = nsga2.check_options(options, model, population_size)
    out["snap_distance"] = as_float("snap_distance", out["snap_distance"], 0.0, 0.5)
    out["snap_probability"] = as_float("snap_probability", out["snap_probability"], 0.0, 1.0)
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """NSGA-II's (individuals, pairwise distances) plus the archive and its front, which can
    hold every design the run evaluates."""
    parts = pymoo_memory(shape, True)
    if shape.objectives > 1:
        evaluated = shape.evaluations()
        parts |= archive_memory(evaluated, shape.population, shape.variables, shape.objectives)
        parts |= nsga2.front_memory(shape, evaluated)
    return parts


SPEC = MethodSpec(
    run=run,
    options={
        "reference_point": None,
        "pick_weights": None,
        "snap_distance": 0.15,
        "snap_probability": 0.25,
    },
    min_population=4,
    default_population=lambda n_variables: 100,
    default_generations=99,
    check_options=check_options,
    memory=memory,
)
