"""Report on a recorded run (no ROS needed): summary, convergence plot, designs in objective space.

``balancing-report BAG [--output DIR]`` prints each run's summary and writes
``<name>-convergence.png`` (best fitness against generation and against evaluations, log scale
when every value is positive) and, for runs with several objectives, ``<name>-objectives.png``
(each generation's best design in every pair of objectives, and a multi-objective run's front).
DIR defaults to the bag's folder; in a bag of several runs each run's name is its id, made
file-safe, with a hash of the id when that changed it (so ids "a b" and "a_b" never share a
file). Values that cannot be plotted (not finite, or beyond +-1e300) are left out of the
figures and counted in the summary. Every bag that cannot be shown (unreadable, without the
project's topics, or with messages that cannot be plotted) exits 2 with a one-line reason. The
summary says whether the bag holds every report the run published ("incomplete: 299 of 3001
reports missing"); with ``--strict`` an incomplete run exits 1. An MCAP file cut short is shown
from the messages before the cut, with a warning that says how many were read; a folder without
``metadata.yaml`` exits 2 saying how to get it back (``balancing-recorder --recover`` for a
journal beside it, or the folder's ``.mcap`` file given instead).

For a run whose model has a URDF (rebuilt from the run's settings) the summary goes on with the
balance (``report_balance``: per balanced joint max |torque| before and after, the reduction,
the fraction of the URDF's effort limit, the added mass and inertia, the spring forces) and
``<name>-torques.png`` draws each balanced joint's torque against its angle, before and after;
for other runs these parts are left out. ``--urdf OUT.urdf`` writes the run's URDF with its
best design (or ``--design``) built in, and with springs ``OUT.springs.yaml`` beside it
(``export.runs.write_balanced``); when that cannot be done (another model, a failed run, an
unwritable path, a design of the wrong length) it exits 2 with the reason and writes nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from balancing_ros.bag import BagError, Completeness, Run, read_runs, safe_name
from balancing_ros.bag.completeness import completeness
from balancing_ros.bag.reader import TruncatedBag
from balancing_ros.bag.writer import custom_data
from balancing_ros.cli.report_balance import balance, torque_figure
from balancing_ros.export.balanced_urdf import STEEL_DENSITY, ExportError, NoDescription
from balancing_ros.export.runs import run_export, write_balanced

PLOTTABLE = 1e300
"""Largest magnitude plotted: beyond it matplotlib cannot place ticks."""


class ReportError(Exception):
    """A run that cannot be shown."""


def _fmt(value: float) -> str:
    return f"{value:.10g}"


def _plottable(values: np.ndarray) -> np.ndarray:
    """Mask of values that can be plotted: finite and within +-PLOTTABLE."""
    return np.isfinite(values) & (np.abs(values) <= PLOTTABLE)


def _text(label: str) -> str:
    """A label matplotlib shows as written (a ``$`` would start mathtext)."""
    return label.replace("$", r"\$")


def _names(given: list[str], count: int, prefix: str) -> list[str]:
    """The recorded names of count values, numbered names for values without one."""
    names = list(given)[:count]
    return names + [f"{prefix}{i + 1}" for i in range(len(names), count)]


def figure_name(run_id: str) -> str:
    """A file-safe name for a run id, distinct for distinct ids."""
    name = safe_name(run_id)
    if name == run_id:
        return name
    return f"{name}-{hashlib.sha256(run_id.encode()).hexdigest()[:8]}"


def summary(run: Run, bag: Path | None = None, check: Completeness | None = None) -> str:
    """The run's settings and outcome as aligned text lines (``check``: the bag's completeness)."""
    last = run.last
    if last is None:
        return f"run {run.run_id}: no messages"
    rows = [("run", run.run_id)]
    if bag is not None:
        rows.append(("bag", str(bag)))
    rows.append(("model", f"{last.model} case {last.case_id}" if last.case_id else last.model))
    rows += [("algorithm", last.algorithm), ("seed", str(last.seed))]
    result = run.result
    if result is not None:
        rows.append(("status", result.status + (f": {result.message}" if result.message else "")))
    else:
        rows.append(("status", "incomplete (no result in the bag)"))
    if check is not None:
        rows.append(("recording", check.describe()))
    rows.append(("best fitness", _fmt(last.best_fitness)))
    rows.append(("violation", _fmt(last.best_violation)))
    source = str(getattr(last, "lower_bound_source", "") or "")
    bound = float(getattr(last, "lower_bound", math.nan))
    gap = float(getattr(last, "gap", math.nan))
    rows.append(("lower_bound", f"{_fmt(bound)} ({source})" if source else "none"))
    rows.append(("gap", _fmt(gap) if source else "none"))
    rows.append(("parameters", ""))
    values = list(last.best_parameters)
    names = _names(last.parameter_names, len(values), "x")
    rows += [(f"  {name}", _fmt(value)) for name, value in zip(names, values, strict=True)]
    if len(last.best_objectives):
        rows.append(("objectives", ""))
        values = list(last.best_objectives)
        names = _names(last.objective_names, len(values), "f")
        rows += [(f"  {name}", _fmt(value)) for name, value in zip(names, values, strict=True)]
    rows.append(("evaluations", str(last.evaluations)))
    generations = result.generations if result is not None else last.generation
    rows.append(("generations", f"{generations} ({len(run.generations)} reports recorded)"))
    rows.append(("wall time", f"{result.wall_time:.3f} s" if result is not None else "unknown"))
    fitness = np.array([r.best_fitness for r in run.generations], dtype=float)
    unplotted = int(np.count_nonzero(~_plottable(fitness)))
    if unplotted:
        rows.append(("not plotted", f"{unplotted} fitness values (not finite or beyond 1e300)"))
    width = max(len(key) for key, _ in rows)
    return "\n".join(f"{key:<{width}}  {value}".rstrip() for key, value in rows)


def _title(run: Run) -> str:
    last = run.last
    case = f" case {last.case_id}" if last.case_id else ""
    return _text(f"{last.model}{case}, {last.algorithm}, seed {last.seed}")


def convergence_figure(run: Run) -> Figure:
    """Best fitness against generation and against evaluations."""
    reports = sorted(run.generations, key=lambda r: r.generation)
    generation = np.array([r.generation for r in reports], dtype=float)
    evaluations = np.array([r.evaluations for r in reports], dtype=float)
    best = np.array([r.best_fitness for r in reports], dtype=float)
    keep = _plottable(best)
    generation, evaluations, best = generation[keep], evaluations[keep], best[keep]
    log = best.size > 0 and bool(np.all(best > 0))
    fig = Figure(figsize=(10, 4), layout="constrained")
    FigureCanvasAgg(fig)
    for ax, x, label in zip(
        fig.subplots(1, 2, sharey=True),
        (generation, evaluations),
        ("generation", "evaluations"),
        strict=True,
    ):
        ax.plot(x, best, marker="." if len(x) < 60 else None)
        ax.set_xlabel(label)
        ax.grid(True, which="both", alpha=0.3)
        if log:
            ax.set_yscale("log")
    fig.axes[0].set_ylabel("best fitness")
    fig.suptitle(f"Convergence: {_title(run)}")
    return fig


def _front(run: Run, k: int) -> np.ndarray:
    """The result's Pareto front (front_size, k), its plottable rows; (0, k) without one."""
    result = run.result
    size = int(getattr(result, "front_size", 0) or 0) if result is not None else 0
    values = np.asarray(getattr(result, "front_objectives", []), dtype=float)
    if size == 0 or values.size != size * k:
        return np.zeros((0, k))
    front = values.reshape(size, k)
    return front[np.all(_plottable(front), axis=1)]


def objectives_figure(run: Run) -> Figure | None:
    """Each generation's best design in every pair of objectives, and a multi-objective run's
    front; None with fewer than two objectives."""
    reports = sorted(run.generations, key=lambda r: r.generation)
    if not reports or len(reports[-1].best_objectives) < 2:
        return None
    k = len(reports[-1].best_objectives)
    names = _names(reports[-1].objective_names, k, "f")
    kept = [
        r
        for r in reports
        if len(r.best_objectives) == k and bool(np.all(_plottable(np.asarray(r.best_objectives))))
    ]
    if not kept:
        return None
    values = np.array([r.best_objectives for r in kept], dtype=float)
    generation = [r.generation for r in kept]
    front = _front(run, k)
    pairs = list(itertools.combinations(range(len(names)), 2))
    cols = min(3, len(pairs))
    rows = math.ceil(len(pairs) / cols)
    fig = Figure(figsize=(4 * cols + 1, 3.6 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    points = None
    for ax, (i, j) in zip(axes, pairs, strict=False):
        points = ax.scatter(values[:, i], values[:, j], c=generation, cmap="viridis", s=14)
        ax.scatter(values[-1, i], values[-1, j], marker="*", s=160, c="red", label="final best")
        if len(front):
            ax.scatter(front[:, i], front[:, j], marker="x", s=24, c="black", label="front")
        ax.set_xlabel(_text(names[i]))
        ax.set_ylabel(_text(names[j]))
        ax.grid(True, alpha=0.3)
    for ax in axes[len(pairs) :]:
        ax.set_visible(False)
    axes[0].legend(loc="best")
    assert points is not None  # at least one pair
    fig.colorbar(points, ax=list(axes[: len(pairs)]), label="generation")
    fig.suptitle(f"Best design per generation in objective space: {_title(run)}")
    return fig


def balance_part(run: Run, density: float = STEEL_DENSITY) -> tuple[list[str], Figure | None]:
    """The balance lines and the torque figure of a run whose model has a URDF; ([], None) for
    another model, a reason line for a run whose balance cannot be shown."""
    try:
        part = balance(run_export(run), density)
    except NoDescription:
        return [], None
    except ExportError as exc:
        return [f"balance      not shown: {' '.join(str(exc).split())}"], None
    return part.lines, torque_figure(part.torques, _title(run))


def write_report(
    bag: Path, output: Path | None = None, density: float = STEEL_DENSITY
) -> tuple[list[Run], list[Path], dict[str, list[str]]]:
    """Read a bag, write its figures; returns the runs, the files written and each run's
    balance lines (by run id)."""
    runs = [run for run in read_runs(bag) if run.last is not None]
    if not runs:
        raise BagError(f"{bag}: no run in the bag")
    folder = output or (bag if bag.is_dir() else bag.parent)
    folder.mkdir(parents=True, exist_ok=True)
    base = bag.name if bag.is_dir() else bag.stem
    written, balances = [], {}
    for run in runs:
        stem = base if len(runs) == 1 else f"{base}-{figure_name(run.run_id)}"
        try:
            summary(run)
            figures = {"convergence": convergence_figure(run) if run.generations else None}
            figures["objectives"] = objectives_figure(run)
            balances[run.run_id], figures["torques"] = balance_part(run, density)
            rendered = {}
            for kind, fig in figures.items():
                if fig is not None:
                    fig.canvas.draw()
                    rendered[kind] = fig
        except (ValueError, TypeError, IndexError, OverflowError, RuntimeError) as exc:
            reason = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise ReportError(f"{bag}: cannot plot run {run.run_id!r}: {reason}") from None
        for kind, fig in rendered.items():
            path = folder / f"{stem}-{kind}.png"
            fig.savefig(path, dpi=110)
            written.append(path)
    return runs, written, balances


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="balancing-report", description="Summarise a recorded optimisation run and plot it."
    )
    parser.add_argument("bag", type=Path, help="bag folder (or .mcap / .db3 file)")
    parser.add_argument("--output", type=Path, help="folder for the PNG files (default: the bag's)")
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 when a run's bag lacks reports or its result"
    )
    parser.add_argument(
        "--urdf",
        type=Path,
        metavar="OUT",
        help="write the run's URDF with its design built in (and OUT.springs.yaml with springs)",
    )
    parser.add_argument(
        "--design",
        type=float,
        nargs="+",
        metavar="X",
        help="the design to write with --urdf (default: the run's best), in the run's variables",
    )
    parser.add_argument(
        "--density",
        type=float,
        default=STEEL_DENSITY,
        help="kg/m^3 of the counterweights' spheres in the URDF (default: steel, 7850)",
    )
    parser.add_argument("--run", metavar="RUN_ID", help="with --urdf: the run of a bag of several")
    options = parser.parse_args(args)  # args: after the program name; None: sys.argv
    if options.design is not None and options.urdf is None:
        parser.error("--design needs --urdf")
    exported: list[Path] = []
    if options.urdf is not None:
        try:
            exported = write_balanced(
                options.bag, options.urdf, options.design, options.density, options.run
            )
        except ExportError as exc:
            print("error: " + " ".join(str(exc).split()), file=sys.stderr)
            return 2
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TruncatedBag)
            runs, written, balances = write_report(options.bag, options.output, options.density)
    except (BagError, ReportError) as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: cannot write the figures: {exc}", file=sys.stderr)
        return 2
    for warning in caught:
        if issubclass(warning.category, TruncatedBag):
            print("warning: " + " ".join(str(warning.message).split()), file=sys.stderr)
        else:
            warnings.showwarning(
                warning.message, warning.category, warning.filename, warning.lineno
            )
    metadata = custom_data(options.bag) if options.bag.is_dir() else {}
    checks = [completeness(run, options.bag, metadata) for run in runs]
    print(
        "\n\n".join(
            "\n".join([summary(r, options.bag, c), *balances.get(r.run_id, [])])
            for r, c in zip(runs, checks, strict=True)
        )
    )
    for path in written:
        print(f"figure      {path}")
    for path in exported:
        print(f"written     {path}")
    incomplete = [check for check in checks if not check.complete]
    for check in incomplete:
        print(f"warning: run {check.run_id}: {check.describe()}", file=sys.stderr)
    return 1 if options.strict and incomplete else 0


if __name__ == "__main__":
    sys.exit(main())
