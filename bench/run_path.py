"""Where a run through the optimiser node spends its time: the same run in-process, on a worker
thread beside the node's spinning executor, with the node's reports made and serialized, and
through the node's whole run path with a recorder process taking every report.

One process holds the optimiser node (its executor spinning in a thread, as in its own
process); a real ``balancing-recorder`` records every run. The arms run interleaved, ``--rounds``
times; each arm's time is given against the in-process run of its round (median of the rounds),
with the time the node spent in each step of its run path.

Run: ``python bench/run_path.py [--evaluations 30000] [--rounds 5]`` (PUMA-560, 1-degree grid,
TLBO, Table 1's ideal vector); writes the ``run_path`` section of docs/results.md.
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
import rclpy.node
from builtin_interfaces.msg import Time
from rclpy.executors import MultiThreadedExecutor
from rclpy.serialization import serialize_message

import balancing_ros.nodes.optimizer_node as optimizer_node
import balancing_ros.nodes.report_batches as report_batches
import balancing_ros.nodes.run_topics as run_topics
from balancing_dev.results_md import write_section
from balancing_dev.ros_env import isolated_env, rclpy_context, reserve_domain, start_script, stop
from balancing_ros.service.run_request import RunRequest, settings_for
from balancing_ros.service.runs import execute_run

SPENT: dict[str, float] = collections.defaultdict(float)
CALLS: collections.Counter[str] = collections.Counter()


def timed(name: str, function: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            SPENT[name] += time.perf_counter() - start
            CALLS[name] += 1

    return wrapper


STEPS = {
    "model built and run checked (accept)": (optimizer_node, "accept"),
    "reports made (ReportMaker)": (optimizer_node.ReportMaker, "__call__"),
    "reports published (serialize, archive, batch, ~/generation)": (run_topics.RunTopics, "report"),
    "  of which batches sent to the recorder": (report_batches.ReportBatches, "_send"),
    "result published": (run_topics.RunTopics, "result"),
}


def on_thread(function: Callable[[], object]) -> None:
    worker = threading.Thread(target=function)
    worker.start()
    worker.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=30_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    values = {"model": "puma560", "case_id": 0, "algorithm": "tlbo", "generations": 0,
              "max_evaluations": args.evaluations, "seed": 0, "weights": [0.25] * 4,
              "puma560.step_deg": 1.0}  # fmt: skip

    def request() -> RunRequest:
        return RunRequest(values=values, options={"ideal": "table1"})

    reservation = reserve_domain()
    env = isolated_env(reservation.domain)
    with tempfile.TemporaryDirectory(prefix="run-path-") as folder:
        recorder = start_script(
            "balancing-recorder", ["--ros-args", "-p", f"output_dir:={folder}"], env, None
        )
        try:
            with rclpy_context(env) as context:
                times = measure(context, request, args.rounds)
        finally:
            stop(recorder)
    reservation.release()
    base = times["in-process"]
    runs = args.rounds  # the node's steps are timed in its own arm only
    rows = "\n".join(
        f"| {arm} | {statistics.median(t):.3f} | "
        f"{statistics.median(a / b for a, b in zip(t, base, strict=True)):.3f} |"
        for arm, t in times.items()
    )
    steps = "\n".join(
        f"| {step} | {CALLS[name] / max(runs, 1):.0f} | {SPENT[name] / max(runs, 1) * 1e3:.1f} |"
        for step, (_, name) in STEPS.items()
    )
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    text = f"""## A run through the optimiser node, step by step (`bench/run_path.py`)

Written by `python bench/run_path.py --evaluations {args.evaluations} --rounds {args.rounds}`:
PUMA-560 on the 1-degree grid, TLBO, Table 1's ideal vector, {args.evaluations:,} evaluations
per run, the arms interleaved in {args.rounds} rounds, a real `balancing-recorder` process
recording every run of the node. Load average after the run: {load} on {os.cpu_count()} cores.

| arm | s per run (median) | against in-process (median of the rounds) |
|---|---:|---:|
{rows}

The node's steps in its own arm, per run (mean over its runs):

| step | calls per run | ms per run |
|---|---:|---:|
{steps}
"""
    write_section("run_path", text)
    print(text)


def measure(context: object, request: Callable[[], RunRequest], rounds: int) -> dict[str, list]:
    """Seconds per run of each arm, per round."""
    make = rclpy.node.Node.__init__

    def in_context(self: rclpy.node.Node, name: str, **kwargs: Any) -> None:
        make(self, name, context=context, **kwargs)

    rclpy.node.Node.__init__ = in_context  # type: ignore[method-assign]
    try:
        node = optimizer_node.OptimizerNode()
    finally:
        rclpy.node.Node.__init__ = make  # type: ignore[method-assign]
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    deadline = time.monotonic() + 60
    while node._topics._report_subscribers() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    run = optimizer_node.accept(settings_for(node._settings, request()))
    model, make_report = run.model, optimizer_node.ReportMaker(run, run.model)
    plain = optimizer_node.ReportMaker.__call__
    for module, name in STEPS.values():
        setattr(module, name, timed(name, getattr(module, name)))

    def reported(info: Any) -> None:
        serialize_message(plain(make_report, info, Time()))

    arms: dict[str, Callable[[], object]] = {
        "in-process": lambda: execute_run(run.config, model, seed=0, run_id="a"),
        "worker thread beside the spinning executor": lambda: on_thread(
            lambda: execute_run(run.config, model, seed=0, run_id="b")
        ),
        "+ reports made and serialized": lambda: on_thread(
            lambda: execute_run(run.config, model, seed=0, run_id="c", on_generation=reported)
        ),
        "the node's run path, recorded": lambda: on_thread(
            lambda: node._serve(request, lambda answer: None)
        ),
    }
    arms["in-process"]()
    SPENT.clear()
    CALLS.clear()
    times: dict[str, list] = {arm: [] for arm in arms}
    for round_ in range(rounds):
        for arm, function in arms.items():
            start = time.perf_counter()
            function()
            times[arm].append(time.perf_counter() - start)
        print(round_, {arm: round(t[-1], 2) for arm, t in times.items()}, flush=True)
    executor.shutdown()
    node.destroy_node()
    return times


if __name__ == "__main__":
    main()
