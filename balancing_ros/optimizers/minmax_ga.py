"""The second seed's genetic algorithm for the weighted min-max problem (Coello Coello et al.).

A real-coded GA assembled from pymoo's parts: uniform random initial population, binary
tournament selection (violation first, then fitness), two-point crossover with probability
``crossover_probability``, polynomial mutation of each variable with probability
``mutation_probability``, population 100 and 50 generations by default, no duplicate
elimination, and pymoo's elitist survival of parents plus offspring (the paper does not state its
replacement scheme). The fitness is the run's criterion: with the default "weighted_sum" it is z
of eq. (13) as printed, minimised (the paper maximises 1/z).

``sweep=True`` makes the paper's 81 runs: crossover probability 0.1, 0.2, ..., 0.9 (outer loop)
times mutation probability 0.1, ..., 0.9 (inner loop), each run with the given population and
generations and a seed derived from the run's seed, keeping the best design of all. The budget
is shared by the sweep: the run that reaches it is truncated and later runs are not made.
Generation numbers in the callback continue across the runs.

Extra result fields: crossover_probability and mutation_probability of the run that found the
best design; with the sweep also ``sweep``, an (81, 3) array of (pc, pm, best fitness of that
run), nan for runs not made.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.progress import Progress
from balancing_ros.optimizers.pymoo_support import pymoo_memory
from balancing_ros.optimizers.result import OptimizeResult, Status
from balancing_ros.optimizers.settings import MethodSpec, RunSettings, RunShape, as_bool, as_float

#: The paper's grid of crossover and mutation probabilities.
SWEEP_PROBABILITIES = tuple(round(0.1 * i, 1) for i in range(1, 10))


def make_ga(population_size: int, crossover_probability: float, mutation_probability: float) -> Any:
    """The paper's GA (a pymoo ``GA``) with the given probabilities (see the module docstring)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA, comp_by_cv_and_fitness
    from pymoo.operators.crossover.pntx import TwoPointCrossover
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.sampling.rnd import FloatRandomSampling
    from pymoo.operators.selection.tournament import TournamentSelection

    return GA(
        pop_size=population_size,
        sampling=FloatRandomSampling(),
        selection=TournamentSelection(func_comp=comp_by_cv_and_fitness, pressure=2),
        crossover=TwoPointCrossover(prob=crossover_probability),
        mutation=PM(prob=1.0, prob_var=mutation_probability),
        eliminate_duplicates=False,
    )


def run(problem: Problem, settings: RunSettings, progress: Progress) -> OptimizeResult:
    """Run the GA once, or the 81-run sweep (see the module docstring)."""
    from balancing_ros.optimizers.pymoo_run import PymooAdapter, run_pymoo

    o = settings.options
    if o["sweep"]:
        grid = [(pc, pm) for pc in SWEEP_PROBABILITIES for pm in SWEEP_PROBABILITIES]
        seeds = np.random.SeedSequence(settings.seed).generate_state(len(grid))
    else:
        grid = [(o["crossover_probability"], o["mutation_probability"])]
        seeds = np.array([settings.seed])
    adapter = PymooAdapter(problem)
    table = np.full((len(grid), 3), np.nan)
    table[:, :2] = grid
    best_run = 0
    generation = 0
    for i, ((pc, pm), seed) in enumerate(zip(grid, seeds, strict=True)):
        if problem.exhausted:
            break
        best_before = problem.best_x
        algorithm = make_ga(settings.population_size, pc, pm)
        generation, stop = run_pymoo(
            algorithm,
            adapter,
            seed=int(seed),
            generations=settings.generations,
            progress=progress,
            first_generation=generation if i == 0 else generation + 1,
        )
        F, CV = algorithm.pop.get("F", "CV")
        feasible = CV[:, 0] <= 0.0
        table[i, 2] = F[feasible, 0].min() if feasible.any() else np.inf
        if problem.best_x is not best_before:
            best_run = i
        if stop:
            break
    extra: dict[str, Any] = {
        "crossover_probability": grid[best_run][0],
        "mutation_probability": grid[best_run][1],
    }
    if o["sweep"]:
        extra["sweep"] = table
    return progress.result(Status.GENERATIONS, **extra)


def check_options(
    options: dict[str, Any], model: BalancingModel, population_size: int
) -> dict[str, Any]:
    """Normalise the GA's options or raise ValueError."""
    out = dict(options)
    out["sweep"] = as_bool("sweep", out["sweep"])
    for name in ("crossover_probability", "mutation_probability"):
        out[name] = as_float(name, out[name], 0.0, 1.0)
    return out


def memory(shape: RunShape) -> dict[str, int]:
    """pymoo's individuals of one run at a time (no duplicate elimination) and the sweep's
    table."""
    return {**pymoo_memory(shape, False), "sweep table": len(SWEEP_PROBABILITIES) ** 2 * 3 * 8}


SPEC = MethodSpec(
    run=run,
    options={"sweep": False, "crossover_probability": 0.9, "mutation_probability": 0.1},
    min_population=2,
    default_population=lambda n_variables: 100,
    default_generations=50,
    check_options=check_options,
    memory=memory,
)
