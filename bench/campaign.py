"""A 60-run campaign through ROS on 1 and on 2 optimiser nodes, beside the in-process sweep.

The campaign: APR 20, TLBO, cases 1-3 x seeds 0-19 at the paper's 10,000 evaluations. It runs
through ``balancing-campaign --launch N`` (N optimiser nodes, the model node and the recorder
on a private domain; every run recorded and its bag checked) for N = 1 and 2, and in this
process's worker pool (``multiprocessing.Pool`` of 1 and 2 processes, as the benchmark sweeps
do). Times exclude start-up: the campaign's from its first goal to its last row, the pool's
from ``map`` to its return. The same seeds must give the same best fitness everywhere.

Run: ``python bench/campaign.py [--seeds 20] [--evaluations 10000] [--repeats 1]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

from results_md import write_section
from through_ros import run_campaign

from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize

CASES = (1, 2, 3)


def one_run(task: tuple[int, int, int]) -> float:
    case, seed, budget = task
    return float(
        minimize(get_model("apr20", case=case), "tlbo", seed=seed, max_evaluations=budget).fun
    )


def in_process(tasks: list[tuple[int, int, int]], workers: int) -> tuple[list[float], float]:
    with multiprocessing.Pool(workers) as pool:
        pool.map(one_run, tasks[:workers])  # warm the workers (imports, models)
        start = time.perf_counter()
        values = pool.map(one_run, tasks, chunksize=1)
        return values, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument(
        "--repeats", type=int, default=1, help="measure each setting N times (best kept)"
    )
    args = parser.parse_args()
    tasks = [(case, seed, args.evaluations) for case in CASES for seed in range(args.seeds)]
    document = {"sweeps": [{
        "models": {"apr20": {"cases": list(CASES)}}, "algorithms": ["tlbo"],
        "seeds": {"first": 0, "count": args.seeds}, "budget": {"max_evaluations": args.evaluations},
    }]}  # fmt: skip
    load_before = os.getloadavg()
    times: dict[str, float] = {}
    identical: dict[str, int] = {}
    bags: dict[str, str] = {}
    reference: list[float] = []
    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp:
        for repeat in range(args.repeats):
            for workers in (1, 2):
                values, seconds = in_process(tasks, workers)
                key = f"in-process, {workers} worker{'s' * (workers > 1)}"
                times[key] = min(times.get(key, float("inf")), seconds)
                reference = reference or values
                identical[key] = sum(a == b for a, b in zip(values, reference, strict=True))
                print(f"{key}: {seconds:.2f} s", flush=True)
            for nodes in (1, 2):
                rows, seconds = run_campaign(document, nodes, Path(tmp) / f"r{repeat}-n{nodes}")
                key = f"ROS, {nodes} optimiser node{'s' * (nodes > 1)}"
                times[key] = min(times.get(key, float("inf")), seconds)
                by_task = {
                    (int(r["case"]), int(r["seed"])): float(r["best_fitness"])
                    for r in rows
                    if r["status"] == "succeeded"
                }
                identical[key] = sum(
                    by_task.get((c, s)) == v for (c, s, _), v in zip(tasks, reference, strict=True)
                )
                complete = sum(r["bag_check"] == "complete" for r in rows)
                bags[key] = f"{complete}/{len(rows)}"
                print(f"{key}: {seconds:.2f} s, bags complete {bags[key]}", flush=True)
    load_after = os.getloadavg()
    n = len(tasks)
    lines = [f"| setting | s for {n} runs | runs/s | same best fitness as in-process | bags complete |",
             "|---|---|---|---|---|"]  # fmt: skip
    for key, seconds in times.items():
        lines.append(
            f"| {key} | {seconds:.2f} | {n / seconds:.2f} | {identical[key]}/{n} | {bags.get(key, '-')} |"
        )
    ros1, ros2 = times["ROS, 1 optimiser node"], times["ROS, 2 optimiser nodes"]
    pool1, pool2 = times["in-process, 1 worker"], times["in-process, 2 workers"]
    text = f"""## Campaigns through ROS (`bench/campaign.py`)

Written by `python bench/campaign.py --seeds {args.seeds} --evaluations {args.evaluations}
--repeats {args.repeats}`: {n} runs (APR 20, TLBO, cases 1-3 x seeds 0-{args.seeds - 1},
{args.evaluations} evaluations) through `balancing-campaign --launch N` (every run recorded,
its bag checked) and in a `multiprocessing.Pool`, times without start-up (best of
{args.repeats}). Load average of the machine (1, 5, 15 min): {", ".join(f"{v:.1f}" for v in load_before)}
before, {", ".join(f"{v:.1f}" for v in load_after)} after, on {os.cpu_count()} cores: the cores were
shared with other work, so the speed-ups are what a loaded machine gives, not what 2 free
cores give.

{chr(10).join(lines)}

- two optimiser nodes against one: **{ros1 / ros2:.2f}x** (target on 2 free cores: >= 1.8x);
  two pool workers against one: {pool1 / pool2:.2f}x, on the same machine in the same minutes.
- ROS against in-process: {ros1 / pool1:.2f}x the time on one node / one worker, {ros2 / pool2:.2f}x
  on two.
"""
    write_section("campaign", text)
    print(text)


if __name__ == "__main__":
    main()
