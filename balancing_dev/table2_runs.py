"""Table 2's runs (the first seed, APR 20): one (case, method, seed, budget) run in process, and
the same runs through ROS with balancing-campaign. Used by bench/reproduce_table2.py and the
tests."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from balancing_dev.through_ros import bag_history, run_campaign
from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize


@dataclass(frozen=True)
class Run:
    case: int
    method: str
    seed: int
    fav: float
    feasible: bool
    nfev: int
    seconds: float
    history_nfev: np.ndarray
    history_fav: np.ndarray


def run_one(task: tuple[int, str, int, int]) -> Run:
    """One (case, method, seed, budget) run; history fav is nan before a feasible design."""
    case, method, seed, budget = task
    model = get_model("apr20", case=case)
    start = time.perf_counter()
    result = minimize(model, method, seed=seed, max_evaluations=budget)
    seconds = time.perf_counter() - start
    h = result.history
    fav = np.where(h.violation <= 0.0, h.fun, np.nan)
    return Run(case, method, seed, float(result.fun), bool(result.success), int(result.nfev),
               seconds, h.nfev.copy(), fav)  # fmt: skip


def campaign_document(tasks: list[tuple[int, str, int, int]]) -> dict:
    """The campaign file of a list of (case, method, seed, budget) runs (explicit rows)."""
    rows = [{"model": "apr20", "case": case, "algorithm": method, "seed": seed,
             "max_evaluations": budget} for case, method, seed, budget in tasks]  # fmt: skip
    return {"runs": rows}


def run_through_ros(
    tasks: list[tuple[int, str, int, int]], nodes: int, folder: Path
) -> tuple[list[Run], list[dict[str, str]]]:
    """The runs through balancing-campaign on ``nodes`` optimiser nodes, and the campaign's rows."""
    rows, _ = run_campaign(campaign_document(tasks), nodes, folder)
    failed = [r for r in rows if r["status"] != "succeeded"]
    if failed:
        raise RuntimeError(f"{len(failed)} runs failed through ROS, first: {failed[0]}")
    runs = []
    for row in rows:
        nfev, fun, violation = (np.asarray(v) for v in bag_history(row["bag"]))
        fav = np.where(violation <= 0.0, fun, np.nan)
        runs.append(Run(int(row["case"]), row["algorithm"], int(row["seed"]),
                        float(row["best_fitness"]), float(row["best_violation"]) <= 0.0,
                        int(row["evaluations"]), float(row["wall_time"]), nfev, fav))  # fmt: skip
    return runs, rows
