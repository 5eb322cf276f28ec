"""60-run campaigns through ROS on 1 and on 2 optimiser nodes, beside the in-process sweep.

Two campaigns of 60 runs: *short* (APR 20, TLBO, cases 1-3 x seeds 0-19, the paper's 10,000
evaluations: a few hundredths of a second per run) and *long* (PUMA-560 on the 1-degree grid,
TLBO, 3 weight vectors of Table 1 x seeds 0-19, 100,000 evaluations, Table 1's ideal vector:
about 2.5 s per run). Each runs through ``balancing-campaign --launch N`` (N optimiser
nodes, the model node and the recorder on a private domain; every run recorded and its bag
checked) for N = 1 and 2, and in a ``multiprocessing.Pool`` of 1 and 2 processes (as the
benchmark sweeps do). Times exclude start-up: the campaign's from its first goal to its last
row, the pool's from ``map`` to its return. The same seeds must give the same best fitness.

With ``--hosts``: four optimiser nodes on two hosts (two per host) against the same four on one
host, hosts being network namespaces on one bridge (balancing_dev/hosts.py; root), the recorder
on a third and the campaign on a fourth, 40 short runs (APR 20, TLBO, cases 1-2 x seeds 0-19,
10,000 evaluations); the campaign's time from its first goal to its last row, best of
``--repeats``, every bag checked. The namespaces share the machine's cores: the ratio is what
spreading the nodes over hosts costs or saves in DDS traffic, not more computing.

Run: ``python bench/campaign.py [--seeds 20] [--repeats 2] [--campaigns short long] [--hosts]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import yaml

from balancing_dev.results_md import write_section
from balancing_dev.through_ros import run_campaign
from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize

EVALUATIONS = {"short": 10_000, "long": 100_000}  # per run
CASES = (1, 2, 3)
WEIGHTS = ((0.25, 0.25, 0.25, 0.25), (0.4, 0.3, 0.2, 0.1), (0.1, 0.2, 0.3, 0.4))
STEP_DEG = 1.0
NAN = float("nan")
RATIOS: dict[int, list[float]] = {}  # nodes (= workers) -> ROS / in-process of each round


def tasks(campaign: str, seeds: int) -> list[tuple]:
    budget = EVALUATIONS[campaign]
    if campaign == "short":
        return [("apr20", case, None, seed, budget) for case in CASES for seed in range(seeds)]
    return [("puma560", 0, w, seed, budget) for w in WEIGHTS for seed in range(seeds)]


def document(campaign: str, seeds: int) -> dict:
    """The campaign file: the runs of ``tasks`` in the same order."""
    common = {"algorithms": ["tlbo"], "seeds": {"first": 0, "count": seeds},
              "budget": {"max_evaluations": EVALUATIONS[campaign]}}  # fmt: skip
    if campaign == "short":
        return {"sweeps": [{"models": {"apr20": {"cases": list(CASES)}}, **common}]}
    long = {
        "models": {"puma560": {"weights": [list(w) for w in WEIGHTS]}},
        "algorithms": [{"name": "tlbo", "options": {"ideal": "table1"}}],
        "parameters": {"puma560.step_deg": STEP_DEG},
    }
    return {"sweeps": [{**common, **long}]}


def one_run(task: tuple) -> float:
    model, case, weights, seed, budget = task
    if model == "apr20":
        m, extra = get_model("apr20", case=case), {}
    else:
        m, extra = get_model("puma560", step_deg=STEP_DEG), {"weights": weights, "ideal": "table1"}
    return float(minimize(m, "tlbo", seed=seed, max_evaluations=budget, **extra).fun)


def in_process(todo: list[tuple], workers: int) -> tuple[list[float], float]:
    with multiprocessing.Pool(workers) as pool:
        pool.map(one_run, todo[:workers])  # warm the workers (imports, models)
        start = time.perf_counter()
        values = pool.map(one_run, todo, chunksize=1)
        return values, time.perf_counter() - start


def measure(campaign: str, seeds: int, repeats: int, folder: Path) -> dict[str, tuple]:
    """Per setting, of its fastest repeat: (seconds, runs with the in-process fitness, bags,
    seconds inside the runs: the nodes' own wall time of each run, summed; NaN in-process)."""
    todo = tasks(campaign, seeds)
    RATIOS.clear()
    reference: list[float] = []
    results: dict[str, tuple] = {}

    def keep(key: str, measured: tuple) -> None:
        if key not in results or measured[0] < results[key][0]:
            results[key] = measured
        print(f"{campaign} {key}: {measured[0]:.2f} s, bags complete {measured[2]}", flush=True)

    def pool(workers: int) -> float:
        nonlocal reference
        values, seconds = in_process(todo, workers)
        reference = reference or values
        same = sum(a == b for a, b in zip(values, reference, strict=True))
        keep(f"in-process, {workers} worker{'s' * (workers > 1)}", (seconds, same, "-", NAN))
        return seconds

    def through_ros(nodes: int, repeat: int) -> float:
        out = folder / f"{campaign}-r{repeat}-n{nodes}"
        rows, seconds = run_campaign(document(campaign, seeds), nodes, out)
        fitness = [float(r["best_fitness"]) if r["status"] == "succeeded" else None
                   for r in rows]  # fmt: skip
        same = sum(a == b for a, b in zip(fitness, reference, strict=True))
        bags = f"{sum(r['bag_check'] == 'complete' for r in rows)}/{len(rows)}"
        inside = sum(float(r["wall_time"] or "nan") for r in rows)
        keep(f"ROS, {nodes} optimiser node{'s' * (nodes > 1)}", (seconds, same, bags, inside))
        return seconds

    pool(1)  # the reference fitness comes first
    for repeat in range(repeats):
        for n in (1, 2):
            # side by side: each pair runs back to back, in alternating order (ABBA), so a
            # load that drifts over minutes weighs on both arms alike
            if repeat % 2 == 0:
                local, ros = pool(n), through_ros(n, repeat)
            else:
                ros, local = through_ros(n, repeat), pool(n)
            RATIOS.setdefault(n, []).append(ros / local)
            print(f"{campaign} round {repeat}, {n}: ROS / in-process {ros / local:.3f}", flush=True)
    return results


def table(campaign: str, results: dict[str, tuple], n: int) -> str:
    lines = [
        f"| {campaign} campaign | s for {n} runs | runs/s | same best fitness as in-process "
        "| bags complete | s inside the runs |",
        "|---|---|---|---|---|---|",
    ]
    for key, (seconds, same, bags, inside) in results.items():
        lines.append(f"| {key} | {seconds:.2f} | {n / seconds:.2f} | {same}/{n} | {bags} | "
                     + ("-" if inside != inside else f"{inside:.2f}") + " |")  # fmt: skip
    ros1, ros2 = results["ROS, 1 optimiser node"][0], results["ROS, 2 optimiser nodes"][0]
    pool1, pool2 = results["in-process, 1 worker"][0], results["in-process, 2 workers"][0]
    inside1 = results["ROS, 1 optimiser node"][3]
    lines += [
        "",
        f"- two optimiser nodes against one: **{ros1 / ros2:.2f}x**; two pool workers against "
        f"one: {pool1 / pool2:.2f}x (same machine, same minutes).",
        f"- ROS against in-process, each round's pair run back to back (median of the rounds; "
        f"each round): **{statistics.median(RATIOS[1]):.2f}x** on one node / one worker "
        f"({', '.join(f'{r:.2f}' for r in RATIOS[1])}), {statistics.median(RATIOS[2]):.2f}x on "
        f"two ({', '.join(f'{r:.2f}' for r in RATIOS[2])}); best times: {ros1 / pool1:.2f}x and "
        f"{ros2 / pool2:.2f}x, {(ros1 - pool1) / n * 1000:.0f} ms more per run on one node.",
        f"- where those ms go on one node: {(inside1 - pool1) / n * 1000:.0f} ms per run inside "
        "the runs (the node's own wall time of each run against the in-process runs': its "
        "reports, their publishing and recording beside the run), "
        f"{(ros1 - inside1) / n * 1000:.0f} ms between them (goal, model, result, bag check).",
    ]
    return "\n".join(lines)


HOST_RUNS = {"sweeps": [{"models": {"apr20": {"cases": [1, 2]}}, "algorithms": ["tlbo"],
                          "seeds": {"first": 0, "count": 20},
                          "budget": {"max_evaluations": 10_000}}]}  # fmt: skip
HOST_LAYOUTS = {"two hosts": ("b", "b", "c", "c"), "one host": ("b", "b", "b", "b")}


def across_hosts(folder: Path, layout: tuple[str, ...]) -> tuple[float, str]:
    """The 40 runs on optimiser nodes on the hosts of ``layout``: (seconds, bags complete)."""
    import csv

    from balancing_dev.hosts import HostProcesses, made_hosts
    from balancing_dev.processes import entry_point
    from balancing_dev.ros_env import isolated_env, reserve_domain

    names = [f"opt_{i}" for i in range(len(layout))]
    topics = ",".join(f"/{n}/{t}" for n in names for t in ("generation", "result"))
    folder.mkdir(parents=True)
    spec = folder / "spec.yaml"
    spec.write_text(yaml.safe_dump(HOST_RUNS))
    with reserve_domain() as reservation, made_hosts(("a", "b", "c", "d")) as hosts:
        procs = HostProcesses(hosts, hosts.env(isolated_env(reservation.domain)), folder)
        try:
            procs.on("a", "balancing-recorder", "--ros-args", "-p", f"output_dir:={folder}/bags",
                     "-p", "create_output_dir:=true", "-p", f"topics:=[{topics}]")  # fmt: skip
            for host, name in zip(layout, names, strict=True):
                procs.on(host, "balancing-optimizer-node", "--ros-args", "-r", f"__node:={name}",
                         "-p", "min_subscribers:=1")  # fmt: skip
            out = folder / "campaign"
            campaign = hosts.popen(
                "d",
                [entry_point("balancing-campaign"), str(spec), "--optimizers",
                 *(f"/{n}" for n in names), "--bags", str(folder / "bags"), "--output-dir",
                 str(out), "--wait", "120"],
                env=procs.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            )  # fmt: skip
            output, _ = campaign.communicate(timeout=1800)
        finally:
            procs.stop_all()
    found = re.search(r"^(\d+) runs in ([0-9.]+) s on (\d+) nodes$", output, re.M)
    if campaign.returncode != 0 or found is None:
        raise RuntimeError(f"the campaign failed ({campaign.returncode}):\n{output}")
    with (out / "campaign.csv").open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    bags = f"{sum(r['bag_check'] == 'complete' for r in rows)}/{len(rows)}"
    return float(found.group(2)), bags


def hosts_section(repeats: int, folder: Path) -> str:
    best: dict[str, tuple[float, str]] = {}
    for repeat in range(repeats):
        for key, layout in HOST_LAYOUTS.items():
            seconds, bags = across_hosts(
                folder / f"hosts-r{repeat}-{key.replace(' ', '_')}", layout
            )
            print(f"hosts {key}: {seconds:.2f} s, bags complete {bags}", flush=True)
            if key not in best or seconds < best[key][0]:
                best[key] = (seconds, bags)
    lines = ["| four optimiser nodes on | s for 40 runs | runs/s | bags complete |",
             "|---|---|---|---|"]  # fmt: skip
    for key, (seconds, bags) in best.items():
        lines.append(f"| {key} | {seconds:.2f} | {40 / seconds:.2f} | {bags} |")
    ratio = best["one host"][0] / best["two hosts"][0]
    lines += ["", f"- one host's time over two hosts': **{ratio:.2f}** (above 1: two are faster)."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds per group (3 groups)")
    parser.add_argument("--repeats", type=int, default=2, help="rounds (best times, median ratios)")
    parser.add_argument(
        "--campaigns", nargs="+", default=["short", "long"], choices=["short", "long"]
    )
    parser.add_argument(
        "--hosts",
        action="store_true",
        help="instead: 40 runs on four optimiser nodes on two hosts and on one (root)",
    )
    args = parser.parse_args()
    if args.hosts:
        hosts_main(args.repeats)
        return
    load_before = os.getloadavg()
    sections = []
    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp:
        for campaign in args.campaigns:
            results = measure(campaign, args.seeds, args.repeats, Path(tmp))
            sections.append(table(campaign, results, 3 * args.seeds))
    loads = [", ".join(f"{v:.1f}" for v in load) for load in (load_before, os.getloadavg())]
    body = "\n\n".join(sections)
    text = f"""## Campaigns through ROS (`bench/campaign.py`)

Written by `python bench/campaign.py --seeds {args.seeds} --repeats {args.repeats} --campaigns
{" ".join(args.campaigns)}`: campaigns of {3 * args.seeds} runs through `balancing-campaign
--launch N` (every run recorded, its bag checked) and in a `multiprocessing.Pool`, best time of
{args.repeats} rounds without start-up; in each round the pool and the nodes run back to back
(N = 1, then 2; in alternating order from round to round). *short*: APR 20, TLBO, cases 1-3,
10,000 evaluations (a few hundredths of a second per run); *long*: PUMA-560 on the 1-degree
grid, TLBO, 3 weight vectors, 100,000 evaluations (about 2.5 s per run). Load average of the
machine (1, 5, 15 min): {loads[0]} before, {loads[1]} after, on {os.cpu_count()} cores. The
pool's own speed-up, measured in the same minutes, shows how much of the second core there was.

{body}
"""
    write_section("campaign", text)
    print(text)


def hosts_main(repeats: int) -> None:
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="campaign-hosts-bench-") as tmp:
        body = hosts_section(repeats, Path(tmp))
    loads = [", ".join(f"{v:.1f}" for v in load) for load in (load_before, os.getloadavg())]
    text = f"""## Campaigns across hosts (`bench/campaign.py --hosts`)

Written by `python bench/campaign.py --hosts --repeats {repeats}`: 40 runs (APR 20, TLBO, cases
1-2 x seeds 0-19, 10,000 evaluations) through `balancing-campaign` on four optimiser nodes, two
on each of two hosts or all four on one, the recorder on a third host, the campaign on a fourth
(hosts: network namespaces on one bridge, `balancing_dev/hosts.py`); every run recorded and its
bag checked; best time of {repeats} from the first goal to the last row. The namespaces share
the machine's {os.cpu_count()} cores, so the ratio is the network's part, not more computing.
Load average (1, 5, 15 min): {loads[0]} before, {loads[1]} after.

{body}
"""
    write_section("campaign_hosts", text)
    print(text)


if __name__ == "__main__":
    main()
