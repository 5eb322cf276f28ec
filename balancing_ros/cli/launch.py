"""``balancing-launch``: start the model node, optimiser node and recorder as processes.

Each node runs from its console script with a params file, on a private ROS graph unless told
otherwise (see balancing_ros.cli.graph; ``--output-dir``, ``--domain`` and ``--network`` mean what
``balancing_ros.cli.args`` says). The nodes die with the launcher: each is started in a
process group of its own (a Ctrl-C on the terminal reaches only the launcher, which stops them
in order) with the kernel's parent-death signal set, so even a SIGKILLed launcher takes them
along. SIGINT, SIGTERM and SIGHUP stop every node; the launcher waits until all have exited.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from balancing_ros.cli.args import add_graph_arguments, add_output_dir, graph_or_error
from balancing_ros.cli.stop_signals import StopSignals

STOP_TIMEOUT = 10.0
DIE_WITH_PARENT = Path(__file__).resolve().parent / "die_with_parent.py"
KINDS = (
    "generation",
    "result",
    "best_design_markers",
    "worst_configuration",
    "worst_configuration_unbalanced",
)
"""The recorded topics of each optimiser node (``nodes.qos.KINDS``)."""


def default_params_file() -> Path:
    """The installed config/balancing.yaml, or the source tree's."""
    source = Path(__file__).resolve().parents[2] / "config" / "balancing.yaml"
    if source.exists():
        return source
    installed = Path(sys.prefix) / "share" / "balancing_ros" / "config" / "balancing.yaml"
    return installed


def script(name: str) -> str:
    """Path of a console script next to the running interpreter (the venv's bin folder)."""
    candidate = Path(sys.executable).parent / name
    return str(candidate) if candidate.exists() else name


def dying_with_this_process(command: list[str]) -> list[str]:
    """The command wrapped so that the kernel sends it SIGTERM when this process dies (Linux).

    The parent-death signal fires when the *thread* that started the child ends: start nodes
    from a thread that lives as long as they should (the main thread).
    """
    if not sys.platform.startswith("linux"):
        return command
    return [sys.executable, "-I", "-S", str(DIE_WITH_PARENT), str(os.getpid()), *command]


class System:
    """The processes of a running system; a context manager that stops them on exit.

    ``env`` is the nodes' whole environment (default: this process's).
    """

    def __init__(
        self,
        params_file: Path,
        *,
        recorder: bool = True,
        model_nodes: int = 1,
        output_dir: str | None = None,
        extra_args: Sequence[str] = (),
        log_dir: Path | None = None,
        env: Mapping[str, str] | None = None,
        optimizers: int = 1,
    ) -> None:
        self.params_file = params_file
        self.recorder = recorder
        self.model_nodes = model_nodes
        self.output_dir = output_dir
        self.extra_args = list(extra_args)
        self.log_dir = log_dir
        self.env = dict(env) if env is not None else None
        self.optimizers = optimizers
        self.processes: list[tuple[str, subprocess.Popen]] = []

    def model_node_names(self) -> list[str]:
        if self.model_nodes == 1:
            return ["/balancing_model"]
        return [f"/balancing_model_{i}" for i in range(self.model_nodes)]

    def optimizer_node_names(self) -> list[str]:
        """``/balancing_optimizer``, or ``/balancing_optimizer_0``... for several optimisers."""
        if self.optimizers == 1:
            return ["/balancing_optimizer"]
        return [f"/balancing_optimizer_{i}" for i in range(self.optimizers)]

    def commands(self) -> list[tuple[str, list[str]]]:
        base = ["--ros-args", "--params-file", str(self.params_file)]
        commands = []
        for name in self.model_node_names():
            remap = [] if self.model_nodes == 1 else ["-r", f"__node:={name.lstrip('/')}"]
            commands.append((name, [script("balancing-model-node"), *base, *remap]))
        optimizer = [script("balancing-optimizer-node"), *base]
        if self.model_nodes > 1:
            names = ",".join(f'"{n}"' for n in self.model_node_names())
            optimizer += ["-p", "evaluator:=remote", "-p", f"model_nodes:=[{names}]"]
        for name in self.optimizer_node_names():
            remap = [] if self.optimizers == 1 else ["-r", f"__node:={name.lstrip('/')}"]
            commands.append((name, optimizer + self.extra_args + remap))
        if self.recorder:
            recorder = [script("balancing-recorder"), *base, "-p", "create_output_dir:=true"]
            if self.optimizers > 1:
                topics = [f"{n}/{t}" for n in self.optimizer_node_names() for t in KINDS]
                recorder += ["-p", f"topics:=[{','.join(topics)}]"]
            if self.output_dir:
                recorder += ["-p", f"output_dir:={self.output_dir}"]
            commands.append(("/balancing_recorder", recorder))
        return commands

    def start(self) -> None:
        """Start every node, each in a process group of its own, dying with this process."""
        for name, command in self.commands():
            output = None
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                output = (self.log_dir / f"{name.strip('/')}.log").open("w")
            proc = subprocess.Popen(
                dying_with_this_process(command),
                env=self.env,
                stdin=subprocess.DEVNULL,
                stdout=output,
                stderr=subprocess.STDOUT if output else None,
                process_group=0,
            )
            if output is not None:
                output.close()  # the child has its own copy
            self.processes.append((name, proc))

    def pids(self) -> dict[str, int]:
        return {name: proc.pid for name, proc in self.processes}

    def failed(self) -> list[tuple[str, int]]:
        """Processes that have exited, with their exit codes."""
        return [(n, p.returncode) for n, p in self.processes if p.poll() is not None]

    def signal_all(self, sig: int) -> None:
        for _, proc in self.processes:
            if proc.poll() is None:
                proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT) -> int:
        """Signal every process, wait for all; return 0 when all exited with 0.

        A process still running after STOP_TIMEOUT seconds is killed (and reported).
        """
        self.signal_all(sig)
        deadline = time.monotonic() + STOP_TIMEOUT
        code = 0
        for name, proc in self.processes:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                print(f"{name} did not stop within {STOP_TIMEOUT} s: killed", file=sys.stderr)
                proc.kill()
                proc.wait()
            if proc.returncode not in (0, -signal.SIGINT, -signal.SIGTERM):
                code = 1
        return code

    def __enter__(self) -> System:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="balancing-launch", description=__doc__.splitlines()[0])
    parser.add_argument("--params-file", type=Path, default=default_params_file())
    parser.add_argument("--no-recorder", action="store_true", help="do not start the recorder")
    parser.add_argument(
        "--model-nodes", type=int, default=1, help="number of model nodes (>1: remote evaluation)"
    )
    add_output_dir(parser, None, "the recorder's bags", "the recorder's output_dir parameter")
    add_graph_arguments(parser)
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the nodes until a stop signal (exit 128 + its number) or a node exits (exit 1)."""
    with StopSignals() as stop:
        args = parse_args(argv)
        if not args.params_file.exists():
            print(f"error: params file {args.params_file} does not exist", file=sys.stderr)
            return 2
        if args.model_nodes < 1:
            print("error: --model-nodes must be at least 1", file=sys.stderr)
            return 2
        graph = graph_or_error(args, "balancing-launch")
        if graph is None:
            return 2
        system = System(
            args.params_file,
            recorder=not args.no_recorder,
            model_nodes=args.model_nodes,
            output_dir=args.output_dir,
            env={**os.environ, **graph.environment()},
        )
        try:
            print(f"balancing-launch: {graph.describe()}", flush=True)
            system.start()
            started = ", ".join(f"{n} (pid {p})" for n, p in system.pids().items())
            print(f"balancing-launch: started {started}", flush=True)
            while not stop.requested.wait(0.1) and not system.failed():
                pass
            for name, code in system.failed():
                print(f"balancing-launch: {name} exited with {code}", file=sys.stderr)
        finally:
            code = system.stop(signal.SIGINT)  # what the nodes handle, whatever was received
            graph.release()
        if stop.requested.is_set():
            return stop.exit_code if code == 0 else 1
        return 1


if __name__ == "__main__":
    sys.exit(main())
