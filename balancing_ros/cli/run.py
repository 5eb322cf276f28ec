"""``balancing-run``: one optimisation through ROS: send it, show progress, print the result.

The run goes to the optimiser's ``~/optimize`` action as one goal that carries its whole
configuration: the optimiser's run parameters, overridden by the options given on the command
line (the node's parameters stay as they are). With ``--launch`` it first brings up the model
node, optimiser node and recorder (as ``balancing-launch`` does: on a private ROS graph unless
told otherwise) and stops them afterwards. ``--in-process`` runs the same optimisation without
ROS, for comparison. The shared options (``--launch``, ``--output-dir``, ``--domain``,
``--network``) mean what ``balancing_ros.cli.args`` says.

SIGINT, SIGTERM and SIGHUP cancel the run: the command waits (bounded) for the cancelled run's
result and bag, stops the nodes it launched, prints the result and exits with 130, 143 or 129.
A second signal cuts the waits short. An optimiser that disappears during the run ends the
command with an error (exit 1) within seconds; a refused run (error_code of its result) exits 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from balancing_ros.cli.args import (
    add_graph_arguments,
    add_launch,
    add_output_dir,
    graph_or_error,
    join_graph,
)
from balancing_ros.cli.launch import System, default_params_file
from balancing_ros.cli.stop_signals import StopSignals
from balancing_ros.service.runs import RUN_PARAMETERS, STATUS_SUCCEEDED

OPTIMIZER = "/balancing_optimizer"
READY_TIMEOUT = 60.0  # seconds for the optimiser to come up (a loaded machine is slow)
CANCEL_WAIT = 15.0  # seconds to wait for a cancelled run's result
BAG_WAIT = 10.0  # seconds to wait for the recorder to close a run's bag
# the run parameters settable from the command line (weights: --weights, several values)
PARAMETER_OPTIONS = {
    s.name: {"integer": int, "double": float, "string": str}[s.type]
    for s in RUN_PARAMETERS
    if not s.type.endswith("_array")
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="balancing-run", description=__doc__.splitlines()[0])
    add_launch(parser)
    parser.add_argument("--params-file", type=Path, default=default_params_file())
    add_output_dir(parser, "bags", "the recorder's bags (without --launch: where to find them)")
    parser.add_argument("--model-nodes", type=int, default=1, help="with --launch: model nodes")
    parser.add_argument("--no-recorder", action="store_true", help="with --launch: no recorder")
    for name, kind in PARAMETER_OPTIONS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=kind, dest=name)
    parser.add_argument(
        "--weights", type=float, nargs="+", help="min-max weights, one per objective"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        help="seconds the run may take, then it is cancelled (default: no limit)",
    )
    parser.add_argument("--in-process", action="store_true", help="run without ROS")
    add_graph_arguments(parser)
    return parser.parse_args(argv)


def say(text: str, stream=None) -> None:
    """Print, ignoring a closed terminal (after SIGHUP) or pipe."""
    with contextlib.suppress(OSError):
        print(text, file=stream or sys.stdout, flush=True)


def error(text: str) -> None:
    say(f"error: {text}", sys.stderr)


def overrides(args: argparse.Namespace) -> dict[str, Any]:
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


def format_result(result: Any, bag: Path | None) -> str:
    """The run result as the lines balancing-run prints.

    Any RunResult (or an object with its fields) gives lines: a failed run without a result, a
    missing field, names and values of different lengths, NaN, a front without its designs.
    """
    get = lambda name, default: _field(result, name, default)  # noqa: E731
    status, message = str(get("status", "") or "unknown"), str(get("message", ""))
    lines = [
        f"run        {get('run_id', '')}",
        f"status     {status}" + (f" ({message})" if message else ""),
        f"model      {get('model', '')} case {get('case_id', '')}, {get('algorithm', '')}, "
        f"seed {get('seed', '')}",
        f"best       {_number(get('best_fitness', math.nan), '.6g')} "
        f"(violation {_number(get('best_violation', math.nan), '.3g')})",
        f"budget     {get('evaluations', 0)} evaluations, {get('generations', 0)} generations, "
        f"{_number(get('wall_time', math.nan), '.3f')} s",
    ]
    source = str(get("lower_bound_source", "") or "")
    if source:
        lines.append(
            f"bound      {_number(get('lower_bound', math.nan), '.6g')} ({source}), gap "
            f"{_number(get('gap', math.nan), '.3g')}"
        )
    objectives = _pairs(get("objective_names", ()), get("best_objectives", ()), "objective")
    if len(objectives) > 1:
        lines.append("objectives " + ", ".join(f"{n} = {_number(v, '.6g')}" for n, v in objectives))
    design = _pairs(get("parameter_names", ()), get("best_parameters", ()), "x")
    lines.append("design" + ("" if design else "     none"))
    lines += [f"  {name:<8} {_number(value, ' .6g')}" for name, value in design]
    front = _front(result)
    if front:
        lines.append(front)
    if bag is not None:
        lines.append(f"bag        {bag}")
    return "\n".join(lines)


def _field(result: Any, name: str, default: Any) -> Any:
    try:
        value = getattr(result, name)
    except Exception:  # a malformed result prints what it has
        return default
    return default if value is None else value


def _number(value: Any, spec: str) -> str:
    try:
        return format(float(value), spec)
    except (TypeError, ValueError, OverflowError):
        return repr(value)


def _sequence(values: Any) -> list[Any]:
    try:
        return list(values)
    except TypeError:
        return []


def _pairs(names: Any, values: Any, stem: str) -> list[tuple[str, Any]]:
    """(name, value) per value; a value without a name is called ``stem`` and its index."""
    names, values = _sequence(names), _sequence(values)
    return [
        (str(names[i]) if i < len(names) else f"{stem}{i + 1}", value)
        for i, value in enumerate(values)
    ]


def _front(result: Any) -> str:
    """The front line of a run with a front (designs, hypervolume), or ""."""
    try:
        size = int(_field(result, "front_size", 0))
    except (TypeError, ValueError):
        return ""
    if size <= 0:
        return ""
    text = f"front      {size} designs, hypervolume "
    text += _number(_field(result, "front_hypervolume", math.nan), ".6g")
    parameters = len(_sequence(_field(result, "front_parameters", ())))
    per_design = len(_sequence(_field(result, "parameter_names", ())))
    if parameters != size * per_design:
        text += f" ({parameters} parameter values, not {size} x {per_design})"
    return text


def find_bag(output_dir: Path, run_id: str, timeout: float, stop: Any | None = None) -> Path | None:
    """The closed bag of a run in the recorder's output folder (waits up to timeout, or until
    the ``stop`` event is set)."""
    from balancing_ros.bag import list_bags
    from balancing_ros.bag.reader import run_id_of

    deadline = time.monotonic() + timeout
    while True:
        if output_dir.is_dir():
            for bag in list_bags(output_dir):
                if run_id_of(bag) == run_id:
                    return bag
        if time.monotonic() > deadline or (stop is not None and stop.is_set()):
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


def params_file_config(path: Path) -> dict[str, Any]:
    """The optimiser's run settings from a params file (the fields RunConfig knows)."""
    params = params_file_parameters(path)
    known = {s.name for s in RUN_PARAMETERS}
    values = {k: v for k, v in params.items() if k in known}
    if "weights" in values:
        values["weights"] = tuple(float(w) for w in values["weights"])  # type: ignore[attr-defined]
    return values


def run_in_process(args: argparse.Namespace, stop: StopSignals) -> int:
    from balancing_ros.service.model_service import settings_from_flat
    from balancing_ros.service.run_bounds import run_bound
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
        error(str(exc))
        return 2
    seed = resolve_seed(config.seed)
    progress = Progress(config.generations or None)
    outcome = execute_run(
        config,
        model,
        seed=seed,
        run_id=new_run_id(config, seed),
        on_generation=lambda i: progress.update(i.generation, i.nfev, i.fun),
        cancel=stop.requested,
        bound=run_bound(model, config),
    )
    progress.finish()
    say(format_result(SimpleNamespace(**outcome.summary()), None))
    if stop.requested.is_set():
        return stop.exit_code
    return 0 if outcome.status == STATUS_SUCCEEDED else 1


class Run:
    """What one run through ROS came to: exit code, result (if any) and run id (if started)."""

    def __init__(self, code: int, result: Any | None = None, run_id: str = "") -> None:
        self.code, self.result, self.run_id = code, result, run_id


def alone(client: Any, private: bool) -> bool:
    """False (after saying why) when more than one optimiser of the name is on the graph.

    Their replies cannot be told apart: a run started on one would be followed on the other.
    On a shared graph the count is taken once discovery has been quiet for half a second (best
    effort: an optimiser still undiscovered is not counted); a private graph has no others.
    """
    count = client.optimizer_nodes() if private else client.settled_optimizer_nodes()
    if count > 1:
        error(
            f"{count} nodes are called {OPTIMIZER} on ROS_DOMAIN_ID="
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}: their replies cannot be told apart; "
            "use a domain of your own (balancing-run --launch picks a private one)"
        )
    return count <= 1


GOAL_FIELDS = ("model", "case_id", "algorithm", "population_size", "generations",
               "max_evaluations", "seed", "weights", "wall_time_limit", "criterion")  # fmt: skip


def goal_from(node_values: Mapping[str, Any], values: Mapping[str, Any]) -> Any:
    """The Optimize goal of a run: the node's run parameters, overridden by ``values`` (run
    parameters by name; any other name goes to the goal's ``parameters``, for this run only).
    A model named in ``values`` without a case gets case 0: the node picks its case."""
    from balancing_interfaces.action import Optimize

    chosen = {**node_values, **values}
    if "model" in values and "case_id" not in values:
        chosen["case_id"] = 0  # the node's case_id, or the one case of a model with one
    extra = {n: v for n, v in values.items() if n not in GOAL_FIELDS}
    fields: dict[str, Any] = {n: chosen[n] for n in GOAL_FIELDS if chosen.get(n) is not None}
    if "weights" in fields:
        fields["weights"] = [float(w) for w in fields["weights"]]
    return Optimize.Goal(**fields, parameters=json.dumps(extra, sort_keys=True) if extra else "")


def drive(
    client: Any,
    args: argparse.Namespace,
    system: System | None,
    stop: StopSignals,
    private: bool = False,
) -> Run:
    """Send the run's goal, follow it to its result (cancel it when told to).

    ``private``: the nodes are on a domain reserved for them (no other optimiser to expect).
    """
    from balancing_ros.cli.client import OptimizerGone
    from balancing_ros.cli.ros_client import refusal

    if not client.wait_ready(READY_TIMEOUT, system, stop.requested):
        if stop.requested.is_set():
            say(f"balancing-run: {stop.first.name} before the run started: stopped", sys.stderr)
            return Run(stop.exit_code)
        failed = ", ".join(f"{n} exited with {c}" for n, c in (system.failed() if system else []))
        error("the optimiser node is not available" + (f" ({failed})" if failed else ""))
        return Run(2)
    if not alone(client, private):
        return Run(2)
    values = overrides(args)
    if args.launch:
        # hold the run until this client (and the recorder) receive its messages
        values["min_subscribers"] = 1 if args.no_recorder else 2
    goal = goal_from(client.get_parameters(client.optimizer, GOAL_FIELDS), values)
    progress = Progress(int(goal.generations) or None)
    if stop.requested.is_set():
        say(f"balancing-run: {stop.first.name} before the run started: stopped", sys.stderr)
        return Run(stop.exit_code)
    if not alone(client, private=True):  # looked at again, without waiting
        return Run(2)
    run = client.run_goal(goal)
    if run.rejected:
        error(f"the optimiser rejected the goal of {client.optimizer}/optimize")
        return Run(2)
    started = False

    def on_report(report: Any) -> None:
        nonlocal started
        if not started:
            started = True
            say(f"started run {report.run_id}")
        progress.update(report.generation, report.evaluations, report.best_fitness)

    code = 0
    try:
        limit = args.timeout if args.timeout is not None else float("inf")
        result = client.follow(run, limit, on_report, stop=stop.requested)
        if result is not None and refusal(result):
            progress.finish()
            error(f"the optimiser refused to start: {result.message}")
            return Run(2)
        if result is not None and not started and result.run_id:
            started = True
            say(f"started run {result.run_id}")
        if result is None:
            progress.finish()
            what = run.run_id or "the run"
            if stop.requested.is_set():
                say(f"balancing-run: {stop.first.name}: cancelling {what}", sys.stderr)
                code = stop.exit_code
            else:
                error(f"the run took longer than {args.timeout} s: cancelling {what}")
                code = 1
            client.cancel_goal(run)
            result = client.follow(run, CANCEL_WAIT, on_report, stop=stop.hurry)
            if result is None:
                error(f"no result for the cancelled run {what} within {CANCEL_WAIT} s")
    except OptimizerGone as exc:
        progress.finish()
        error(f"{exc}; run {run.run_id or '(not started)'} has no result")
        return Run(stop.exit_code if stop.requested.is_set() else 1, None, run.run_id)
    progress.finish()
    if code == 0 and (result is None or result.status != STATUS_SUCCEEDED):
        code = 1
    return Run(code, result, run.run_id)


def run_through_ros(args: argparse.Namespace, stop: StopSignals) -> int:
    from balancing_ros.cli.client import OptimizerClient

    system = graph = None
    if args.launch is not None and args.launch != 1:
        error("balancing-run --launch starts one optimiser (balancing-campaign runs on several)")
        return 2
    if not args.launch:
        try:
            join_graph(args)
        except ValueError as exc:
            error(str(exc))
            return 2
    else:
        graph = graph_or_error(args, "balancing-run")
        if graph is None:
            return 2
        os.environ.update(graph.environment())  # this client joins the nodes' graph
        say(f"balancing-run: {graph.describe()}")
        system = System(
            args.params_file,
            recorder=not args.no_recorder,
            model_nodes=args.model_nodes,
            output_dir=args.output_dir,
            log_dir=Path(tempfile.mkdtemp(prefix="balancing-launch-")),
            env=os.environ,
        )
    bag = None
    want_bag = not args.no_recorder
    try:
        if system is not None:
            system.start()
        with OptimizerClient(OPTIMIZER) as client:
            try:
                private = graph is not None and graph.reservation is not None
                run = drive(client, args, system, stop, private)
            except TimeoutError as exc:  # a service call without a reply
                error(str(exc))
                run = Run(stop.exit_code if stop.requested.is_set() else 1)
        if run.run_id and want_bag:
            bag = find_bag(Path(args.output_dir), run.run_id, BAG_WAIT, stop.hurry)
    finally:
        if system is not None:
            system.stop()
        if graph is not None:
            graph.release()
    if run.run_id and want_bag and bag is None and system is not None:
        bag = find_bag(Path(args.output_dir), run.run_id, 2.0)  # closed when the recorder stopped
    if run.result is not None:
        say(format_result(run.result, bag))
    elif run.run_id:
        lines = [f"run        {run.run_id}", "status     no result"]
        say("\n".join(lines + ([f"bag        {bag}"] if bag else [])))
    return run.code


def main(argv: Sequence[str] | None = None) -> int:
    with StopSignals() as stop:
        args = parse_args(argv)
        if args.in_process:
            return run_in_process(args, stop)
        return run_through_ros(args, stop)


if __name__ == "__main__":
    sys.exit(main())
