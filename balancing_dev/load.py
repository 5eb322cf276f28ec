"""Load on a model node's ``~/evaluate`` from concurrent client processes, every reply checked.

Each client process (``python balancing_dev/load.py``) draws its designs from a seed, its
client id and the request index, so it knows what every reply must hold: it checks each reply
against the in-process evaluation of the same designs and counts, per request, the responses
rclpy took from the middleware (a lost reply counts 0, a duplicate 2). ``run_load`` starts the
clients, releases them together once all see the service, and gathers their reports.

The model node must run with the default model settings (the clients evaluate with them).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from balancing_ros.nodes.conversions import float_array, to_numpy

READY = "LOAD-READY"
REPORT = "LOAD-REPORT "
GO = "go"
# Every client of a service reads every reply on the shared reply topic and keeps its own, so
# its reader must hold the replies of all clients that arrive before its listener runs.
DEFAULT_DEPTH = 1000


def request_designs(model: Any, seed: int, client: int, index: int, batch: int) -> np.ndarray:
    """The designs of request ``index`` of ``client``: uniform within the model's bounds."""
    rng = np.random.default_rng([seed, client, index])
    return rng.uniform(model.lower_bounds, model.upper_bounds, size=(batch, model.n_variables))


@dataclass
class ClientReport:
    """What one client sent and received; times are CLOCK_MONOTONIC seconds (system-wide)."""

    client: int
    requests: int
    batch: int
    correct: int = 0
    wrong: list[str] = field(default_factory=list)
    lost: list[int] = field(default_factory=list)
    taken: int = 0
    duplicates: int = 0
    unmatched: int = 0
    latencies: list[float] = field(default_factory=list)
    first_send: float = 0.0
    last_reply: float = 0.0


class _TakeCounter:
    """Counts the responses rclpy takes for each sequence number of one client.

    rclpy looks up the pending request of every response it takes with
    ``Client.get_pending_request``; a duplicate reply is silently dropped there, so this wraps
    the lookup to see every take.
    """

    def __init__(self, client: Any) -> None:
        self.takes: collections.Counter[int] = collections.Counter()
        self.index_of: dict[int, int] = {}
        self.futures: dict[int, int] = {}
        lookup = client.get_pending_request

        def counted(sequence: int) -> Any:
            self.takes[sequence] += 1
            future = lookup(sequence)
            self.index_of.setdefault(sequence, self.futures.get(id(future), -1))
            return future

        client.get_pending_request = counted

    def duplicates(self) -> int:
        return sum(n - 1 for n in self.takes.values() if n > 1)

    def unmatched(self) -> int:
        return sum(1 for s in self.takes if self.index_of.get(s, -1) < 0)


def run_client(args: argparse.Namespace) -> ClientReport:
    """Wait for the service, wait for ``go`` on stdin, send the requests, check every reply.

    Prints the report on stdout (a ``LOAD-REPORT`` line) before shutting ROS down.
    """
    import rclpy
    from balancing_interfaces.srv import EvaluateDesigns
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, qos_profile_services_default

    from balancing_ros.service.model_service import ModelSettings, build_model

    model = build_model(ModelSettings(), args.model, args.case)
    report = ClientReport(args.client, args.requests, args.batch)
    rclpy.init()
    node = rclpy.create_node(f"load_client_{args.client}_{os.getpid()}")
    qos = QoSProfile(depth=args.depth) if args.depth > 0 else qos_profile_services_default
    client = node.create_client(
        EvaluateDesigns, f"{args.node.rstrip('/')}/evaluate", qos_profile=qos
    )
    counter = _TakeCounter(client)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if not client.wait_for_service(timeout_sec=args.wait):
            raise RuntimeError(f"no service {client.srv_name} within {args.wait} s")
        print(READY, flush=True)
        if sys.stdin.readline().strip() != GO:
            raise RuntimeError("the driver did not say go")
        inflight: dict[int, tuple[Any, float]] = {}
        done: dict[int, tuple[object, float, float]] = {}
        next_index = 0
        report.first_send = time.monotonic()
        while next_index < args.requests or inflight:
            while len(inflight) < args.window and next_index < args.requests:
                designs = request_designs(model, args.seed, args.client, next_index, args.batch)
                request = EvaluateDesigns.Request(
                    model=args.model,
                    case_id=args.case,
                    n_variables=model.n_variables,
                    designs=float_array(designs),
                )
                sent = time.monotonic()
                future = client.call_async(request)
                counter.futures[id(future)] = next_index
                inflight[next_index] = (future, sent)
                next_index += 1
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            for index, (future, sent) in list(inflight.items()):
                if future.done():
                    done[index] = (future.result(), sent, now)
                elif now - sent > args.timeout:
                    client.remove_pending_request(future)
                    report.lost.append(index)
                else:
                    continue
                del inflight[index]
        linger = time.monotonic() + args.linger
        while time.monotonic() < linger:
            executor.spin_once(timeout_sec=0.02)
        for index, (reply, sent, received) in sorted(done.items()):
            report.latencies.append(received - sent)
            report.last_reply = max(report.last_reply, received)
            problem = check_reply(model, args, index, reply)
            if problem:
                report.wrong.append(f"request {index}: {problem}")
            else:
                report.correct += 1
        report.taken = sum(counter.takes.values())
        report.duplicates = counter.duplicates()
        report.unmatched = counter.unmatched()
        # Report before the teardown: Fast DDS can hang destroying a participant while
        # discovery callbacks run (many participants leaving at once); the driver kills us then.
        print(REPORT + json.dumps(asdict(report)), flush=True)
        return report
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def check_reply(model: Any, args: argparse.Namespace, index: int, reply: Any) -> str:
    """Why a reply is not the in-process evaluation of its request's designs ('' when it is)."""
    if not reply.success:
        return f"refused: {reply.message}"
    if reply.n_designs != args.batch:
        return f"{reply.n_designs} designs in the reply, {args.batch} sent"
    expected = model.evaluate(request_designs(model, args.seed, args.client, index, args.batch))
    objectives = to_numpy(reply.objectives)
    if not np.array_equal(objectives, expected.objectives.ravel()):
        if objectives.shape != expected.objectives.ravel().shape:
            return f"{objectives.size} objective values, {expected.objectives.size} expected"
        error = np.abs(objectives - expected.objectives.ravel())
        relative = error / np.maximum(np.abs(expected.objectives.ravel()), 1e-300)
        return (
            f"objectives differ from the in-process evaluation in {np.count_nonzero(error)} "
            f"values, by up to {error.max():.3g} ({relative.max():.3g} relative)"
        )
    if not np.array_equal(to_numpy(reply.violations), expected.violations):
        return "violations differ from the in-process evaluation"
    return ""


@dataclass
class LoadResult:
    """The clients' reports together, with throughput and latency percentiles."""

    reports: list[ClientReport]
    batch: int

    @property
    def requests(self) -> int:
        return sum(r.requests for r in self.reports)

    @property
    def replies(self) -> int:
        return sum(len(r.latencies) for r in self.reports)

    @property
    def correct(self) -> int:
        return sum(r.correct for r in self.reports)

    @property
    def wrong(self) -> list[str]:
        return [f"client {r.client} {w}" for r in self.reports for w in r.wrong]

    @property
    def lost(self) -> int:
        return sum(len(r.lost) for r in self.reports)

    @property
    def taken(self) -> int:
        return sum(r.taken for r in self.reports)

    @property
    def duplicates(self) -> int:
        return sum(r.duplicates for r in self.reports)

    @property
    def unmatched(self) -> int:
        """Replies that came after their request was given up, or for no request at all."""
        return sum(r.unmatched for r in self.reports)

    @property
    def wall_time(self) -> float:
        start = min(r.first_send for r in self.reports)
        return max(r.last_reply for r in self.reports) - start

    @property
    def designs_per_second(self) -> float:
        return self.replies * self.batch / self.wall_time

    def latency(self, percentile: float) -> float:
        return float(np.percentile([t for r in self.reports for t in r.latencies], percentile))

    def all_correct(self) -> bool:
        """Every request got exactly one reply, taken once from the middleware, and it was right."""
        return self.correct == self.requests == self.taken and not (
            self.lost or self.duplicates or self.unmatched
        )


@dataclass(frozen=True)
class LoadSpec:
    """A load: client processes, requests per client, designs per request and client options."""

    clients: int = 16
    requests: int = 100
    batch: int = 50
    node: str = "/balancing_model"
    model: str = "apr20"
    case: int = 1
    seed: int = 0
    window: int = 1
    depth: int = DEFAULT_DEPTH
    timeout: float = 10.0

    def command(self, client: int) -> list[str]:
        """The command line of one client process."""
        options = {k: v for k, v in asdict(self).items() if k != "clients"}
        return [
            sys.executable,
            str(Path(__file__).resolve()),
            f"--client={client}",
            *(f"--{k}={v}" for k, v in options.items()),
        ]


def _read_lines(proc: Any, lines: queue.Queue) -> None:
    for line in proc.stdout:
        lines.put((proc, line.rstrip("\n")))
    lines.put((proc, None))


def run_load(env: dict[str, str], spec: LoadSpec, startup_timeout: float = 120.0) -> LoadResult:
    """Start the client processes on env's ROS domain, release them together, gather reports.

    Raises RuntimeError (with the client's error output) when a client fails to start or report.
    """
    lines: queue.Queue = queue.Queue()
    with contextlib.ExitStack() as stack:
        procs: dict[Any, Any] = {}
        stack.callback(_kill_all, procs)
        for i in range(spec.clients):
            errors = stack.enter_context(tempfile.TemporaryFile("w+"))
            proc = subprocess.Popen(
                spec.command(i),
                env=env,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=errors,
                text=True,
            )
            procs[proc] = errors
            threading.Thread(target=_read_lines, args=(proc, lines), daemon=True).start()
        ready: set[subprocess.Popen] = set()
        deadline = time.monotonic() + startup_timeout
        while len(ready) < spec.clients:
            proc, line = _next_line(lines, deadline, "to be ready")
            if line is None:
                raise RuntimeError(_failure(proc, procs[proc], "exited before it was ready"))
            if line == READY:
                ready.add(proc)
        for proc in procs:
            proc.stdin.write(GO + "\n")
            proc.stdin.flush()
        reports: dict[subprocess.Popen, ClientReport] = {}
        deadline = time.monotonic() + startup_timeout + spec.requests * spec.timeout
        while len(reports) < spec.clients:
            proc, line = _next_line(lines, deadline, "to report")
            if line is None and proc not in reports:
                raise RuntimeError(_failure(proc, procs[proc], "exited without a report"))
            if line is not None and line.startswith(REPORT):
                reports[proc] = ClientReport(**json.loads(line[len(REPORT) :]))
        return LoadResult(sorted(reports.values(), key=lambda r: r.client), spec.batch)


def _kill_all(procs: dict[subprocess.Popen, Any], grace: float = 5.0) -> None:
    """Let the clients exit for a few seconds, then kill those still shutting down."""
    deadline = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _next_line(lines: queue.Queue, deadline: float, what: str) -> tuple[subprocess.Popen, Any]:
    try:
        return lines.get(timeout=max(0.0, deadline - time.monotonic()))
    except queue.Empty:
        raise RuntimeError(f"timed out waiting for the load clients {what}") from None


def _failure(proc: Any, errors_file: Any, what: str) -> str:
    proc.wait()
    errors_file.seek(0)
    return f"load client {proc.args[3]} {what} (exit {proc.returncode}):\n{errors_file.read()}"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="One load client of a model node's ~/evaluate.")
    parser.add_argument("--client", type=int, required=True, help="client id (seeds its designs)")
    parser.add_argument("--requests", type=int, default=100)
    parser.add_argument("--batch", type=int, default=50, help="designs per request")
    parser.add_argument("--node", default="/balancing_model")
    parser.add_argument("--model", default="apr20")
    parser.add_argument("--case", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--window", type=int, default=1, help="requests in flight at once")
    parser.add_argument(
        "--depth",
        type=int,
        default=DEFAULT_DEPTH,
        help="history depth of the client's QoS (0: the ROS services default, 10)",
    )
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds until a reply is lost")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the service")
    parser.add_argument("--linger", type=float, default=0.3, help="seconds to watch for extras")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    run_client(parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
