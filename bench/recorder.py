"""The recorder at the optimiser's full rate: loss, the optimiser's slowdown, recovery after a kill.

A real optimiser node runs APR 20 case 1 with TLBO, population 4 (generations of about half a
millisecond, one GenerationReport each), side by side in one run:

1. the same run without a recorder and with one, interleaved, ``--repeats`` times each: the
   optimiser's wall time (its RunResult's) and its process's CPU time give the slowdown ratios,
   and every recorded bag is checked for completeness (reports received live, fetched from the
   optimiser's archive, missing); the publishing rate of the complete runs is the rate sustained
   with zero loss. A recorder that starts records the run before it from the optimiser's archive
   first; the measured run starts once that bag is closed;
2. the same with a slow subscriber (0.2 s per message) on ``~/generation`` in both arms;
3. a recorder SIGKILLed in the middle of a run: the journal's messages, and the time
   ``balancing-recorder --recover`` takes to make it a bag.

Prints the figures and writes the ``recorder`` section of docs/results.md.

    python bench/recorder.py [--generations 20000] [--repeats 3] [--no-write]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from balancing_dev.results_md import RESULTS, write_section
from balancing_dev.ros_env import free_domain, isolated_env, start_script, stop
from balancing_ros.bag import check_bag

SLOW_SECONDS = 0.2
# The arms, each with the arm its ratios compare it with: the same run without a recorder.
AGAINST = {"none": "none", "recorder": "none", "slow": "none", "recorder + slow": "slow"}
SLOW_SUBSCRIBER = """
import sys, time, rclpy
from balancing_interfaces.msg import GenerationReport
rclpy.init()
node = rclpy.create_node("slow_subscriber")
node.create_subscription(GenerationReport, "/balancing_optimizer/generation",
                         lambda msg: time.sleep(float(sys.argv[1])), 10)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


class Trigger:
    """Starts runs on ``~/start`` and waits for their RunResult (a lean client: no reports)."""

    def __init__(self, env: dict[str, str]) -> None:
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
        import rclpy
        from balancing_interfaces.msg import RunResult
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger as TriggerSrv

        from balancing_ros.nodes.qos import RESULT_QOS

        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("bench_trigger", context=self.context)
        self.results: dict[str, object] = {}
        self.arrived = threading.Condition()
        self.node.create_subscription(
            RunResult, "/balancing_optimizer/result", self._on, RESULT_QOS
        )
        self.start_client = self.node.create_client(TriggerSrv, "/balancing_optimizer/start")
        self.request = TriggerSrv.Request()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                return

    def _on(self, msg: object) -> None:
        with self.arrived:
            self.results[msg.run_id] = msg
            self.arrived.notify_all()

    def subscribers(self) -> int:
        """Subscriptions to the reports (~/generation and ~/generation_batch; ours: none)."""
        from balancing_ros.nodes.qos import GENERATION_TOPIC, generation_subscribers

        return generation_subscribers(self.node, GENERATION_TOPIC)

    def run(self, timeout: float = 600.0) -> object:
        deadline = time.monotonic() + 30
        while not self.start_client.service_is_ready():
            if time.monotonic() > deadline:
                raise RuntimeError("the optimiser's ~/start did not appear")
            time.sleep(0.05)
        done = threading.Event()
        future = self.start_client.call_async(self.request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(30) or not future.result().success:
            raise RuntimeError(f"~/start failed: {future.result()}")
        run_id = future.result().message
        with self.arrived:
            if not self.arrived.wait_for(lambda: run_id in self.results, timeout):
                raise RuntimeError(f"no result for {run_id} within {timeout} s")
            return self.results[run_id]

    def close(self) -> None:
        self.context.try_shutdown()
        self.thread.join(timeout=2)
        self.node.destroy_node()


def cpu_seconds(proc: subprocess.Popen) -> float:
    """User + system CPU time a process has used so far (from /proc)."""
    fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_for(done, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.05)


def bag_of(folder: Path, run_id: str) -> Path | None:
    matches = [p for p in folder.iterdir() if p.is_dir() and p.name.startswith(run_id[:40])]
    done = [p for p in matches if (p / "metadata.yaml").is_file()]
    return done[0] if done and not list(folder.glob("*.journal")) else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    options = parser.parse_args()
    env = isolated_env(free_domain())
    work = Path(tempfile.mkdtemp(prefix="bench-recorder-"))
    bags = work / "bags"
    bags.mkdir()
    params = [
        "--ros-args",
        *("-p", "model:=apr20", "-p", "case_id:=1", "-p", "algorithm:=tlbo"),
        *("-p", "population_size:=4", "-p", f"generations:={options.generations}"),
        *("-p", "seed:=1", "-p", "max_evaluations:=0"),
    ]
    optimiser = start_script("balancing-optimizer-node", params, env, work / "optimizer.log")
    trigger = Trigger(env)
    recorder_args = ["--ros-args", "-p", f"output_dir:={bags}"]
    rows: dict[str, list] = {arm: [] for arm in AGAINST}
    try:
        previous = trigger.run().run_id  # warm-up: imports, first evaluations
        for repeat in range(options.repeats):
            # forwards, then backwards (ABBA): a machine that drifts slower or faster during
            # the bench shifts both arms of a ratio alike
            for arm in list(rows) if repeat % 2 == 0 else list(rows)[::-1]:
                recorder = slow = None
                if "recorder" in arm:
                    recorder = start_script(
                        "balancing-recorder", recorder_args, env, work / "rec.log"
                    )
                if "slow" in arm:
                    slow = subprocess.Popen(
                        [sys.executable, "-c", SLOW_SUBSCRIBER, str(SLOW_SECONDS)], env=env
                    )
                wanted = (recorder is not None) + (slow is not None)
                wait_for(lambda w=wanted: trigger.subscribers() >= w, 30, "the subscribers")
                time.sleep(1.0)  # let discovery settle
                if recorder is not None:
                    # A new recorder first records the run before (its transient-local result
                    # reaches it) from the optimiser's archive; that must not overlap the run.
                    wait_for(lambda p=previous: bag_of(bags, p), 120, "the previous run's bag")
                cpu = cpu_seconds(optimiser)
                recorder_cpu = cpu_seconds(recorder) if recorder is not None else 0.0
                result = trigger.run()
                row = {
                    "wall": result.wall_time,
                    "cpu": cpu_seconds(optimiser) - cpu,
                    "published": result.reports_published,
                }
                previous = result.run_id
                if recorder is not None:
                    row["recorder_cpu"] = cpu_seconds(recorder) - recorder_cpu
                    wait_for(lambda r=result: bag_of(bags, r.run_id), 120, "the bag")
                    check = check_bag(bag_of(bags, result.run_id))
                    row.update(
                        recorded=check.reports_recorded,
                        recovered=check.reports_recovered,
                        missing=check.reports_missing,
                    )
                    stop(recorder)
                if slow is not None:
                    stop(slow)
                rows[arm].append(row)
                print(arm, row, flush=True)
        delay = statistics.median(r["wall"] for r in rows["recorder"]) / 2
        kill = kill_and_recover(trigger, env, bags, delay)
    finally:
        trigger.close()
        stop(optimiser)
    lines = report(rows, kill, options)
    print("\n".join(lines))
    if not options.no_write:
        write_section("recorder", "\n".join(lines))
        print(f"written to {RESULTS}")
    return 0


def kill_and_recover(trigger: Trigger, env: dict, bags: Path, delay: float) -> dict:
    """SIGKILL the recorder half-way through a run; time --recover on what it left."""
    folder = bags / "killed"
    folder.mkdir()
    args = ["--ros-args", "-p", f"output_dir:={folder}", "-p", "recover_on_start:=false"]
    recorder = start_script("balancing-recorder", args, env)
    wait_for(lambda: trigger.subscribers() >= 1, 30, "the recorder")
    time.sleep(1.0)
    outcome: dict = {}
    runner = threading.Thread(target=lambda: outcome.update(result=trigger.run()))
    runner.start()
    wait_for(lambda: list(folder.glob("*.journal")), 60, "the journal")
    time.sleep(delay)
    recorder.send_signal(signal.SIGKILL)
    recorder.wait()
    runner.join()
    began = time.perf_counter()
    done = subprocess.run(
        [str(Path(sys.executable).parent / "balancing-recorder"), "--recover", str(folder)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    took = time.perf_counter() - began
    # (the recorder also recorded the previous run, whose transient-local result it got)
    check = check_bag(folder / outcome["result"].run_id)
    generations = [m.generation for m in check.reports]
    first = generations[0] if generations else 0  # TLBO reports its initial population as 0
    unbroken = first in (0, 1) and generations == list(range(first, first + len(generations)))
    return {
        "seconds": took,
        "messages": check.reports_recorded,
        "published": outcome["result"].reports_published,
        "unbroken": unbroken,
        "output": done.stdout.strip(),
    }


def report(rows: dict[str, list], kill: dict, options: argparse.Namespace) -> list[str]:
    def median(arm: str, key: str) -> float:
        return statistics.median(r[key] for r in rows[arm])

    lines = [
        "## Recorder at the optimiser's full rate (`bench/recorder.py`)",
        "",
        f"APR 20 case 1, TLBO, population 4, {options.generations} generations (one report "
        f"each), {options.repeats} runs per arm, interleaved; wall time is the optimiser's own "
        "(RunResult), CPU time that of the optimiser process during the run (the steadier "
        "figure on a loaded machine). Each ratio compares an arm with the same run without "
        f"the recorder (the arm named in `against`); the slow subscriber takes {SLOW_SECONDS} s "
        "per message on ~/generation. The arms run forwards in one repeat and backwards in the "
        "next; *ratio* is of the medians, *paired CPU ratio* the median of each repeat's ratio.",
        "",
        "| arm | against | wall time (median) | ratio | optimiser CPU (median) | ratio "
        "| paired CPU ratio | reports/s | live | fetched | missing | recorder CPU per report |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def paired(arm: str, key: str) -> float:
        """The median over the repeats of an arm's figure over its baseline's in that repeat."""
        return statistics.median(
            r[key] / b[key] for r, b in zip(rows[arm], rows[AGAINST[arm]], strict=True)
        )

    for arm, runs in rows.items():
        wall, cpu = median(arm, "wall"), median(arm, "cpu")
        base, base_cpu = median(AGAINST[arm], "wall"), median(AGAINST[arm], "cpu")
        rate = statistics.median(r["published"] / r["wall"] for r in runs)
        head = (
            f"| {arm} | {AGAINST[arm]} | {wall:.2f} s | {wall / base:.2f} | {cpu:.2f} s "
            f"| {cpu / base_cpu:.2f} | {paired(arm, 'cpu'):.2f} "
        )
        if "recorder" not in arm:
            lines.append(f"{head}| {rate:.0f} | | | | |")
            continue
        live = [r["recorded"] - r["recovered"] for r in runs]
        lines.append(
            f"{head}| {rate:.0f} | "
            f"{min(live)}-{max(live)} | {min(r['recovered'] for r in runs)}-"
            f"{max(r['recovered'] for r in runs)} | {max(r['missing'] for r in runs)} | "
            f"{statistics.median(r['recorder_cpu'] / r['published'] for r in runs) * 1e6:.0f} us |"
        )
    complete = [r for arm in rows if "recorder" in arm for r in rows[arm] if r["missing"] == 0]
    if complete:
        best = max(r["published"] / r["wall"] for r in complete)
        lines += ["", f"Largest rate sustained with zero loss in the bag: {best:.0f} reports/s."]
    lines += [
        "",
        f"Recorder SIGKILLed mid-run: the journal held {kill['messages']} of "
        f"{kill['published']} reports, an unbroken prefix: {kill['unbroken']}; "
        f"`balancing-recorder --recover` made the bag in {kill['seconds']:.2f} s.",
    ]
    return lines


if __name__ == "__main__":
    sys.exit(main())
