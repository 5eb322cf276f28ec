"""``balancing-run``: trigger one optimisation through ROS, show progress, print the result.

With ``--launch`` it first brings up the model node, optimiser node and recorder (as
``balancing-launch`` does) and stops them afterwards. Options given on the command line set the
optimiser's parameters for this run (through its parameter service). ``--in-process`` runs the
same optimisation without ROS, for comparison.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

from balancing_ros.cli.launch import System, default_params_file
from balancing_ros.service.runs import RUN_PARAMETERS, STATUS_SUCCEEDED

OPTIMIZER = "/balancing_optimizer"
# the run parameters settable from the command line (weights: --weights, several values)
PARAMETER_OPTIONS = {
    s.name: {"integer": int, "double": float, "string": str}[s.type]
    for s in RUN_PARAMETERS
    if not s.type.endswith("_array")
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="balancing-run", description=__doc__.splitlines()[0])
    parser.add_argument("--launch", action="store_true", help="start the nodes, stop them after")
    parser.add_argument("--params-file", type=Path, default=default_params_file())
    parser.add_argument("--output-dir", default="bags", help="where the recorder writes bags")
    parser.add_argument("--model-nodes", type=int, default=1, help="with --launch: model nodes")
    parser.add_argument("--no-recorder", action="store_true", help="with --launch: no recorder")
    for name, kind in PARAMETER_OPTIONS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=kind, dest=name)
    parser.add_argument(
        "--weights", type=float, nargs="+", help="min-max weights, one per objective"
    )
    parser.add_argument(
        "--timeout", type=float, default=600.0, help="seconds to wait for the result"
    )
    parser.add_argument("--in-process", action="store_true", help="run without ROS")
    return parser.parse_args(argv)


def overrides(args: argparse.Namespace) -> dict[str, object]:
    values = {n: getattr(args, n) for n in PARAMETER_OPTIONS if getattr(args, n) is not None}
    if args.weights is not None:
        values["weights"] = [float(w) for w in args.weights]
    return values


class Progress:
    """A progress bar on a terminal, a plain line every tenth of the run otherwise."""

    def __init__(self, total: int | None, stream=sys.stdout) -> None:
        self.total = total
        self.stream = stream
        self.tty = stream.isatty()
        self.last_decile = -1

    def update(self, generation: int, evaluations: int, best: float) -> None:
        text = f"generation {generation}" + (f"/{self.total}" if self.total else "")
        text += f"  evaluations {evaluations}  best {best:.6g}"
        if self.tty:
            width = 30
            done = int(width * generation / self.total) if self.total else 0
            bar = "#" * min(done, width) + "-" * (width - min(done, width))
            self.stream.write(f"\r[{bar}] {text}")
            self.stream.flush()
            return
        decile = int(10 * generation / self.total) if self.total else generation // 10
        if decile != self.last_decile:
            self.last_decile = decile
            print(text, file=self.stream, flush=True)

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")


def format_result(result: object, bag: Path | None) -> str:
    """The run result as the lines balancing-run prints."""
    lines = [
        f"run        {result.run_id}",
        f"status     {result.status}" + (f" ({result.message})" if result.message else ""),
        f"model      {result.model} case {result.case_id}, {result.algorithm}, seed {result.seed}",
        f"best       {result.best_fitness:.6g} (violation {result.best_violation:.3g})",
        f"budget     {result.evaluations} evaluations, {result.generations} generations, "
        f"{result.wall_time:.3f} s",
    ]
    if len(result.best_objectives) > 1:
        pairs = zip(result.objective_names, result.best_objectives, strict=True)
        lines.append("objectives " + ", ".join(f"{n} = {v:.6g}" for n, v in pairs))
    lines.append("design")
    for name, value in zip(result.parameter_names, result.best_parameters, strict=True):
        lines.append(f"  {name:<8} {value: .6g}")
    if bag is not None:
        lines.append(f"bag        {bag}")
    return "\n".join(lines)


def find_bag(output_dir: Path, run_id: str, timeout: float) -> Path | None:
    """The closed bag of a run in the recorder's output folder (waits up to timeout)."""
    from balancing_ros.bag import list_bags
    from balancing_ros.bag.reader import run_id_of

    deadline = time.monotonic() + timeout
    while True:
        if output_dir.is_dir():
            for bag in list_bags(output_dir):
                if run_id_of(bag) == run_id:
                    return bag
        if time.monotonic() > deadline:
            return None
        time.sleep(0.1)


def params_file_parameters(path: Path, node: str = OPTIMIZER) -> dict[str, object]:
    """A node's parameters in a params file, flat (``a.b.c``): its own section over ``/**``."""
    import yaml

    with path.open() as stream:
        document = yaml.safe_load(stream) or {}
    if not isinstance(document, dict):
        raise ValueError(f"{path} is not a ROS params file (a mapping of node names)")
    flat: dict[str, object] = {}
    for section in ("/**", node.lstrip("/"), node):
        params = (document.get(section) or {}).get("ros__parameters") or {}
        flat |= _flatten(params)
    return flat


def _flatten(params: dict[str, object], prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out |= _flatten(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def params_file_config(path: Path) -> dict[str, object]:
    """The optimiser's run settings from a params file (the fields RunConfig knows)."""
    from balancing_ros.service.runs import RUN_PARAMETERS

    params = params_file_parameters(path)
    known = {s.name for s in RUN_PARAMETERS}
    values = {k: v for k, v in params.items() if k in known}
    if "weights" in values:
        values["weights"] = tuple(float(w) for w in values["weights"])  # type: ignore[attr-defined]
    return values


def run_in_process(args: argparse.Namespace) -> int:
    from balancing_ros.service.model_service import settings_from_flat
    from balancing_ros.service.runs import (
        RunConfig,
        check_config,
        execute_run,
        new_run_id,
        resolve_seed,
    )

    try:
        config = RunConfig(**{**params_file_config(args.params_file), **overrides(args)})
        settings = settings_from_flat(params_file_parameters(args.params_file))
        model = check_config(config, settings)
    except (OSError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seed = resolve_seed(config.seed)
    progress = Progress(config.generations or None)
    outcome = execute_run(
        config,
        model,
        seed=seed,
        run_id=new_run_id(config, seed),
        on_generation=lambda i: progress.update(i.generation, i.nfev, i.fun),
    )
    progress.finish()
    print(format_result(SimpleNamespace(**outcome.summary()), None))
    return 0 if outcome.status == STATUS_SUCCEEDED else 1


def run_through_ros(args: argparse.Namespace) -> int:
    from balancing_ros.cli.client import OptimizerClient

    system = None
    if args.launch:
        system = System(
            args.params_file,
            recorder=not args.no_recorder,
            model_nodes=args.model_nodes,
            output_dir=args.output_dir,
            log_dir=Path(tempfile.mkdtemp(prefix="balancing-launch-")),
        )
        system.start()
    try:
        with OptimizerClient(OPTIMIZER) as client:
            if not client.wait_ready(timeout=30.0, system=system):
                print("error: the optimiser node is not available", file=sys.stderr)
                return 2
            values = overrides(args)
            if args.launch:
                # hold the run until this client (and the recorder) receive its messages
                values["min_subscribers"] = 1 if args.no_recorder else 2
            if values:
                reason = client.set_parameters(values)
                if reason:
                    print(f"error: parameters refused: {reason}", file=sys.stderr)
                    return 2
            total = client.get_parameter("generations")
            progress = Progress(int(total) if total else None)
            ok, run_id = client.start()
            if not ok:
                print(f"error: the optimiser refused to start: {run_id}", file=sys.stderr)
                return 2
            print(f"started run {run_id}", flush=True)
            result = client.wait_result(
                run_id,
                timeout=args.timeout,
                on_report=lambda r: progress.update(r.generation, r.evaluations, r.best_fitness),
            )
            progress.finish()
            if result is None:
                print(f"error: no result within {args.timeout} s", file=sys.stderr)
                client.cancel()
                return 1
        bag = None
        if not args.no_recorder:
            bag = find_bag(Path(args.output_dir), result.run_id, timeout=10.0)
        print(format_result(result, bag))
        return 0 if result.status == STATUS_SUCCEEDED else 1
    finally:
        if system is not None:
            system.stop()


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.in_process:
        return run_in_process(args)
    return run_through_ros(args)


if __name__ == "__main__":
    sys.exit(main())
