"""Min-max machinery of the second seed: hand-computed cases and Table 1's printed L_p values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancing_dev.toy import two_parabolas
from balancing_ros.models.puma560_table1 import TABLE1
from balancing_ros.optimizers import ideal_vector
from balancing_ros.optimizers.minmax import (
    TABLE1_IDEAL,
    check_ideal,
    check_weights,
    criterion_values,
    ga_criterion,
    lp_deviation,
    relative_deviations,
    single_objective_deviation,
    weighted_minmax,
)

F = np.array([[2.0, 3.0], [1.0, 2.0], [0.5, 3.0]])
F0 = np.array([1.0, 2.0])
W = np.array([0.3, 0.7])


def test_relative_deviations_by_hand() -> None:
    assert relative_deviations(F, F0) == pytest.approx(np.array([[1.0, 0.5], [0, 0], [0.5, 0.5]]))


def test_an_ideal_value_of_zero_takes_the_absolute_deviation() -> None:
    f = np.array([[3.0, 2.5], [1.5, 0.0]])
    assert relative_deviations(f, np.array([1.5, 0.0])).tolist() == [[1.0, 2.5], [0.0, 0.0]]
    values = criterion_values(f, np.array([0.5, 0.5]), np.array([1.5, 0.0]), "weighted_sum")
    assert values.tolist() == [1.75, 0.0]


def test_weighted_minmax_is_the_largest_weighted_deviation() -> None:
    # row 0: max(0.3 * 1, 0.7 * 0.5) = 0.35; row 2: max(0.15, 0.35)
    assert weighted_minmax(F, W, F0) == pytest.approx([0.35, 0.0, 0.35])


def test_printed_ga_criterion_is_the_weighted_sum() -> None:
    # row 0: 0.3 * 1 + 0.7 * 0.5 = 0.65; row 2: 0.3 * 0.5 + 0.7 * 0.5 = 0.5
    assert ga_criterion(F, W, F0) == pytest.approx([0.65, 0.0, 0.5])


def test_lp_takes_the_smaller_of_f0_and_f_as_denominator() -> None:
    # row 2: f1 = 0.5 < f0_1 = 1, so rho_1 = 0.5: 0.3 * 0.5 / 0.5 + 0.7 * 1 / 2 = 0.65
    assert lp_deviation(F, W, F0) == pytest.approx([0.65, 0.0, 0.65])


def test_criterion_values_names_both_criteria() -> None:
    assert criterion_values(F, W, F0, "weighted_sum") == pytest.approx(ga_criterion(F, W, F0))
    assert criterion_values(F, W, F0, "minmax") == pytest.approx(weighted_minmax(F, W, F0))
    with pytest.raises(ValueError, match="unknown criterion"):
        criterion_values(F, W, F0, "max")


@given(
    st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4),
    st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4).filter(lambda w: sum(w) > 0.1),
)
def test_lp_equals_the_printed_ga_criterion_above_the_ideal(excess: list, raw: list) -> None:
    w = np.array(raw) / sum(raw)
    f = TABLE1_IDEAL + np.array(excess)
    assert lp_deviation(f, w, TABLE1_IDEAL) == pytest.approx(ga_criterion(f, w, TABLE1_IDEAL))
    assert weighted_minmax(f, w, TABLE1_IDEAL) <= ga_criterion(f, w, TABLE1_IDEAL) + 1e-15


def test_table1_ideal_vector_is_the_ga_single_objective_optima() -> None:
    assert TABLE1_IDEAL.tolist() == [92.03, 29.59, 374.80, 195.19]


def _rounding_bound(row: object) -> float:
    """Worst effect on L_p of rounding f and f0 to 2 decimals and L_p to its printed digits."""
    w, f = np.array(row.weights), np.array(row.f)
    decimals = len(f"{row.lp}".split(".")[1])
    return float((w * 0.005 * (1 / TABLE1_IDEAL + f / TABLE1_IDEAL**2)).sum() + 0.5 * 10**-decimals)


@pytest.mark.parametrize(
    "row", [r for r in TABLE1 if not r.is_single_objective], ids=lambda r: f"{r.source}{r.weights}"
)
def test_lp_reproduces_table1_compromise_rows(row: object) -> None:
    lp = float(lp_deviation(np.array(row.f), np.array(row.weights), TABLE1_IDEAL))
    printed = 0.3909 if (row.source, row.weights) == ("koski", (0.25,) * 4) else row.lp
    assert lp == pytest.approx(printed, abs=_rounding_bound(row))


def test_koski_equal_weights_row_is_a_typo_for_0_3909() -> None:
    row = next(r for r in TABLE1 if r.source == "koski" and r.weights == (0.25,) * 4)
    lp = float(lp_deviation(np.array(row.f), np.array(row.weights), TABLE1_IDEAL))
    assert row.lp == 0.3809
    assert lp == pytest.approx(0.3909, abs=6e-5)


@pytest.mark.parametrize("row", [r for r in TABLE1 if r.is_single_objective])
def test_single_objective_rows_print_the_absolute_difference(row: object) -> None:
    d = float(single_objective_deviation(np.array(row.f), np.array(row.weights), TABLE1_IDEAL))
    assert d == pytest.approx(row.lp, abs=0.006)


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ((0.5, 0.5, 0.5), "4 numbers"),
        ((0.5, 0.6, -0.1, 0.0), ">= 0"),
        ((0.3, 0.3, 0.3, 0.3), "sum to 1"),
        ((np.nan, 0.5, 0.5, 0.0), "finite"),
        ("equal", "4 numbers"),
    ],
)
def test_bad_weights_are_refused(weights: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_weights(weights, 4)


def test_bad_ideal_is_refused() -> None:
    with pytest.raises(ValueError, match="> 0"):
        check_ideal([1.0, 0.0], 2)
    with pytest.raises(ValueError, match="2 numbers"):
        check_ideal([1.0], 2)


def test_ideal_vector_minimises_each_objective_alone() -> None:
    f0, nfev = ideal_vector(two_parabolas(), max_evaluations=1000, return_nfev=True)
    assert f0 == pytest.approx([1.0, 2.0], abs=1e-8)
    assert nfev == 2000
