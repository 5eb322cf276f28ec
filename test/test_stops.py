"""Stops are obeyed, every time: each node ends within STOP_TIME of SIGINT or SIGTERM beside two
CPU burners, whenever the signal comes (at random before, during or after start-up, and right
after a one-shot client process queried it and left, where rclpy's own handling could lose the
signal: balancing_ros/nodes/runner.py), and so do ``balancing-launch`` and ``balancing-run
--launch``.
"""

from __future__ import annotations

import contextlib
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from balancing_dev.commands import LONG_RUN, default_env, result_lines, wait_until_gone
from balancing_dev.processes import entry_point, marked_env
from balancing_dev.ros_env import reserve_domain
from balancing_ros.nodes.stop_deadline import FORCED_EXIT

STOP_TIME = 2.0  # s: the README's stop time of an idle node
STARTS = 30  # per node
BATCH = 6  # nodes started at once on one domain (distinct names)
PARALLEL_BATCHES = 2
LATEST = 4.0  # s after the start: signals at random before, during and after start-up
NODES = {
    "balancing-model-node": [],
    "balancing-optimizer-node": [],
    "balancing-recorder": ["-p", "create_output_dir:=true"],
}
# A one-shot client process (what `ros2 param list` does): waits for each node's
# list_parameters service, calls it once, and exits.
ONE_SHOT_CLIENT = """
import sys, rclpy
from rcl_interfaces.srv import ListParameters
rclpy.init()
node = rclpy.create_node("one_shot_client")
clients = [node.create_client(ListParameters, f"/{n}/list_parameters") for n in sys.argv[1:]]
for client in clients:
    if not client.wait_for_service(timeout_sec=120.0):
        sys.exit(f"no service {client.srv_name}")
futures = [client.call_async(ListParameters.Request()) for client in clients]
for future in futures:
    rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
    if not future.done():
        sys.exit("no answer")
node.destroy_node()
rclpy.shutdown()
"""


@dataclass
class Stop:
    """One start and its signal: when it came, and how the node ended."""

    script: str
    name: str
    moment: str  # "random" (0 to LATEST s after the start) or "queried" (right after a client)
    sig: signal.Signals
    took: float | None = None  # s from the signal to the exit; None: still running after 30 s
    code: int | None = None
    log: str = ""

    def forced(self) -> bool:
        """Ended by the teardown's deadline (stop_deadline.py), after the node closed what it
        owed: faulthandler's timeout, with the stacks of what hung."""
        return self.code == FORCED_EXIT and "Timeout (" in self.log

    def obeyed(self) -> bool:
        if self.took is None or self.took > STOP_TIME:
            return False
        if self.code == 0:
            return "Traceback" not in self.log
        if self.forced():
            return True
        # a signal before the node's handlers are in (Python still importing) ends it by the
        # signal itself or as a KeyboardInterrupt; once it serves, the stop is the node's own
        importing = self.code in (-signal.SIGINT, -signal.SIGTERM) or (
            self.code == 1 and "KeyboardInterrupt" in self.log
        )
        return self.moment == "random" and importing

    def __str__(self) -> str:
        took = "still running" if self.took is None else f"{self.took:.2f} s"
        return f"{self.name} {self.sig.name} at {self.moment}: {took}, exit {self.code}"


@contextlib.contextmanager
def cpu_burners(env: dict[str, str], count: int = 2) -> Iterator[None]:
    """``count`` busy-looping processes for as long as the block runs."""
    burners = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], env=env) for _ in range(count)
    ]
    try:
        yield
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()


def signal_and_time(proc: subprocess.Popen, stop: Stop) -> None:
    sent = time.monotonic()
    proc.send_signal(stop.sig)
    try:
        proc.wait(30.0)
        stop.took = time.monotonic() - sent
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)  # faulthandler writes every thread's stack to the log
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    stop.code = proc.returncode


def run_batch(script: str, batch: int, rng: random.Random, logs: Path) -> list[Stop]:
    """Start BATCH nodes of one kind on a domain of their own, signal each at its moment."""
    moments = ["random", "queried"] * (BATCH // 2)
    stops = [
        Stop(script, f"stress_{batch}_{i}", moment, (signal.SIGINT, signal.SIGTERM)[i // 2 % 2])
        for i, moment in enumerate(moments)
    ]
    with reserve_domain() as reservation, marked_env(reservation.domain) as env:
        env = {**env, "PYTHONFAULTHANDLER": "1"}
        procs = []
        for stop in stops:
            log = logs / f"{stop.name}.log"
            args = ["--ros-args", "-r", f"__node:={stop.name}", *NODES[script]]
            if script == "balancing-recorder":
                args += ["-p", f"output_dir:={logs / stop.name}"]
            with log.open("w") as out:
                procs.append(
                    subprocess.Popen(
                        [entry_point(script), *args], env=env, stdout=out, stderr=subprocess.STDOUT
                    )
                )
        queried = threading.Event()
        threads = []
        for proc, stop in zip(procs, stops, strict=True):
            delay = rng.uniform(0.0, LATEST) if stop.moment == "random" else 0.0

            def signal_later(proc=proc, stop=stop, delay=delay) -> None:
                if stop.moment == "queried":
                    queried.wait()
                time.sleep(delay)
                signal_and_time(proc, stop)

            threads.append(threading.Thread(target=signal_later))
            threads[-1].start()
        served = [stop.name for stop in stops if stop.moment == "queried"]
        client = subprocess.run(
            [sys.executable, "-c", ONE_SHOT_CLIENT, *served],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        queried.set()
        for thread in threads:
            thread.join()
        assert client.returncode == 0, client.stderr[-2000:]
    for stop in stops:
        stop.log = (logs / f"{stop.name}.log").read_text()
    return stops


@pytest.mark.stress
def test_every_node_stops_within_the_stated_time_whenever_the_signal_comes(tmp_path) -> None:
    rng = random.Random(24)
    jobs = [
        (script, f"{script.split('-')[1]}{batch}")
        for batch in range(STARTS // BATCH)
        for script in NODES
    ]
    started = time.monotonic()
    seeds = [rng.randrange(2**32) for _ in jobs]
    with (
        reserve_domain() as reservation,
        marked_env(reservation.domain) as env,
        cpu_burners(env),
        ThreadPoolExecutor(PARALLEL_BATCHES) as pool,
    ):
        results = list(
            pool.map(
                lambda job, seed: run_batch(job[0], job[1], random.Random(seed), tmp_path),
                jobs,
                seeds,
            )
        )
    stops = [stop for batch in results for stop in batch]
    print(f"{len(stops)} starts in {time.monotonic() - started:.0f} s")
    for script in NODES:
        times = sorted(s.took for s in stops if s.script == script and s.took is not None)
        print(f"{script}: slowest stops {', '.join(f'{t:.2f}' for t in times[-3:])} s")
    forced = [stop for stop in stops if stop.forced()]
    print(f"{len(forced)} stops ended by the teardown's deadline")
    for stop in forced:
        print(f"{stop}\n{stop.log[-6000:]}")
    late = [stop for stop in stops if not stop.obeyed()]
    for stop in late:
        print(f"{stop}\n{stop.log[-6000:]}")
    for script in NODES:
        obeyed = sum(stop.obeyed() for stop in stops if stop.script == script)
        assert obeyed == STARTS, f"{script}: {obeyed} of {STARTS}; " + "; ".join(map(str, late))


LAUNCH_STOP_TIME = 4.0  # s: balancing-launch, idle (the nodes' stop time, in order)
RUN_STOP_TIME = 30.0  # s: balancing-run --launch during a run (cancel, bag, nodes)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_balancing_launch_stops_within_the_stated_time(commands, tmp_path, sig) -> None:
    launcher = commands(
        "balancing-launch", "--output-dir", str(tmp_path / "bags"), env=default_env(), cwd=tmp_path
    )
    launcher.wait_for_line(r"^balancing-launch: started ")
    nodes = launcher.record_nodes()
    assert len(nodes) == 3, nodes
    time.sleep(1.0)  # inside the nodes' start-up
    sent = time.monotonic()
    launcher.proc.send_signal(sig)
    assert launcher.finish() == 128 + sig, str(launcher)
    took = time.monotonic() - sent
    assert took <= LAUNCH_STOP_TIME, f"{took:.1f} s\n{launcher}"
    assert wait_until_gone(nodes, timeout=1.0) == []
    assert "did not stop" not in launcher.stderr, str(launcher)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_balancing_run_launch_stops_within_the_stated_time_during_a_run(
    commands, tmp_path, sig
) -> None:
    command = commands("balancing-run", "--launch", *LONG_RUN, env=default_env(), cwd=tmp_path)
    command.wait_for_line(r"^generation \d+/")
    nodes = command.record_nodes()
    sent = time.monotonic()
    command.proc.send_signal(sig)
    assert command.finish() == 128 + sig, str(command)
    took = time.monotonic() - sent
    print(f"balancing-run --launch stopped {took:.1f} s after {sig.name}")
    assert took <= RUN_STOP_TIME, f"{took:.1f} s\n{command}"
    assert wait_until_gone(nodes, timeout=1.0) == []
    assert result_lines(command.stdout)["status"].startswith("cancelled"), str(command)


def catches(pid: int, number: int) -> bool:
    """Whether a process has a handler of its own for a signal (its SigCgt mask)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) >> (number - 1) & 1)


def test_a_node_started_with_sigint_ignored_stops_on_a_sigint_during_its_start_up(
    ros_env, tmp_path
) -> None:
    """A script's ``node &`` starts the node with SIGINT ignored. Once the package's first code
    runs (the console script handles SIGINT: its SigCgt mask says so), a SIGINT while the node
    still imports its modules or builds itself ends it as one after start-up does. (Before
    that the kernel discards an ignored signal: README, "stopping".)"""
    delays = (0.0, 0.2, 0.5, 1.0, 2.0)
    procs = []
    for script, extra in NODES.items():
        for i, delay in enumerate(delays):
            name = f"ignored_{script.split('-')[1]}_{i}"
            args = ["--ros-args", "-r", f"__node:={name}", *extra]
            if script == "balancing-recorder":
                args += ["-p", f"output_dir:={tmp_path / name}"]
            proc = subprocess.Popen(
                [entry_point(script), *args],
                env=ros_env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
            )
            procs.append((f"{name} {delay} s after its handler", proc, delay))

    def signal_once_caught(proc: subprocess.Popen, delay: float) -> None:
        deadline = time.monotonic() + 120.0
        while not catches(proc.pid, signal.SIGINT) and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)

    threads = [threading.Thread(target=signal_once_caught, args=(p, d)) for _, p, d in procs]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    late = []
    for label, proc, _ in procs:
        try:
            proc.wait(10 * STOP_TIME)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            late.append(label)
    assert not late, f"still running after the SIGINT: {late}"
    assert all(proc.returncode == 0 for _, proc, _ in procs), [p.returncode for _, p, _ in procs]
