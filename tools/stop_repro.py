"""Signal a node right after a one-shot client process queried it; count the late stops.

Usage: ``python tools/stop_repro.py [--trials N] [--parallel K] [--signal INT|TERM] [--dump]
[--node balancing-model-node]``; run it beside ``tools/cpu_burners.sh start 2``. Each trial
starts the node on a domain of its own, runs a separate rclpy process that waits for the node's
``list_parameters`` service, calls it and exits (what ``ros2 param list`` does), then signals
the node and times its exit. A node still running after ``--late`` seconds counts as late;
with ``--dump`` the node runs under faulthandler and a late one prints every thread's stack
(SIGUSR1) before it is killed.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from balancing_ros.cli.domains import reserve_domain

BIN = Path(sys.executable).parent
# The node under faulthandler, with a thread that reports a context shut down (by rclpy's own
# signal handling) while the process goes on running, with every thread's stack.
DUMPING = (
    "import faulthandler, signal, sys, threading, time\n"
    "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
    "import rclpy\n"
    "def watch():\n"
    "    while not rclpy.ok():\n"
    "        time.sleep(0.05)\n"
    "    while rclpy.ok():\n"
    "        time.sleep(0.05)\n"
    "    time.sleep(2.0)\n"
    "    print('watchdog: the context was shut down 2 s ago; still running:', file=sys.stderr)\n"
    "    faulthandler.dump_traceback(all_threads=True)\n"
    "threading.Thread(target=watch, daemon=True).start()\n"
    "from importlib.metadata import entry_points\n"
    "main = entry_points(group='console_scripts')[sys.argv[1]].load()\n"
    "sys.argv = sys.argv[1:]\n"
    "sys.exit(main())\n"
)


def one_shot_client(node: str) -> int:
    """Wait for ``node``'s list_parameters service, call it once, exit (0: answered)."""
    import rclpy
    from rcl_interfaces.srv import ListParameters

    rclpy.init()
    client_node = rclpy.create_node(f"stop_repro_client_{os.getpid()}")
    client = client_node.create_client(ListParameters, f"{node}/list_parameters")
    try:
        if not client.wait_for_service(timeout_sec=60.0):
            return 1
        future = client.call_async(ListParameters.Request())
        rclpy.spin_until_future_complete(client_node, future, timeout_sec=30.0)
        return 0 if future.done() else 1
    finally:
        client_node.destroy_node()
        rclpy.try_shutdown()


def trial(args: argparse.Namespace, index: int, logs: Path) -> tuple[int, float, str]:
    """One start, query, signal; (index, seconds from signal to exit or -1, log path)."""
    with reserve_domain() as reservation:
        env = dict(
            os.environ,
            ROS_DOMAIN_ID=str(reservation.domain),
            ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
            PYTHONUNBUFFERED="1",
        )
        log = logs / f"{index}.log"
        command = (
            [sys.executable, "-c", DUMPING, args.node] if args.dump else [str(BIN / args.node)]
        )
        with log.open("w") as out:
            node = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            client = subprocess.run(
                [sys.executable, __file__, "--client", args.node_name],
                env=env,
                capture_output=True,
                timeout=120,
                check=False,
            )
            if client.returncode != 0:
                print(f"[{index}] client failed: {client.stderr.decode()[-300:]}")
            sent = time.monotonic()
            node.send_signal(getattr(signal, f"SIG{args.signal}"))
            try:
                node.wait(args.late)
                return index, time.monotonic() - sent, str(log)
            except subprocess.TimeoutExpired:
                if args.dump:
                    node.send_signal(signal.SIGUSR1)
                    time.sleep(1.0)
                try:
                    node.wait(args.grace)
                    return index, time.monotonic() - sent, str(log)
                except subprocess.TimeoutExpired:
                    return index, -1.0, str(log)
        finally:
            if node.poll() is None:
                node.kill()
                node.wait()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--client", help=argparse.SUPPRESS)
    parser.add_argument("--trials", type=int, default=35)
    parser.add_argument("--parallel", type=int, default=3)
    parser.add_argument("--signal", choices=("INT", "TERM"), default="INT")
    parser.add_argument("--node", default="balancing-model-node")
    parser.add_argument("--node-name", default="/balancing_model")
    parser.add_argument("--late", type=float, default=3.0, help="seconds after which it is late")
    parser.add_argument("--grace", type=float, default=30.0, help="then wait this much more")
    parser.add_argument("--dump", action="store_true")
    parser.add_argument(
        "--ignore-sigint",
        action="store_true",
        help="start the nodes with SIGINT ignored, as a script's `node &` does",
    )
    args = parser.parse_args()
    if args.client:
        return one_shot_client(args.client)
    if args.ignore_sigint:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by the nodes (and ignored here)
    logs = Path(tempfile.mkdtemp(prefix="stop_repro-"))
    late = 0
    with ThreadPoolExecutor(args.parallel) as pool:
        for index, seconds, log in pool.map(lambda i: trial(args, i, logs), range(args.trials)):
            if seconds < 0 or seconds > args.late:
                late += 1
                shown = "never (killed)" if seconds < 0 else f"{seconds:.1f} s"
                print(f"[{index}] late: stopped after {shown}; log {log}", flush=True)
            else:
                print(f"[{index}] stopped after {seconds:.2f} s", flush=True)
    print(f"{late} of {args.trials} late (over {args.late} s); logs in {logs}")
    return 1 if late else 0


if __name__ == "__main__":
    sys.exit(main())
