"""Is a run's bag complete, and how many reports does it lack? (No ROS needed.)

A run publishes ``reports_published`` GenerationReports (its RunResult says how many, and the
recorder writes it into the bag's ``custom_data`` with ``missing_reports``). A bag is complete
when it holds the run's result and that many distinct reports, without duplicates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from balancing_ros.bag.reader import BagError, Run, read_runs
from balancing_ros.bag.writer import PUBLISHED_KEY, RECOVERED_KEY, RUN_ID_KEY, custom_data


@dataclass(frozen=True)
class Completeness:
    """What a bag holds of one run, against what the run published."""

    path: Path
    run_id: str
    reports: list  # the distinct GenerationReports (decoded), in generation order
    has_result: bool
    reports_published: int | None  # None: unknown (no result and no recorder metadata)
    reports_recovered: int  # fetched from the optimiser after the run (recorder metadata)
    duplicates: int  # reports of a generation already in the bag

    @property
    def reports_recorded(self) -> int:
        return len(self.reports)

    @property
    def reports_missing(self) -> int | None:
        if self.reports_published is None:
            return None
        return max(0, self.reports_published - self.reports_recorded)

    @property
    def complete(self) -> bool:
        return self.has_result and self.reports_missing == 0 and self.duplicates == 0

    def describe(self) -> str:
        """One line: ``complete: 3001 of 3001 reports`` or why it is incomplete."""
        if self.complete:
            return f"complete: {self.reports_recorded} of {self.reports_published} reports"
        problems = []
        if self.reports_missing:
            problems.append(f"{self.reports_missing} of {self.reports_published} reports missing")
        elif self.reports_published is None:
            problems.append(f"{self.reports_recorded} reports, how many were published unknown")
        if self.duplicates:
            problems.append(f"{self.duplicates} duplicate reports")
        if not self.has_result:
            problems.append("no result in the bag")
        return "incomplete: " + ", ".join(problems)


def completeness(run: Run, path: Path, metadata: dict | None = None) -> Completeness:
    """The completeness of one run read from a bag (``metadata``: the bag's custom_data)."""
    metadata = metadata or {}
    ours = metadata.get(RUN_ID_KEY) == run.run_id
    by_generation: dict[int, object] = {}
    for report in run.generations:
        by_generation.setdefault(int(report.generation), report)
    published: int | None = None
    if ours and PUBLISHED_KEY in metadata:
        published = int(metadata[PUBLISHED_KEY])
    elif run.result is not None:
        counted = int(getattr(run.result, "reports_published", 0))
        if counted or run.result.generations == 0:
            published = counted
    return Completeness(
        path=path,
        run_id=run.run_id,
        reports=[by_generation[g] for g in sorted(by_generation)],
        has_result=run.result is not None,
        reports_published=published,
        reports_recovered=int(metadata.get(RECOVERED_KEY, 0)) if ours else 0,
        duplicates=len(run.generations) - len(by_generation),
    )


def check_runs(path: Path | str) -> list[Completeness]:
    """The completeness of every run in a bag; raises BagError for an unreadable bag."""
    path = Path(path)
    metadata = custom_data(path) if path.is_dir() else {}
    return [completeness(run, path, metadata) for run in read_runs(path)]


def check_bag(path: Path | str) -> Completeness:
    """The completeness of a run's bag (the recorder's run, or the bag's only run).

    Raises BagError for an unreadable bag, one without runs, or several runs and no recorder
    metadata to tell which one the bag is for.
    """
    runs = check_runs(path)
    wanted = custom_data(Path(path)).get(RUN_ID_KEY) if Path(path).is_dir() else None
    chosen = [c for c in runs if c.run_id == wanted] or (runs if len(runs) == 1 else [])
    if not chosen:
        raise BagError(f"{path}: holds {len(runs)} runs; name one with check_runs")
    return chosen[0]
