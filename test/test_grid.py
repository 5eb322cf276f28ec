"""Grids shared by the counterweight models: sizes known before they are built, the size limit,
and one state per grid point for statics."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from balancing_dev.urdf_models import puma_settings, ur5_model
from balancing_ros.models import ModelInputError, get_model
from balancing_ros.models.grid import (
    MAX_GRID_VALUES,
    GridTooLarge,
    check_grid_size,
    grid_count,
    joint_grid,
    profile_states,
)
from balancing_ros.models.puma560 import PUMA560Params
from balancing_ros.service.model_service import ModelSettings, check_settings
from balancing_ros.service.refusals import ErrorCode


@pytest.mark.parametrize(
    ("lower", "upper", "step"),
    [(-40.0, 220.0, 20.0), (-140.0, 140.0, 60.0), (0.0, 10.0, 100.0), (0.0, 0.0, 1.0),
     (-180.0, 0.0, 0.15), (-40.0, 220.0, 0.7), (0.0, 1.0, 0.1)],
)  # fmt: skip
def test_the_grid_count_is_the_grid_length(lower: float, upper: float, step: float) -> None:
    grid = joint_grid(lower, upper, step)
    assert grid_count(lower, upper, step) == len(grid)
    assert grid[0] == lower and grid[-1] == upper


def test_a_grid_above_the_limit_is_refused_with_the_numbers() -> None:
    with pytest.raises(GridTooLarge, match=r"26001 x 28001 = 7.28e\+08 grid points over 2 joints"):
        check_grid_size([-40.0, -140.0], [220.0, 140.0], 0.01)
    assert check_grid_size([-40.0, -140.0], [220.0, 140.0], 1.0) == 261 * 281
    with pytest.raises(GridTooLarge, match="grid angles, more than the limit"):
        grid_count(0.0, 1e9, 1.0)
    error = GridTooLarge("x")
    assert error.code == ErrorCode.TOO_LARGE and isinstance(error, ModelInputError)


def test_a_huge_urdf_grid_is_refused_before_any_work() -> None:
    """step_deg 0.01 on config/urdf_puma560.yaml: 1.46e9 grid values; building it took 36.8 s."""
    started = time.monotonic()
    with pytest.raises(GridTooLarge, match="above the limit") as error:
        get_model("urdf", **puma_settings(0.01))
    assert error.value.code == ErrorCode.TOO_LARGE
    assert time.monotonic() - started < 10.0  # the build itself took 36.8 s


def test_a_huge_puma560_grid_is_refused_in_the_settings_check() -> None:
    """The joint ranges are settings too: theta2 over 20,000 degrees at 0.25 degrees."""
    wide = {"puma560.step_deg": 0.25, "puma560.params.theta2_max_deg": 20_000.0}
    values = {"puma560": {k.split(".", 1)[1]: v for k, v in wide.items()}}
    with pytest.raises(GridTooLarge, match=re.escape(f"above the limit of {MAX_GRID_VALUES:.3g}")):
        check_settings(ModelSettings(values=values))
    with pytest.raises(GridTooLarge):
        get_model("puma560", step_deg=0.25, params=PUMA560Params(theta2_max_deg=20_000.0))
    assert check_grid_size((-40.0, -140.0), (220.0, 140.0), 0.25) == 1041 * 1121  # finest step


def test_profiles_give_each_distinct_state_once() -> None:
    speeds, accelerations = np.array([2.0, 4.0]), np.array([10.0, 20.0])
    assert len(profile_states("trapezoidal", speeds, accelerations)) == 16
    assert len(profile_states("trapezoidal_phases", speeds, accelerations)) == 81
    rest = profile_states("trapezoidal", np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(rest, np.zeros((1, 4)))
    half = profile_states("trapezoidal", np.array([2.0, 0.0]), np.zeros(2))
    np.testing.assert_array_equal(half, [[-2.0, 0, 0, 0], [2.0, 0, 0, 0]])


def test_statics_has_one_state_per_grid_point() -> None:
    """No max_speed, no max_acceleration: the loads hold one row per grid point (they held 16
    identical rows per point, counted against max_load_values)."""
    model = ur5_model(step_deg=30.0)
    grid_points = int(np.prod([len(g) for g in model.grids_deg]))
    assert model.n_points == grid_points == 7 * 13
    np.testing.assert_array_equal(model.points[:, 2:], 0.0)
    assert len(np.unique(model.points, axis=0)) == grid_points
    designs = np.random.default_rng(2).uniform(model.lower_bounds, model.upper_bounds, (5, 4))
    evaluation = model.evaluate(designs, return_loads=True)
    assert evaluation.loads is not None and evaluation.loads.shape == (5, grid_points, 2)
    np.testing.assert_allclose(
        evaluation.objectives, np.abs(evaluation.loads).max(axis=1), rtol=1e-12
    )
    moving = ur5_model(step_deg=30.0, max_speed=[1.0, 1.0], max_acceleration=[2.0, 2.0])
    assert moving.n_points == grid_points * 16
