"""The batched, bounded Levenberg-Marquardt polish on small problems with known answers."""

from __future__ import annotations

import numpy as np

from balancing_ros.optimizers import marquardt


class Counted:
    """Residuals of a function of one design, evaluated row by row; counts batches and rows."""

    def __init__(self, f) -> None:
        self.f = f
        self.batches: list[int] = []

    def __call__(self, U: np.ndarray) -> np.ndarray:
        assert U.ndim == 2 and np.all((U >= 0.0) & (U <= 1.0))
        self.batches.append(len(U))
        return np.array([self.f(u) for u in U])


def test_rosenbrock_in_the_unit_cube_converges_to_its_zero() -> None:
    # r = (10 (v1 - v0^2), 1 - v0) with v = 2 u: zero residual at u = (0.5, 0.5)
    res = Counted(lambda u: np.array([10.0 * (2 * u[1] - (2 * u[0]) ** 2), 1.0 - 2 * u[0]]))
    end = marquardt.polish(res, np.array([0.1, 0.9]), 1e-7, 500)
    np.testing.assert_allclose(end, [0.5, 0.5], atol=1e-7)
    assert res.batches[0] == 1 and res.batches[1] == 2
    assert set(res.batches[2:]) <= {2, 3}  # fresh Jacobians (m = 2) and the 3 candidates


def test_a_minimum_beyond_the_bounds_ends_on_them() -> None:
    res = Counted(lambda u: np.array([u[0] - 2.0, u[1] + 1.0, u[0] - u[1] - 3.0]))
    end = marquardt.polish(res, np.array([0.5, 0.5]), 1e-7, 200)
    np.testing.assert_allclose(end, [1.0, 0.0], atol=1e-12)


def test_steps_bound_the_work() -> None:
    res = Counted(lambda u: np.array([np.sin(7 * u[0]) + u[1], 2.0 + u[0] * u[1]]))
    marquardt.polish(res, np.array([0.3, 0.3]), 1e-7, 4)
    steps = sum(1 for b in res.batches if b == 3)
    assert steps <= 4 and sum(res.batches) <= 1 + 2 + 4 * (3 + 2)
