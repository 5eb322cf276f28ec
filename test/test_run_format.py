"""balancing-run's result lines for any RunResult: failed, empty, inconsistent (no DDS)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest
from balancing_interfaces.msg import RunResult

from balancing_ros.cli.run import format_result
from balancing_ros.service.runs import RunConfig, RunOutcome


def result(**fields: object) -> RunResult:
    message = RunResult()
    message.run_id, message.model, message.algorithm = "r1", "puma560", "pareto"
    for name, value in fields.items():
        setattr(message, name, value)
    return message


def lines(text: str) -> dict[str, str]:
    return {line.split(None, 1)[0]: line for line in text.splitlines() if line.strip()}


def test_a_failed_run_with_empty_arrays_prints_status_failed_and_its_message() -> None:
    failed = result(
        status="failed",
        message="MemoryError: Unable to allocate 7.28 TiB",
        best_fitness=math.nan,
        best_violation=math.nan,
        parameter_names=["x1", "x2", "x3", "x4"],
        objective_names=["M1", "M2", "R1", "R2"],
    )
    text = format_result(failed, None)
    assert lines(text)["status"] == "status     failed (MemoryError: Unable to allocate 7.28 TiB)"
    assert "best       nan (violation nan)" in text
    assert "design     none" in text


@pytest.mark.parametrize(
    ("names", "values", "shown"),
    [
        (["x1", "x2"], [1.0, 2.0, 3.0], ["x1", "x2", "x3"]),  # names shorter than values
        (["a", "b", "c"], [1.0], ["a"]),  # values shorter than names
        ([], [0.5, math.nan], ["x1", "x2"]),
    ],
)
def test_names_and_values_of_different_lengths_print_every_value(
    names: list[str], values: list[float], shown: list[str]
) -> None:
    text = format_result(
        result(status="succeeded", parameter_names=names, best_parameters=values), None
    )
    design = text.split("design\n", 1)[1].splitlines()
    assert [line.split()[0] for line in design] == shown
    assert design[-1].split()[1] == f"{values[-1]:.6g}"


def test_objectives_without_names_are_numbered() -> None:
    text = format_result(result(status="succeeded", best_objectives=[1.0, math.inf, 3.0]), None)
    assert (
        lines(text)["objectives"] == "objectives objective1 = 1, objective2 = inf, objective3 = 3"
    )


def test_a_front_without_parameters_is_said_to_be_incomplete() -> None:
    text = format_result(
        result(
            status="succeeded",
            parameter_names=["x1", "x2"],
            best_parameters=[1.0, 2.0],
            front_size=3,
            front_hypervolume=0.5,
        ),
        Path("bags/r1"),
    )
    assert (
        lines(text)["front"]
        == "front      3 designs, hypervolume 0.5 (0 parameter values, not 3 x 2)"
    )
    assert lines(text)["bag"] == "bag        bags/r1"


def test_an_object_with_missing_or_odd_fields_still_prints() -> None:
    text = format_result(SimpleNamespace(status="failed", best_fitness="n/a", front_size="x"), None)
    assert "status     failed" in text and "best       'n/a'" in text and "front" not in text


def test_the_in_process_summary_of_a_failed_run_prints() -> None:
    outcome = RunOutcome(
        run_id="r2", config=RunConfig(algorithm="pareto"), seed=1, status="failed",
        message="MemoryError", result=None, wall_time=23.0,
        parameter_names=("x1", "x2"), objective_names=("M1", "M2"),
    )  # fmt: skip
    text = format_result(SimpleNamespace(**outcome.summary()), None)
    assert lines(text)["status"] == "status     failed (MemoryError)"
    assert "design     none" in text
