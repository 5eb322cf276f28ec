"""``balancing-campaign SPEC.yaml``: run a campaign's runs on optimiser nodes through ROS.

Writes ``campaign.csv`` (one row per finished run, appended as runs finish) and ``summary.md``
(per group: best / median / mean / worst / std of the best fitness, as Table 2) into the output
folder. ``--launch [N]`` starts N optimiser nodes (default 1), the model node and the recorder
(its bags in the output folder too) on the graph of ``--domain``/``--network`` (a private
domain, localhost only, unless told otherwise) and stops them at the end; otherwise it uses the
nodes it finds (or the names given). The shared options mean what ``balancing_ros.cli.args``
says. SIGINT/SIGTERM stop the campaign: running goals are cancelled, finished rows stay, and
``--resume`` runs only the runs campaign.csv does not hold yet.
"""

from __future__ import annotations

import argparse
import copy
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from balancing_ros.cli.args import (
    add_graph_arguments,
    add_launch,
    add_output_dir,
    graph_or_error,
    join_graph,
)
from balancing_ros.cli.campaign.bag_check import BAG_COMPLETE, check_bag
from balancing_ros.cli.campaign.spec import CampaignRun, SpecError, load
from balancing_ros.cli.campaign.table import CampaignTable, Finished, row_of, summary
from balancing_ros.cli.launch import System, default_params_file

EXIT_INTERRUPTED = 130
BAG_TIMEOUT = 15.0


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="balancing-campaign", description=__doc__.splitlines()[0])
    parser.add_argument("spec", type=Path, help="campaign file (YAML: sweeps and/or runs)")
    add_launch(parser)
    parser.add_argument(
        "--optimizers",
        nargs="+",
        metavar="NAME",
        help="optimiser nodes to use (default: every node serving ~/optimize)",
    )
    add_output_dir(parser, "campaign", "campaign.csv, summary.md (with --launch: the bags, logs/)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep campaign.csv's rows and run only the others",
    )
    parser.add_argument(
        "--bags",
        type=Path,
        help="the recorder's output_dir, to check each run's bag (with --launch: --output-dir)",
    )
    parser.add_argument(
        "--params-file",
        type=Path,
        default=default_params_file(),
        help="with --launch: the nodes' parameters",
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=60.0,
        help="seconds to wait for the optimiser nodes",
    )
    parser.add_argument(
        "--silence-timeout",
        type=float,
        default=60.0,
        help="seconds without feedback or result after which a node counts as stopped",
    )
    add_graph_arguments(parser)
    args = parser.parse_args(argv)
    args.output_dir = Path(args.output_dir)
    return args


class Progress:
    """Runs done / total, elapsed and estimated remaining time: a line kept up to date on a
    terminal; every finished run is also printed as a line of its own."""

    def __init__(self, total: int, done: int, stream=sys.stderr) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.failed = 0
        self.start = time.monotonic()
        self.stream = stream
        self.tty = stream.isatty()
        self.closed = False

    def line(self) -> str:
        elapsed = time.monotonic() - self.start
        new = self.done - self.start_done
        left = self.total - self.done
        remaining = f"{elapsed / new * left:.0f} s" if new else "?"
        failed = f", {self.failed} failed" if self.failed else ""
        done = f"{self.done}/{self.total} runs done{failed}"
        return f"{done}, {elapsed:.0f} s elapsed, ~{remaining} remaining"

    def finished(self, text: str, ok: bool) -> None:
        self.done += 1
        self.failed += not ok
        clear = "\r\x1b[K" if self.tty else ""
        print(f"{clear}{text}", flush=True)
        self.show()

    def note(self, text: str) -> None:
        clear = "\r\x1b[K" if self.tty else ""
        print(f"{clear}{text}", flush=True)
        self.show()

    def show(self) -> None:
        if self.tty:
            self.stream.write(f"\r\x1b[K{self.line()}")
            self.stream.flush()

    def close(self) -> None:
        if self.tty and not self.closed:
            self.stream.write("\n")
        self.closed = True


@dataclass
class PendingBag:
    """A finished run waiting for its bag to be closed by the recorder."""

    row: dict[str, object]
    finished: Finished
    deadline: float


class Recording:
    """Finds each finished run's bag in the recorder's folder and checks it before the row is
    written; rows go to the table in the order their checks end."""

    def __init__(self, bags: Path | None, table: CampaignTable, progress: Progress) -> None:
        self.bags, self.table, self.progress = bags, table, progress
        self.pending: list[PendingBag] = []

    def add(self, finished: Finished) -> None:
        row = row_of(finished)
        if self.bags is None or not row["run_id"]:
            row["bag_check"] = "not checked (no --bags)" if self.bags is None else "no run, no bag"
            self._write(row)
            return
        self.pending.append(PendingBag(row, finished, time.monotonic() + BAG_TIMEOUT))

    def poll(self, final: bool = False) -> None:
        for item in list(self.pending):
            bag = self._find(str(item.row["run_id"]))
            if bag is None and not final and time.monotonic() < item.deadline:
                continue
            self.pending.remove(item)
            item.row["bag"] = "" if bag is None else str(bag)
            item.row["bag_check"] = check_bag(
                bag, item.finished.result, item.finished.publish_every
            )
            self._write(item.row)

    def finish(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.pending and time.monotonic() < deadline:
            self.poll()
            time.sleep(0.1)
        self.poll(final=True)

    def _find(self, run_id: str) -> Path | None:
        from balancing_ros.bag import safe_name
        from balancing_ros.bag.reader import run_id_of

        name = safe_name(run_id)
        assert self.bags is not None  # checked by the caller
        for index in range(10):
            path = self.bags / (name if index == 0 else f"{name}-{index}")
            if not (path / "metadata.yaml").is_file():
                return None
            if run_id_of(path) == run_id:
                return path
        return None

    def _write(self, row: dict[str, object]) -> None:
        self.table.append(row)
        ok = row["status"] == "succeeded" and row["bag_check"] == BAG_COMPLETE
        fitness = row.get("best_fitness", "")
        best = f"best {fitness:.6g}" if isinstance(fitness, float) else ""
        self.progress.finished(
            f"{row['run']} {row['model']} c{row['case']} {row['algorithm']} s{row['seed']}: "
            f"{row['status']} {best} on {row['node'] or '-'} (bag {row['bag_check']})"
            + (f": {row['message']}" if row["status"] != "succeeded" else ""),
            ok,
        )


def launch_params(source: Path, names: list[str], folder: Path) -> Path:
    """A params file giving every optimiser node name the optimiser's section of source."""
    document = yaml.safe_load(source.read_text()) or {}
    section = document.get("balancing_optimizer", {})
    for name in names:
        document[name.lstrip("/")] = copy.deepcopy(section)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "params.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.launch is not None and not args.params_file.is_file():
        print(f"error: params file {args.params_file} does not exist", file=sys.stderr)
        return 2
    try:
        runs = load(args.spec)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    output = args.output_dir
    table = CampaignTable(output / "campaign.csv")
    if (output / "campaign.csv").exists() and not args.resume:
        print(
            f"error: {table.path} exists: give --resume to continue it, or another --output-dir",
            file=sys.stderr,
        )
        return 2
    try:
        cut = table.start(args.resume)
        done_keys = table.finished_keys()
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if cut:
        print(
            f"warning: {table.path}: dropped {len(cut)} row(s) cut in the middle "
            f"({', '.join(cut)}): their runs are done again",
            file=sys.stderr,
        )
    todo = [run for run in runs if run.key() not in done_keys]
    if args.resume:
        print(
            f"resuming {table.path}: {len(runs) - len(todo)} of {len(runs)} runs done",
            flush=True,
        )
    if not todo:
        return finish(table, args.spec, len(runs), [], [])

    stop = threading.Event()
    received: list[int] = []

    def interrupt(sig: int, _: Any) -> None:
        received.append(sig)
        stop.set()

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    system = graph = None
    bags = args.bags
    if args.launch is None:
        try:
            join_graph(args)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    else:
        graph = graph_or_error(args, "balancing-campaign")
        if graph is None:
            return 2
        os.environ.update(graph.environment())
        bags = bags or output
        names = System(args.params_file, optimizers=args.launch).optimizer_node_names()
        system = System(
            launch_params(args.params_file, names, output / "logs"),
            optimizers=args.launch,
            output_dir=str(bags),
            extra_args=["-p", "min_subscribers:=1"],  # the recorder
            log_dir=output / "logs",
        )
        print(f"{graph.describe()}: {', '.join(names)}", flush=True)
        system.start()
    try:
        return run_campaign(args, runs, todo, table, bags, system, stop, received)
    finally:
        if system is not None:
            system.stop()
        if graph is not None:
            graph.release()


def launch_failure(system: System) -> str:
    """Why the launched nodes cannot serve ('' while they all run)."""
    failed = system.failed()
    if not failed:
        return ""
    logs = f"; see {system.log_dir}" if system.log_dir else ""
    return ", ".join(f"{name} exited with {code}" for name, code in failed) + logs


def run_campaign(
    args: argparse.Namespace,
    runs: list[CampaignRun],
    todo: list[CampaignRun],
    table: CampaignTable,
    bags: Path | None,
    system: System | None,
    stop: threading.Event,
    received: list[int],
) -> int:
    """Connect to the optimiser nodes, run ``todo``, write the summary; the exit status."""
    from balancing_ros.cli.campaign.dispatch import Dispatcher

    def exit_code(name: str) -> int | None:
        assert system is not None  # used only with launched nodes
        return next((p.poll() for n, p in system.processes if n == name), None)

    progress = Progress(len(runs), len(runs) - len(todo))
    recording = Recording(bags, table, progress)
    dispatcher = Dispatcher(
        note=progress.note,
        silence_timeout=args.silence_timeout,
        process_exit=exit_code if system else None,
    )
    try:
        try:
            names = dispatcher.connect(
                args.optimizers if not system else system.optimizer_node_names(),
                args.wait,
                launch_failure=(lambda: launch_failure(system)) if system else None,
                stop=stop,
            )
        except TimeoutError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_INTERRUPTED if received else 2
        print(
            f"{len(todo)} runs on {len(names)} optimiser nodes: {', '.join(names)}",
            flush=True,
        )
        start = time.monotonic()
        left = dispatcher.run(
            todo,
            on_finished=recording.add,
            stop=stop,
            on_sent=lambda run, node: progress.note(f"{run.label} -> {node}"),
            tick=lambda: _both(recording.poll, progress.show),
        )
        if stop.is_set():
            dispatcher.interrupt(timeout=15.0)
        recording.finish(timeout=BAG_TIMEOUT)
        progress.close()
        done = len(todo) - len(left)
        print(
            f"{done} runs in {time.monotonic() - start:.2f} s on {len(dispatcher.workers)} nodes",
            flush=True,
        )
    finally:
        dispatcher.close()
    return finish(table, args.spec, len(runs), left, received)


def finish(
    table: CampaignTable, spec: Path, total: int, left: list[CampaignRun], received: list[int]
) -> int:
    """Write summary.md; the exit status (0 all runs succeeded with complete bags, 1 not,
    130 interrupted)."""
    rows = table.read()
    summary_path = table.path.parent / "summary.md"
    summary_path.write_text(summary(rows, f"Campaign {spec.name}"))
    print(f"{len(rows)} of {total} runs in {table.path}; summary in {summary_path}")
    if received:
        print(f"interrupted: {len(left)} runs left, continue with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    bad = [r for r in rows if r["status"] != "succeeded" or r["bag_check"] != BAG_COMPLETE]
    return 1 if bad else 0


def _both(first: Callable[[], None], second: Callable[[], None]) -> None:
    first()
    second()


if __name__ == "__main__":
    sys.exit(main())
