"""campaign.csv (one row per finished run, appended as runs finish) and its Markdown summary."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from balancing_ros.cli.campaign.bag_check import BAG_COMPLETE
from balancing_ros.cli.campaign.spec import KEY_COLUMNS, CampaignRun, run_key

COLUMNS = (
    "run", "run_id", *KEY_COLUMNS, "status", "message", "best_fitness", "best_violation",
    "evaluations", "generations", "wall_time", "node", "attempts", "bag", "bag_check",
    "best_parameters", "best_objectives",
)  # fmt: skip
GROUP_COLUMNS = tuple(c for c in KEY_COLUMNS if c != "seed")


@dataclass
class Finished:
    """A run's end as campaign.csv records it (before its bag is checked)."""

    run: CampaignRun
    status: str
    message: str
    node: str = ""
    attempts: int = 1
    publish_every: int = 1
    result: Any | None = None  # the RunResult, when the node sent one


def row_of(finished: Finished) -> dict[str, object]:
    """A campaign.csv row from a dispatcher's Finished."""
    run: CampaignRun = finished.run
    row: dict[str, object] = {"run": run.label, **run.columns(), "status": finished.status,
                              "message": finished.message, "node": finished.node,
                              "attempts": finished.attempts, "run_id": "", "bag": ""}  # fmt: skip
    result = finished.result
    if result is not None:
        row.update(
            run_id=result.run_id, best_fitness=float(result.best_fitness),
            best_violation=float(result.best_violation), evaluations=int(result.evaluations),
            generations=int(result.generations), wall_time=float(result.wall_time),
            best_parameters=" ".join(repr(float(v)) for v in result.best_parameters),
            best_objectives=" ".join(repr(float(v)) for v in result.best_objectives),
        )  # fmt: skip
    return row


class CampaignTable:
    """campaign.csv in an output folder: rows are appended and flushed one by one.

    A row cut in the middle (the last line without its end, or with fewer or more fields than
    the header: a campaign killed while writing it) is not a finished run: ``read`` leaves it
    out, and ``start`` with resume drops it from the table, so its run is done again and its
    new row appended.
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
        """(complete rows, rows cut in the middle) written so far; none without a file.

        Raises ValueError naming the file when it is not a readable campaign table.
        """
        try:
            text = self.path.read_bytes().decode("utf-8")
        except FileNotFoundError:
            return [], []
        except OSError as exc:
            raise ValueError(
                f"{self.path}: cannot read the campaign table: {exc.strerror}"
            ) from None
        except UnicodeDecodeError as exc:
            raise ValueError(
                f"{self.path}: not a campaign table (not UTF-8 text: byte "
                f"0x{exc.object[exc.start]:02x} at offset {exc.start}); move it away or give "
                "another --output-dir"
            ) from None
        try:
            reader = csv.DictReader(io.StringIO(text, newline=""))
            if reader.fieldnames is None:
                return [], []
            missing = set(COLUMNS) - set(reader.fieldnames)
            if missing:
                raise ValueError(
                    f"{self.path}: not a campaign table (missing {', '.join(sorted(missing))})"
                )
            rows = list(reader)
        except csv.Error as exc:
            raise ValueError(f"{self.path}: not a campaign table ({exc})") from None
        ended = text.endswith(("\n", "\r"))  # else the last row was cut while written
        cut = [
            None in row or None in row.values() or (i == len(rows) - 1 and not ended)
            for i, row in enumerate(rows)
        ]
        complete = [row for row, c in zip(rows, cut, strict=True) if not c]
        return complete, [row for row, c in zip(rows, cut, strict=True) if c]

    def read(self) -> list[dict[str, str]]:
        """The complete rows written so far (none when the file does not exist)."""
        return self.rows()[0]

    def finished_keys(self) -> set[str]:
        return {run_key(row) for row in self.read()}

    def start(self, resume: bool) -> list[str]:
        """A new table (header only), or, with resume, keep the rows of the runs that ran (a row
        without a run id, e.g. "no optimiser node left", is dropped and its run done again, as
        is a row cut in the middle). Returns the labels (``run``) of the rows cut in the middle
        that were dropped."""
        complete, partial = self.rows() if resume else ([], [])
        kept = [row for row in complete if row["run_id"]]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as stream:
            writer = csv.DictWriter(stream, COLUMNS)
            writer.writeheader()
            writer.writerows(kept)
        return [str(row.get("run") or "?") for row in partial]

    def append(self, row: Mapping[str, object]) -> None:
        with self.path.open("a", newline="") as stream:
            csv.DictWriter(stream, COLUMNS).writerow({c: _text(row.get(c, "")) for c in COLUMNS})
            stream.flush()


def _text(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def summary(rows: Iterable[Mapping[str, str]], title: str = "Campaign summary") -> str:
    """Per group (every setting but the seed): best / median / mean / worst / std of the best
    fitness of the succeeded runs (as Table 2), with counts, evaluations and wall time."""
    groups: dict[tuple[str, ...], list[Mapping[str, str]]] = {}
    for row in sorted(rows, key=lambda r: r["run"]):
        groups.setdefault(tuple(row[c] for c in GROUP_COLUMNS), []).append(row)
    lines = [
        f"# {title}",
        "",
        "best fitness of the runs that succeeded (one objective: its value; several: the "
        "criterion); std with ddof 1; bags: complete / recorded.",
        "",
        "| model | case | algorithm | options | weights | budget | runs | succeeded | best "
        "| median | mean | worst | std | evaluations | s/run | bags |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for values, members in groups.items():
        group = dict(zip(GROUP_COLUMNS, values, strict=True))
        ok = [r for r in members if r["status"] == "succeeded"]
        fitness = np.array([_number(r["best_fitness"]) for r in ok])
        stats = ["-"] * 5
        if len(fitness):
            std = fitness.std(ddof=1) if len(fitness) > 1 else 0.0
            stats = [
                f"{v:.6g}"
                for v in (
                    fitness.min(),
                    np.median(fitness),
                    fitness.mean(),
                    fitness.max(),
                    std,
                )
            ]
        evaluations = [int(_number(r["evaluations"])) for r in ok]
        used = "-" if not evaluations else (
            str(min(evaluations)) if min(evaluations) == max(evaluations)
            else f"{min(evaluations)}-{max(evaluations)}"
        )  # fmt: skip
        seconds = [_number(r["wall_time"]) for r in ok]
        per_run = f"{np.mean(seconds):.3f}" if seconds else "-"
        bags = sum(r["bag_check"] == BAG_COMPLETE for r in members)
        cells = [
            group["model"], group["case"], group["algorithm"], group["options"] or "-",
            group["weights"] or "-", group["budget"], str(len(members)), str(len(ok)), *stats,
            used, per_run, f"{bags}/{len(members)}",
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    failed = [
        r
        for members in groups.values()
        for r in members
        if r["status"] != "succeeded" or r["bag_check"] != BAG_COMPLETE
    ]
    if failed:
        lines += [
            "",
            "## Runs to look at",
            "",
            "| run | status | message | bag |",
            "|---|---|---|---|",
        ]
        for r in failed:
            lines.append(f"| {r['run']} | {r['status']} | {r['message']} | {r['bag_check']} |")
    return "\n".join(lines) + "\n"
