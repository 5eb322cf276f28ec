"""Replay of the first seed's Appendix: one TLBO iteration on the sphere, Tables A1-A5.

The Appendix's random numbers are injected through TLBO's own hooks (a scripted ``TLBORandom``);
every printed number of Tables A2-A5 is compared to its printed precision.
"""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.toy import ToyModel, appendix_sphere
from balancing_ros.optimizers import minimize
from balancing_ros.optimizers.problem import Problem
from balancing_ros.optimizers.scalarisation import Scalarisation
from balancing_ros.optimizers.tlbo import (
    TLBORandom,
    accept,
    learner_candidates,
    teacher_candidates,
)

# Printed tables: rows of (x1, x2, f) as printed, so that each value carries its precision.
TABLE_A1 = [("-55", "36", "4321"), ("0", "41", "1681"), ("96", "-86", "16612"),
            ("-64", "31", "5057"), ("-18", "-27", "1053")]  # fmt: skip
TABLE_A2 = [("-60.684", "23.26", "4224"), ("-5.684", "28.26", "830.9"),
            ("90.32", "-98.74", "17907"), ("-69.68", "18.26", "5189"),
            ("-23.68", "-39.74", "2140")]  # fmt: skip
TABLE_A3 = [("-60.684", "23.26", "4224"), ("-5.684", "28.26", "830.9"), ("96", "-86", "16612"),
            ("-64", "31", "5057"), ("-18", "-27", "1053")]  # fmt: skip
TABLE_A4 = [("-16.134", "27.86", "1036"), ("41.55", "25.74", "2389"),
            ("3.66", "-31.72", "1020"), ("-61.31", "23.88", "4330"),
            ("-110.3", "27.28", "12919")]  # fmt: skip
TABLE_A5 = [("-16.13", "27.86", "1036"), ("-5.684", "28.26", "830.9"),
            ("3.66", "-31.72", "1020"), ("-61.31", "23.88", "4330"),
            ("-18", "-27", "1053")]  # fmt: skip
PRINTED_MEAN = ("-8.2", "-1")
# Interactions 1&2, 2&4, 3&5, 4&1, 5&3 (0-based partners of learners 1..5).
PARTNERS = np.array([1, 3, 4, 0, 2])


class AppendixRandom(TLBORandom):
    """The Appendix's numbers: r = (0.58, 0.49), TF = 1; pairs as printed, r = (0.81, 0.92)."""

    def __init__(self) -> None:
        super().__init__(np.random.default_rng(0))

    def teacher_r(self, n: int, m: int) -> np.ndarray:
        return np.broadcast_to([0.58, 0.49], (n, m))

    def teaching_factor(self, n: int) -> np.ndarray:
        return np.ones(n)

    def partners(self, n: int) -> np.ndarray:
        return PARTNERS

    def learner_r(self, n: int, m: int) -> np.ndarray:
        return np.broadcast_to([0.81, 0.92], (n, m))


def table(rows: list[tuple[str, str, str]]) -> tuple[np.ndarray, np.ndarray]:
    values = np.array([[float(v) for v in row] for row in rows])
    return values[:, :2], values[:, 2]


def assert_printed(values: np.ndarray, printed: list[tuple[str, ...]] | tuple[str, ...]) -> None:
    """Each value equals its printed counterpart to the printed number of decimals."""
    flat_text = [t for row in printed for t in (row if isinstance(row, tuple) else (row,))]
    flat = np.ravel(values)
    assert len(flat) == len(flat_text)
    for value, text in zip(flat, flat_text, strict=True):
        decimals = len(text.split(".")[1]) if "." in text else 0
        assert abs(value - float(text)) <= 0.5 * 10.0**-decimals + 1e-9, (value, text)


def with_f(X: np.ndarray) -> np.ndarray:
    return np.column_stack([X, (X**2).sum(axis=1)])


def run_appendix(bounds: str) -> tuple[ToyModel, object]:
    model = appendix_sphere()
    A1, _ = table(TABLE_A1)
    result = minimize(
        model,
        "tlbo",
        seed=0,
        population_size=5,
        generations=1,
        initial_population=A1,
        random_numbers=AppendixRandom(),
        bounds=bounds,
    )
    return model, result


def test_table_a1_objective_and_mean() -> None:
    A1, f1 = table(TABLE_A1)
    assert_printed(with_f(A1), TABLE_A1)
    assert_printed(A1.mean(axis=0), PRINTED_MEAN)
    assert int(np.argmin(f1)) == 4  # learner 5 is the teacher


def test_one_iteration_replays_tables_a2_a4_a5() -> None:
    model, result = run_appendix(bounds="none")
    assert len(model.batches) == 3  # A1, then the teacher batch (A2), then the learner batch (A4)
    assert_printed(with_f(model.batches[1]), TABLE_A2)
    assert_printed(with_f(model.batches[2]), TABLE_A4)
    assert_printed(with_f(result.population), TABLE_A5)
    assert_printed(result.population_fitness, [row[2] for row in TABLE_A5])
    assert result.nfev == 15
    assert result.nit == 1
    assert_printed(result.x, TABLE_A5[1][:2])
    assert_printed(result.fun, (TABLE_A5[1][2],))
    assert_printed(result.history.fun, ("1053", "830.9"))
    assert result.history.nfev.tolist() == [5, 15]


def test_teacher_phase_gives_table_a3_and_learner_phase_is_synchronous() -> None:
    model = appendix_sphere()
    problem = Problem(model, Scalarisation(objective_index=0))
    A1, _ = table(TABLE_A1)
    start = problem.evaluate(A1)
    rand = AppendixRandom()
    candidates = teacher_candidates(A1, 4, rand.teacher_r(5, 2), rand.teaching_factor(5))
    X3, f3, _ = accept(A1, start.fitness, start.violation, problem.evaluate(candidates))
    assert_printed(with_f(X3), TABLE_A3)
    # Eq. (4b) for learner 1 and learner 4's partner taken from Table A3, not from Table A4.
    better = f3 < f3[PARTNERS]
    A4 = learner_candidates(X3, PARTNERS, better, rand.learner_r(5, 2))
    assert_printed(with_f(A4), TABLE_A4)
    assert A4[3] == pytest.approx(X3[3] + [0.81, 0.92] * (X3[0] - X3[3]))


def test_clipping_moves_only_the_out_of_range_candidate() -> None:
    model, result = run_appendix(bounds="clip")
    A4 = model.batches[2]
    assert_printed(with_f(A4[:4]), TABLE_A4[:4])
    assert A4[4] == pytest.approx([-100.0, 27.28])
    assert_printed(with_f(result.population), TABLE_A5)


def test_out_of_range_candidate_is_infeasible_under_debs_rules() -> None:
    model, result = run_appendix(bounds="none")
    assert model.batches[2][4, 0] < -100.0
    assert result.population_violation.tolist() == [0.0] * 5
