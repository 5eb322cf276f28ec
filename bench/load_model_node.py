"""Load on one model node: concurrent client processes, every reply checked.

Starts a model node (default settings) on an empty ROS domain and N client processes, each
sending R ``~/evaluate`` requests of B APR 20 designs (balancing_dev/load.py): every request
must get exactly one reply, equal to the in-process evaluation of its designs. Prints the
counts, the throughput (designs/s) and the p50/p99 latency beside the in-process rate, and
writes them as the ``load`` section of docs/results.md. Exit code 1 when a reply was lost,
duplicated or wrong.

    python bench/load_model_node.py [--clients 16] [--requests 100] [--batch 50] [--runs 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from balancing_dev.load import (
    DEFAULT_DEPTH,
    LoadResult,
    LoadSpec,
    request_designs,
    run_load,
)
from balancing_dev.results_md import RESULTS, write_section
from balancing_dev.ros_env import free_domain, isolated_env, start_script, stop
from balancing_ros.service.model_service import ModelSettings, build_model


def in_process_rate(spec: LoadSpec, repeats: int = 5) -> float:
    """Designs/s of the same requests evaluated in this process, one request at a time."""
    model = build_model(ModelSettings(), spec.model, spec.case)
    batches = [
        request_designs(model, spec.seed, c, i, spec.batch)
        for c in range(spec.clients)
        for i in range(spec.requests)
    ]
    best = np.inf
    for _ in range(repeats):
        began = time.perf_counter()
        for designs in batches:
            model.evaluate(designs)
        best = min(best, time.perf_counter() - began)
    return len(batches) * spec.batch / best


def markdown(spec: LoadSpec, results: list[LoadResult], local_rate: float) -> str:
    depth = spec.depth or "10 (ROS default)"
    header = [
        "run",
        "requests",
        "correct replies",
        "wrong",
        "lost",
        "duplicated",
        "late",
        "designs/s",
        "requests/s",
        "p50 latency (ms)",
        "p99 latency (ms)",
    ]
    lines = [
        "## Load on one model node",
        "",
        f"`python bench/load_model_node.py --clients {spec.clients} --requests {spec.requests} "
        f"--batch {spec.batch} --window {spec.window} --depth {spec.depth} --runs {len(results)}"
        f"`: {spec.clients} client processes, each {spec.requests} `~/evaluate` requests of "
        f"{spec.batch} {spec.model} designs ({spec.window} in flight per client, reply QoS "
        f"depth {depth}) to one model node, every reply compared with the in-process evaluation "
        f"of the same designs. Lost: no reply within {spec.timeout:g} s (the throughput includes "
        f"that wait); late: a reply after that. In-process rate of the same requests: "
        f"{local_rate:,.0f} designs/s.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---:|" * len(header),
    ]
    for run, result in enumerate(results, 1):
        rate = result.designs_per_second
        cells = [
            run,
            result.requests,
            result.correct,
            len(result.wrong),
            result.lost,
            result.duplicates,
            result.unmatched,
            f"{rate:,.0f}",
            f"{rate / spec.batch:,.0f}",
            f"{1e3 * result.latency(50):.1f}",
            f"{1e3 * result.latency(99):.1f}",
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=16, help="client processes")
    parser.add_argument("--requests", type=int, default=100, help="requests per client")
    parser.add_argument("--batch", type=int, default=50, help="designs per request")
    parser.add_argument("--window", type=int, default=1, help="requests in flight per client")
    parser.add_argument(
        "--depth",
        type=int,
        default=DEFAULT_DEPTH,
        help="history depth of the clients' QoS (0: the ROS services default, 10)",
    )
    parser.add_argument("--runs", type=int, default=3, help="loads run one after the other")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds until a reply is lost")
    parser.add_argument("--domain", type=int, help="ROS domain (default: a free one)")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--no-write", action="store_true", help="print only")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    spec = LoadSpec(
        clients=args.clients,
        requests=args.requests,
        batch=args.batch,
        seed=args.seed,
        window=args.window,
        depth=args.depth,
        timeout=args.timeout,
    )
    env = isolated_env(args.domain if args.domain is not None else free_domain())
    with tempfile.TemporaryDirectory() as logs:
        node = start_script("balancing-model-node", [], env, Path(logs) / "model_node.log")
        try:
            results = [
                run_load(env, dataclasses.replace(spec, seed=spec.seed + run))
                for run in range(args.runs)
            ]
        finally:
            code = stop(node)
    text = markdown(spec, results, in_process_rate(spec))
    print(text)
    for result in results:
        for problem in result.wrong[:10]:
            print("wrong:", problem)
    print(f"model node exit code {code}")
    if not args.no_write:
        write_section("load", text, args.results)
    return 0 if all(r.all_correct() for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
