"""Table 1's runs (the second seed, PUMA-560): tasks, budgets, one run in process, and the same
runs through ROS with balancing-campaign. Used by bench/reproduce_table1.py and the tests."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from balancing_dev.through_ros import run_campaign
from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel
from balancing_ros.optimizers import minimize, minimize_objective
from balancing_ros.optimizers.nsga2 import table1_weights

FINE_STEP, GA_STEP = 1.0, 20.0
WEIGHTS = table1_weights()


@dataclass(frozen=True)
class Budget:
    """Budgets of one benchmark run."""

    hybrid_evaluations: int = 10_000
    hybrid_population: int | None = None
    ga_population: int = 100
    ga_generations: int = 50
    nsga2_population: int = 100
    nsga2_generations: int = 99


QUICK = Budget(
    hybrid_evaluations=2000, ga_generations=10, nsga2_population=40, nsga2_generations=24
)


@dataclass(frozen=True)
class Task:
    method: str
    weight_index: int
    seed: int
    budget: Budget
    variant: str
    sweep: bool = False


@dataclass(frozen=True)
class Outcome:
    task: Task
    x: np.ndarray
    nfev: int
    seconds: float
    front_x: np.ndarray | None = None
    front_f: np.ndarray | None = None
    hypervolume: float | None = None
    cpu_seconds: float = 0.0


_MODELS: dict[tuple[float, str], BalancingModel] = {}


def model(step: float, variant: str) -> BalancingModel:
    """The PUMA-560 model on a grid, built once per process."""
    if (step, variant) not in _MODELS:
        _MODELS[step, variant] = get_model("puma560", step_deg=step, variant=variant)
    return _MODELS[step, variant]


def run_task(task: Task) -> Outcome:
    """One optimisation run and its process CPU time (model construction included)."""
    cpu = time.process_time()
    outcome = _run_task(task)
    return replace(outcome, cpu_seconds=time.process_time() - cpu)


def _run_task(task: Task) -> Outcome:
    """One optimisation run; designs are evaluated on the 1-degree grid by the caller."""
    b, w = task.budget, WEIGHTS[task.weight_index]
    start = time.perf_counter()
    if task.method == "nsga2":
        m = model(FINE_STEP, task.variant)
        result = minimize(
            m,
            "nsga2",
            seed=task.seed,
            population_size=b.nsga2_population,
            generations=b.nsga2_generations,
            ideal="table1",
        )
        front = result.front
        seconds = time.perf_counter() - start
        return Outcome(
            task, result.x, result.nfev, seconds, front.x, front.objectives, front.hypervolume
        )
    common: dict[str, Any]
    if task.method == "hybrid":
        m = model(FINE_STEP, task.variant)
        common = {"max_evaluations": b.hybrid_evaluations, "population_size": b.hybrid_population}
    else:
        m = model(GA_STEP, task.variant)
        common = {
            "population_size": b.ga_population,
            "generations": b.ga_generations,
            "sweep": task.sweep,
        }
    if w.max() == 1.0:
        result = minimize_objective(m, int(np.argmax(w)), task.method, seed=task.seed, **common)
    else:
        result = minimize(m, task.method, seed=task.seed, weights=w, ideal="table1", **common)
    return Outcome(task, result.x, result.nfev, time.perf_counter() - start)


def campaign_row(task: Task) -> dict:
    """A campaign file's row for a hybrid or minmax_ga task (what ``run_task`` runs)."""
    b, w = task.budget, WEIGHTS[task.weight_index]
    options: dict[str, object] = {"ideal": "table1"}
    if w.max() == 1.0:
        options = {"objective": int(np.argmax(w))}
    row: dict[str, object] = {"model": "puma560", "algorithm": task.method, "seed": task.seed,
                              "weights": [float(v) for v in w]}  # fmt: skip
    if task.method == "hybrid":
        step = FINE_STEP
        row.update(max_evaluations=b.hybrid_evaluations, population_size=b.hybrid_population or 0)
    else:
        step = GA_STEP
        row.update(population_size=b.ga_population, generations=b.ga_generations)
        options["sweep"] = task.sweep
    row["options"] = options
    row["parameters"] = {"puma560.step_deg": step, "puma560.variant": task.variant}
    return row


def run_through_ros(task_list: list[Task], nodes: int, folder: Path) -> list[Outcome]:
    """hybrid and minmax_ga tasks through balancing-campaign, in the order given."""
    rows, _ = run_campaign({"runs": [campaign_row(t) for t in task_list]}, nodes, folder)
    failed = [r for r in rows if r["status"] != "succeeded"]
    if failed:
        raise RuntimeError(f"{len(failed)} runs failed through ROS, first: {failed[0]}")
    return [
        Outcome(
            task,
            np.array([float(v) for v in row["best_parameters"].split()]),
            int(row["evaluations"]),
            float(row["wall_time"]),
        )
        for task, row in zip(task_list, rows, strict=True)
    ]
