"""Is a run's bag complete? Every GenerationReport the run published, and its RunResult (no ROS).

The generations a run must have reported are checked here; the recorder's own count
(``balancing_ros.bag.completeness``: reports published, recovered, duplicates) is checked too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from balancing_ros.bag.completeness import completeness
from balancing_ros.bag.reader import BagError, Run, read_runs
from balancing_ros.bag.writer import custom_data

#: The bag_check value of a bag that holds every report of the run and its result.
BAG_COMPLETE = "complete"


#: Methods whose first report is generation 1 (local searches report their restarts); the others
#: report the initial population as generation 0.
FIRST_GENERATION = {"nm": 1, "cg": 1}


def missing_from_run(
    run: Run | None, algorithm: str, publish_every: int, generations: int, evaluations: int
) -> list[str]:
    """What a run's bag lacks: [] when complete, else one phrase per problem.

    A run reports generations first..``generations`` (the result's count; first is 0, or 1 for
    ``FIRST_GENERATION``'s methods); the optimiser publishes those that are multiples of
    ``publish_every`` and always the last. A run that evaluated nothing reports nothing. ``run``
    is the run as ``balancing_ros.bag.reader.read_runs`` gives it (None: not in the bag).
    """
    if run is None:
        return ["the run is not in the bag"]
    expected: set[int] = set()
    if evaluations > 0:
        first = FIRST_GENERATION.get(algorithm, 0)
        expected = {g for g in range(first, generations + 1) if g % publish_every == 0}
        expected.add(generations)
    seen = [int(report.generation) for report in run.generations]
    problems = []
    missing = sorted(expected - set(seen))
    if missing:
        shown = ", ".join(map(str, missing[:5])) + (", ..." if len(missing) > 5 else "")
        problems.append(f"{len(missing)} of {len(expected)} reports missing (generations {shown})")
    extra = len(seen) - len(set(seen)) + len(set(seen) - expected)
    if extra:
        problems.append(f"{extra} unexpected or repeated reports")
    if run.result is None:
        problems.append("no RunResult")
    elif int(run.result.generations) != generations:
        problems.append(f"RunResult says {run.result.generations} generations, not {generations}")
    return problems


def check_bag(path: Path | None, result: Any, publish_every: int) -> str:
    """``complete`` or what is wrong with the bag of a run (campaign.csv's bag_check); result is
    the run's RunResult as the campaign received it."""
    if path is None:
        return "missing: no bag for the run"
    try:
        runs = {run.run_id: run for run in read_runs(path)}
        metadata = custom_data(path) if path.is_dir() else {}
    except BagError as exc:
        return f"unreadable: {exc}"
    run = runs.get(result.run_id)
    problems = missing_from_run(
        run,
        result.algorithm,
        publish_every,
        int(result.generations),
        int(result.evaluations),
    )
    if run is not None:  # the recorder's own account: what it fetched, what it could not
        recorded = completeness(run, path, metadata)
        if not recorded.complete and not problems:
            problems.append(recorded.describe().removeprefix("incomplete: "))
    return "incomplete: " + "; ".join(problems) if problems else BAG_COMPLETE
