"""Throughput: the models in-process, the model node over ROS, a full run through ROS, two nodes.

All figures are measured side by side in one run (timings are medians of repeats, interleaved
where two figures are compared; the machine may be noisy, so compare the ratios):

1. designs/s of both models on a population of 1000 (APR 20 at 4 corners and 21 x 21,
   PUMA-560 at 20 and 1 degrees);
2. the model node's remote evaluation for batches of 1, 50 and 1000 APR 20 designs (one client
   process, many requests, every reply checked), beside the in-process rate for that batch;
3. a full APR 20 TLBO run (50 x 100) through ROS, ``~/start`` until ``~/result`` with the
   recorder on (``System`` + ``OptimizerClient``), against the same run in-process
   (``execute_run``); target: ROS within 2x in-process + 100 ms;
4. a PUMA-560 1-degree population of 10,000 designs on two model nodes (split as the optimiser
   splits it, ``RemoteModel``) against one; target: >= 1.6x.

Prints the results and writes them as the ``throughput`` section of docs/results.md.

    python bench/throughput.py [--repeats 5] [--quick] [--no-write]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from balancing_dev.load import LoadSpec, request_designs, run_load
from balancing_dev.results_md import RESULTS, write_section
from balancing_dev.ros_env import free_domain, isolated_env, start_script, stop
from balancing_ros.models import get_model
from balancing_ros.service.model_service import ModelSettings, build_model

POPULATION = 1000
# PUMA-560 designs split over two model nodes: enough work (about 0.2 s with the numba kernel)
# that the split, not the per-request cost, decides the speed-up
SPLIT_POPULATION = 10_000
MODEL_CASES = (
    ("APR 20, 4 corners", "apr20", {"case": 1}),
    ("APR 20, 21 x 21 grid", "apr20", {"case": 1, "grid": 21}),
    ("PUMA-560, 20 deg", "puma560", {"step_deg": 20.0}),
    ("PUMA-560, 1 deg", "puma560", {"step_deg": 1.0}),
)
SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
CPU_WORK = 3_000_000  # loop iterations of the CPU-bound reference (about 0.1 s)
SETTLE = 1.0  # seconds of quiet before each timed run (the recorder closes the last bag)
REMOTE_BATCHES = {1: 500, 50: 200, 1000: 40}  # designs per request: requests


def population(model: object, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower_bounds, model.upper_bounds, size=(n, model.n_variables))


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of fn over repeats calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        fn()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    align = ["---"] + ["---:"] * (len(header) - 1)
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


# 1. Models in-process --------------------------------------------------------------------------


def model_rates(repeats: int) -> list[str]:
    rows = []
    for label, name, settings in MODEL_CASES:
        model = get_model(name, **settings)
        designs = population(model, POPULATION)
        seconds = median_time(lambda m=model, d=designs: m.evaluate(d), repeats)
        rows.append(
            [label, f"{model.n_points:,}", f"{1e3 * seconds:.2f}", f"{POPULATION / seconds:,.0f}"]
        )
    header = ["model", "load points", f"ms per {POPULATION} designs", "designs/s"]
    title = f"### Models in-process (population of {POPULATION}, median of {repeats})"
    return [title, "", *table(header, rows)]


# 2. The model node over ROS ------------------------------------------------------------------


def remote_rates(env: dict[str, str], logs: Path, scale: float) -> tuple[list[str], bool]:
    model = build_model(ModelSettings(), "apr20", 1)
    node = start_script("balancing-model-node", [], env, logs / "model_node.log")
    rows, all_correct = [], True
    try:
        for batch, requests in REMOTE_BATCHES.items():
            requests = max(5, int(requests * scale))
            result = run_load(env, LoadSpec(clients=1, requests=requests, batch=batch, seed=3))
            all_correct &= result.all_correct()
            batches = [request_designs(model, 3, 0, i, batch) for i in range(requests)]
            local = median_time(lambda b=batches: [model.evaluate(d) for d in b], 3)
            local_rate = requests * batch / local
            rows.append(
                [
                    str(batch),
                    f"{result.correct}/{result.requests}",
                    f"{result.designs_per_second / batch:,.0f}",
                    f"{result.designs_per_second:,.0f}",
                    f"{1e3 * result.latency(50):.2f}",
                    f"{1e3 * result.latency(99):.2f}",
                    f"{local_rate:,.0f}",
                    f"{local_rate / result.designs_per_second:.1f}x",
                ]
            )
    finally:
        stop(node)
    header = [
        "designs per request",
        "correct replies",
        "requests/s",
        "designs/s",
        "p50 latency (ms)",
        "p99 latency (ms)",
        "in-process designs/s",
        "in-process / remote",
    ]
    lines = [
        "### The model node over ROS (APR 20 case 1, one client process, one request in flight)",
        "",
        *table(header, rows),
    ]
    return lines, all_correct


# 3. A full run through ROS against in-process --------------------------------------------------


@dataclass
class RunTimes:
    """Seconds per run: in-process, and through ROS split into its phases.

    ros: ``~/start`` called until the RunResult arrived in this process; returned: until
    ``OptimizerClient.wait_result`` returned it.
    """

    local: list[float] = field(default_factory=list)
    ros: list[float] = field(default_factory=list)
    start_call: list[float] = field(default_factory=list)
    in_node: list[float] = field(default_factory=list)
    delivery: list[float] = field(default_factory=list)
    returned: list[float] = field(default_factory=list)
    same_result: bool = True
    bags: int = 0
    evaluations: int = 0


RUN_PARAMETERS = {
    "model": "apr20",
    "case_id": 1,
    "algorithm": "tlbo",
    "population_size": 50,
    "generations": 100,
    "max_evaluations": 10_000,
    "seed": 1,
}


def wait_for_recorder(node: object, timeout: float) -> None:
    """Wait until the optimiser's topics have a second subscriber (the recorder) besides node."""
    from balancing_ros.nodes.qos import GENERATION_TOPIC, RESULT_TOPIC, generation_subscribers

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        reports = generation_subscribers(node, GENERATION_TOPIC)
        if reports >= 2 and node.count_subscribers(RESULT_TOPIC) >= 2:
            time.sleep(SETTLE)  # let the optimiser's publishers match it
            return
        time.sleep(0.05)
    raise RuntimeError(f"the recorder did not subscribe within {timeout} s")


def watch_results(node: object) -> dict[str, tuple[float, float]]:
    """Arrival times (perf_counter, wall clock) of every RunResult in node's process, by run."""
    from balancing_interfaces.msg import RunResult

    from balancing_ros.nodes.qos import RESULT_QOS, RESULT_TOPIC

    arrivals: dict[str, tuple[float, float]] = {}

    def on_result(msg: RunResult) -> None:
        arrivals.setdefault(msg.run_id, (time.perf_counter(), time.time()))

    node.create_subscription(RunResult, RESULT_TOPIC, on_result, RESULT_QOS)
    return arrivals


def full_runs(logs: Path, repeats: int) -> RunTimes:
    from balancing_ros.cli.client import OptimizerClient
    from balancing_ros.cli.launch import System, default_params_file
    from balancing_ros.cli.run import find_bag
    from balancing_ros.service.runs import RunConfig, check_config, execute_run

    config = RunConfig(**RUN_PARAMETERS)
    model = check_config(config, ModelSettings())
    bags_dir = logs / "bags"
    times = RunTimes()
    system = System(
        default_params_file(), recorder=True, output_dir=str(bags_dir), log_dir=logs / "system"
    )
    with system, OptimizerClient() as client:
        if not client.wait_ready(60.0, system):
            raise RuntimeError(f"the optimiser did not come up: {system.failed()}")
        reason = client.set_parameters(RUN_PARAMETERS)
        if reason:
            raise RuntimeError(f"parameters refused: {reason}")
        wait_for_recorder(client.node, 60.0)
        arrivals = watch_results(client.node)
        run_ids = []
        for i in range(repeats + 1):  # the first of each is a warm-up
            time.sleep(SETTLE)
            local = execute_run(config, model, seed=config.seed, run_id=f"local-{i}")
            time.sleep(SETTLE)
            began = time.perf_counter()
            ok, run_id = client.start()
            started = time.perf_counter()
            if not ok:
                raise RuntimeError(f"~/start refused: {run_id}")
            result = client.wait_result(run_id, timeout=120.0)
            returned = time.perf_counter() - began
            if result is None or result.status != "succeeded":
                raise RuntimeError(f"run {run_id} did not succeed: {result}")
            deadline = time.monotonic() + 5.0
            while run_id not in arrivals and time.monotonic() < deadline:
                time.sleep(0.001)  # the client's other subscription may be served a moment later
            arrived, received = arrivals[run_id]
            times.same_result &= (result.best_fitness, result.evaluations) == (
                local.result.fun,
                local.result.nfev,
            )
            times.evaluations = result.evaluations
            run_ids.append(run_id)
            if i:
                stamp = result.header.stamp.sec + 1e-9 * result.header.stamp.nanosec
                times.local.append(local.wall_time)
                times.ros.append(arrived - began)
                times.start_call.append(started - began)
                times.in_node.append(result.wall_time)
                times.delivery.append(received - stamp)
                times.returned.append(returned)
        times.bags = sum(find_bag(bags_dir, r, timeout=10.0) is not None for r in run_ids)
    return times


def full_run_lines(times: RunTimes) -> tuple[list[str], bool]:
    local, ros = statistics.median(times.local), statistics.median(times.ros)
    bound = 2 * local + 0.1
    met = ros <= bound

    def row(label: str, values: list[float], ratio: bool = True) -> list[str]:
        middle = statistics.median(values)
        return [
            label,
            f"{1e3 * middle:.1f}",
            f"{1e3 * max(values):.1f}",
            f"{middle / local:.2f}" if ratio else "-",
        ]

    rows = [
        row("in-process (`execute_run`)", times.local),
        row("through ROS: `~/start` to `~/result` received", times.ros),
        row("  of which the `~/start` call", times.start_call, ratio=False),
        row("  of which the run inside the optimiser node", times.in_node),
        row("  of which the RunResult's delivery", times.delivery, ratio=False),
        row("`OptimizerClient.wait_result` returned", times.returned),
    ]
    header = ["run", "median (ms)", "max (ms)", "median / in-process"]
    lines = [
        f"### A full APR 20 TLBO run (50 x 100, {times.evaluations:,} evaluations), recorder on",
        "",
        *table(header, rows),
        "",
        f"{len(times.ros)} interleaved runs each (after one warm-up). Target: ROS within 2x "
        f"in-process + 100 ms = {1e3 * bound:.0f} ms: **{'met' if met else 'missed'}** "
        f"(median {1e3 * ros:.0f} ms, ROS / in-process = {ros / local:.2f}; slowest run "
        f"{1e3 * max(times.ros):.0f} ms). Same best fitness "
        f"and evaluations as in-process: {'yes' if times.same_result else 'NO'}; bags recorded: "
        f"{times.bags} of {len(times.ros) + 1}.",
    ]
    return lines, met and times.same_result and times.bags == len(times.ros) + 1


# 4. Two model nodes against one ----------------------------------------------------------------


@contextmanager
def spinning_node(name: str):
    """A node in its own context, spun by a multi-threaded executor in a background thread."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        thread.join(timeout=5.0)


_WORKER_MODEL = None


def _worker_start(step_deg: float) -> None:
    global _WORKER_MODEL
    _WORKER_MODEL = get_model("puma560", step_deg=step_deg)


def _worker_evaluate(designs: np.ndarray) -> np.ndarray:
    return _WORKER_MODEL.evaluate(designs).objectives


def _worker_count(n: int) -> int:
    """CPU-bound work that needs no memory: a reference for the cores that are free."""
    total = 0
    for i in range(n):
        total += i
    return total


@contextmanager
def worker_pool(step_deg: float):
    """Two worker processes (one BLAS thread each) holding the PUMA-560 model."""
    import multiprocessing

    saved = {k: os.environ.get(k) for k in SINGLE_THREAD}
    os.environ.update(SINGLE_THREAD)  # the workers start now, with this environment
    try:
        pool = multiprocessing.get_context("spawn").Pool(2, _worker_start, (step_deg,))
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key)
            else:
                os.environ[key] = value
    with pool:
        yield pool


def timed(fn: Callable[[], object]) -> float:
    began = time.perf_counter()
    fn()
    return time.perf_counter() - began


def two_nodes(env: dict[str, str], logs: Path, repeats: int, pin: bool) -> tuple[list[str], bool]:
    from balancing_ros.nodes.remote_model import RemoteModel

    names = ["/balancing_model_0", "/balancing_model_1"]
    procs = [
        start_script(
            "balancing-model-node",
            ["--ros-args", "-r", f"__node:={n.lstrip('/')}", "-p", "puma560.step_deg:=1.0"],
            {**env, **SINGLE_THREAD},
            logs / f"{n.lstrip('/')}.log",
        )
        for n in names
    ]
    if pin and hasattr(os, "sched_setaffinity"):
        for core, proc in enumerate(procs):
            os.sched_setaffinity(proc.pid, {core % os.cpu_count()})
    designs = population(get_model("puma560", step_deg=1.0), SPLIT_POPULATION, seed=5)
    times: dict[str, list[float]] = {
        key: [] for key in ("cpu 1", "cpu 2", "local 1", "local 2", "ros 1", "ros 2")
    }
    try:
        with spinning_node("throughput_client") as node, worker_pool(1.0) as pool:
            one = RemoteModel(node, names[:1], "puma560", 0, timeout=300.0)
            two = RemoteModel(node, names, "puma560", 0, timeout=300.0)

            def local(parts: list[np.ndarray]) -> np.ndarray:
                return np.concatenate(pool.map(_worker_evaluate, parts, chunksize=1))

            expected = local([designs])
            correct = all(
                np.array_equal(m.evaluate(designs).objectives, expected) for m in (one, two)
            )
            correct &= np.array_equal(local(np.array_split(designs, 2)), expected)
            for _ in range(repeats):
                times["cpu 1"].append(timed(lambda: pool.map(_worker_count, [2 * CPU_WORK])))
                times["cpu 2"].append(timed(lambda: pool.map(_worker_count, [CPU_WORK] * 2)))
                times["local 1"].append(timed(lambda: local([designs])))
                times["local 2"].append(timed(lambda: local(np.array_split(designs, 2))))
                times["ros 1"].append(timed(lambda: one.evaluate(designs)))
                times["ros 2"].append(timed(lambda: two.evaluate(designs)))
            one.close()
            two.close()
    finally:
        for proc in procs:
            stop(proc)
    median = {k: statistics.median(v) for k, v in times.items()}
    local_speedup = median["local 1"] / median["local 2"]
    speedup = median["ros 1"] / median["ros 2"]
    met = speedup >= 1.6

    def row(label: str, key: str, base: str) -> list[str]:
        seconds = median[key]
        return [
            label,
            f"{1e3 * seconds:.0f}",
            f"{SPLIT_POPULATION / seconds:,.0f}",
            f"{median[base] / seconds:.2f}",
        ]

    cpu_speedup = median["cpu 1"] / median["cpu 2"]
    rows = [
        row("one worker process, no ROS", "local 1", "local 1"),
        row("two worker processes, no ROS (halves)", "local 2", "local 1"),
        row("one model node", "ros 1", "ros 1"),
        row("two model nodes (halves, `RemoteModel`)", "ros 2", "ros 1"),
    ]
    lines = [
        f"### PUMA-560 at 1 degree: {SPLIT_POPULATION:,} designs on one and on two model nodes",
        "",
        *table(["evaluation", "median ms", "designs/s", "speed-up"], rows),
        "",
        f"{os.cpu_count()} cores; every process with one BLAS thread"
        + (", the model nodes pinned to one core each" if pin else "")
        + f"; median of {repeats} interleaved repeats. Target >= 1.6x: "
        f"**{'met' if met else 'missed'}** ({speedup:.2f}x with two model nodes; the same split "
        f"over two plain processes without ROS reaches {local_speedup:.2f}x, and a CPU-bound "
        f"loop that needs no memory {cpu_speedup:.2f}x, on this machine during this run: the "
        f"two nodes keep {speedup / local_speedup:.0%} of the speed-up the machine gave). "
        f"Replies equal to in-process: {'yes' if correct else 'NO'}.",
    ]
    return lines, met and correct


# Main ------------------------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of each figure")
    parser.add_argument("--quick", action="store_true", help="fewer requests and repeats")
    parser.add_argument("--pin", action="store_true", help="pin the two model nodes to cores")
    parser.add_argument("--domain", type=int, help="ROS domain (default: a free one)")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--no-write", action="store_true", help="print only")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    repeats = 3 if args.quick else args.repeats
    env = isolated_env(args.domain if args.domain is not None else free_domain())
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ[key] = env[key]  # System and the clients of this process use this domain
    with tempfile.TemporaryDirectory() as tmp:
        logs = Path(tmp)
        models = model_rates(repeats)
        remote, remote_ok = remote_rates(env, logs, 0.25 if args.quick else 1.0)
        run, run_ok = full_run_lines(full_runs(logs, repeats))
        scaling, scaling_ok = two_nodes(env, logs, repeats, args.pin)
    lines = ["## Throughput", "", *models, "", *remote, "", *run, "", *scaling]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("throughput", text, args.results)
    return 0 if remote_ok and run_ok and scaling_ok else 1


if __name__ == "__main__":
    sys.exit(main())
