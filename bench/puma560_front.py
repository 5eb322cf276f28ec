"""PUMA-560: the whole Pareto front at 10,000 evaluations against the limit front.

The limit front is computed here: every design of a dense grid of G^4 designs (G values per
variable, bounds included), its non-dominated designs, then rounds of local refinement: each
non-dominated design (at most ``--refine-cap`` of them per round, drawn with seed 0) and its
3^4 - 1 neighbours at +-h per variable in the unit cube, h = half the grid step and halved every
round, the front taken again after each round. Its hypervolume grows with every round (the front
is a 3-dimensional set in 4 objectives, so a finite set only approaches it); the ratios below are
against the last round, a lower bound of the true limit, and the growth per round is printed.

Methods at the same budget and seeds: ``nsga2`` (its final population of 100, the baseline)
and ``pareto`` (NSGA-II with population 100 and a repair snapping variables near a bound onto
it, keeping every non-dominated design evaluated).
Hypervolumes against ``REFERENCE_POINTS["puma560"]`` = (250, 50, 1000, 500) (the dominated
fraction of that box). Writes the ``front`` section of docs/results.md unless ``--no-write``.

Run: ``python bench/puma560_front.py [--steps 20 1] [--grid 24] [--rounds 2] [--refine-cap 5000]
[--seeds 3] [--evaluations 10000] [--no-write]``.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
from pymoo import __version__ as pymoo_version
from pymoo.util.nds.non_dominated_sorting import find_non_dominated

from balancing_dev.results_md import write_section
from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import minimize
from balancing_ros.optimizers.nsga2 import REFERENCE_POINTS, hypervolume

REFERENCE = REFERENCE_POINTS["puma560"]
METHODS = {"nsga2": {"population_size": 100}, "pareto": {}}
CHUNK = 50_000


def evaluate(model: BalancingModel, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-cube designs U (n, 4), clipped, and their objectives, in chunks."""
    U = np.clip(U, 0.0, 1.0)
    X = model.lower_bounds + U * (model.upper_bounds - model.lower_bounds)
    F = np.vstack([model.evaluate(X[i : i + CHUNK]).objectives for i in range(0, len(X), CHUNK)])
    return U, F


def nondominated(U: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    front = find_non_dominated(F)
    return U[front], F[front]


def limit_front(
    model: BalancingModel, grid: int, rounds: int, cap: int
) -> tuple[np.ndarray, list[tuple[str, int, int, float]]]:
    """The limit front's objectives and per stage (name, designs evaluated, front size, HV)."""
    axis = np.linspace(0.0, 1.0, grid)
    U = np.array(np.meshgrid(*[axis] * 4, indexing="ij")).reshape(4, -1).T
    U, F = evaluate(model, U)
    evaluated = len(U)
    U, F = nondominated(U, F)
    stages = [(f"grid {grid}^4", evaluated, len(F), hypervolume(F, REFERENCE))]
    offsets = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=4)))
    offsets = offsets[np.any(offsets != 0.0, axis=1)]
    rng = np.random.default_rng(0)
    h = 0.5 / (grid - 1)
    for k in range(rounds):
        parents = U if len(U) <= cap else U[rng.choice(len(U), cap, replace=False)]
        Uc, Fc = evaluate(model, (parents[:, None, :] + h * offsets[None]).reshape(-1, 4))
        evaluated += len(Uc)
        U, F = nondominated(np.vstack([U, Uc]), np.vstack([F, Fc]))
        stages.append((f"refinement {k + 1} (h = {h:.4g})", evaluated, len(F),
                       hypervolume(F, REFERENCE)))  # fmt: skip
        h *= 0.5
    return F, stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+", default=[20.0, 1.0])
    parser.add_argument("--grid", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--refine-cap", type=int, default=5000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    parts = []
    verdicts = []
    for step in args.steps:
        model = get_model("puma560", step_deg=step)
        t = time.perf_counter()
        _, stages = limit_front(model, args.grid, args.rounds, args.refine_cap)
        limit_seconds = time.perf_counter() - t
        limit = stages[-1][3]
        lines = [
            f"### {step:g}-degree grid\n",
            f"Limit front ({limit_seconds:.0f} s):\n",
            "| stage | designs evaluated | front size | hypervolume | / grid |",
            "|---|---:|---:|---:|---:|",
        ]
        lines += [f"| {name} | {n:,} | {size:,} | {hv:.5f} | {hv / stages[0][3]:.4f} |"
                  for name, n, size, hv in stages]  # fmt: skip
        lines += [
            "",
            f"Methods at {args.evaluations:,} evaluations, seeds 0-{args.seeds - 1}:\n",
            "| method | seed | front size | hypervolume | / limit | / grid | s/run |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        worst = {}
        for method, options in METHODS.items():
            for seed in range(args.seeds):
                t = time.perf_counter()
                result = minimize(
                    model, method, seed=seed, max_evaluations=args.evaluations, **options
                )
                seconds = time.perf_counter() - t
                hv = result.front.hypervolume
                worst[method] = min(worst.get(method, np.inf), hv / limit)
                lines.append(
                    f"| `{method}` | {seed} | {len(result.front.x):,} | {hv:.5f} | "
                    f"{hv / limit:.4f} | {hv / stages[0][3]:.4f} | {seconds:.2f} |"
                )
                print(lines[-1], flush=True)
        verdicts.append(f"{step:g}-degree grid: worst `pareto` seed {worst['pareto']:.4f} of the "
                        f"limit ({'met' if worst['pareto'] >= 0.995 else 'not met'}), `nsga2` "
                        f"{worst['nsga2']:.4f}")  # fmt: skip
        parts.append("\n".join(lines))
        print(parts[-1], flush=True)
    elapsed = time.perf_counter() - start
    flags = f"--steps {' '.join(f'{s:g}' for s in args.steps)} --grid {args.grid} --rounds " \
        f"{args.rounds} --refine-cap {args.refine_cap} --seeds {args.seeds}"  # fmt: skip
    text = f"""## PUMA-560: the whole front against the limit front

Written by `python bench/puma560_front.py {flags}` ({elapsed:.0f} s, one process, pymoo
{pymoo_version}). Hypervolume of the objectives divided by (250, 50, 1000, 500), against
(1, 1, 1, 1). The limit front: a {args.grid}^4 grid of designs, then {args.rounds} round(s) of
local refinement (each non-dominated design, at most {args.refine_cap:,} per round, and its 80
neighbours at +-h in the unit cube). Its hypervolume still grows with every round, so "/ limit"
is against a lower bound of the true limit: a finite set only approaches a 3-dimensional front.

{chr(10).join(parts)}

Target (`pareto` at least 0.995 of the limit front on every seed): {"; ".join(verdicts)}.
"""
    if not args.no_write:
        write_section("front", text)
    print(text)


if __name__ == "__main__":
    main()
