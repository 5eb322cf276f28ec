"""``balancing-launch``: start the model node, optimiser node and recorder as processes.

Each node runs from its console script with a params file; SIGINT/SIGTERM are forwarded to all
of them and the launcher waits until they have exited (exit code 0 when all exited cleanly).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

STOP_TIMEOUT = 10.0
KINDS = ("generation", "result")


def default_params_file() -> Path:
    """The installed config/balancing.yaml, or the source tree's."""
    source = Path(__file__).resolve().parent.parent / "config" / "balancing.yaml"
    if source.exists():
        return source
    installed = Path(sys.prefix) / "share" / "balancing_ros" / "config" / "balancing.yaml"
    return installed


def script(name: str) -> str:
    """Path of a console script next to the running interpreter (the venv's bin folder)."""
    candidate = Path(sys.executable).parent / name
    return str(candidate) if candidate.exists() else name


class System:
    """The processes of a running system; a context manager that stops them on exit."""

    def __init__(
        self,
        params_file: Path,
        *,
        recorder: bool = True,
        model_nodes: int = 1,
        output_dir: str | None = None,
        extra_args: Sequence[str] = (),
        log_dir: Path | None = None,
        optimizers: int = 1,
    ) -> None:
        self.params_file = params_file
        self.recorder = recorder
        self.model_nodes = model_nodes
        self.output_dir = output_dir
        self.extra_args = list(extra_args)
        self.log_dir = log_dir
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
        for name, command in self.commands():
            output = None
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                output = (self.log_dir / f"{name.strip('/')}.log").open("w")
            proc = subprocess.Popen(
                command, stdout=output, stderr=subprocess.STDOUT if output else None
            )
            self.processes.append((name, proc))

    def failed(self) -> list[tuple[str, int]]:
        """Processes that have exited, with their exit codes."""
        return [(n, p.returncode) for n, p in self.processes if p.poll() is not None]

    def signal_all(self, sig: int) -> None:
        for _, proc in self.processes:
            if proc.poll() is None:
                proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT) -> int:
        """Signal every process, wait for all; return 0 when all exited with 0."""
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
    parser.add_argument("--output-dir", help="the recorder's output_dir")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if not args.params_file.exists():
        print(f"error: params file {args.params_file} does not exist", file=sys.stderr)
        return 2
    if args.model_nodes < 1:
        print("error: --model-nodes must be at least 1", file=sys.stderr)
        return 2
    system = System(
        args.params_file,
        recorder=not args.no_recorder,
        model_nodes=args.model_nodes,
        output_dir=args.output_dir,
    )
    received: list[int] = []

    def forward(sig: int, _: object) -> None:
        received.append(sig)

    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    system.start()
    print(
        f"balancing-launch: started {', '.join(n for n, _ in system.processes)} (pid {os.getpid()})"
    )
    while not received and not system.failed():
        time.sleep(0.1)
    for name, code in system.failed():
        print(f"balancing-launch: {name} exited with {code}", file=sys.stderr)
    code = system.stop(received[0] if received else signal.SIGINT)
    return code if received else 1


if __name__ == "__main__":
    sys.exit(main())
