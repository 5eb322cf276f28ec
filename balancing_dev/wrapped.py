"""A model that evaluates as another one does: the base of the tests' watching wrappers
(counting evaluations, failing after a number of designs). Subclasses override ``_evaluate``
and call ``self.inner.evaluate``."""

from __future__ import annotations

from typing import Any

from balancing_ros.models.base import BalancingModel, Evaluation

_DESCRIBED = ("name", "variable_names", "units", "objective_names", "objective_units")


class Wrapped(BalancingModel):
    """Everything that describes ``inner`` (names, units, bounds, points, identity) is its."""

    def __init__(self, inner: BalancingModel) -> None:
        self.inner = inner
        for name in (*_DESCRIBED, "load_names"):
            setattr(self, name, getattr(inner, name))
        self.lower_bounds, self.upper_bounds = inner.lower_bounds, inner.upper_bounds

    @property
    def n_points(self) -> int:
        return self.inner.n_points

    def fixed_parameters(self) -> dict[str, float]:
        return self.inner.fixed_parameters()

    def fingerprint(self) -> dict[str, Any]:
        return self.inner.fingerprint()

    def _evaluate(self, designs: Any, return_loads: bool) -> Evaluation:
        return self.inner.evaluate(designs, return_loads=return_loads)
