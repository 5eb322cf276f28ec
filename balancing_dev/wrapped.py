"""A model that evaluates as another one does: the base of the tests' watching wrappers
(counting evaluations, failing after a number of designs). Subclasses override ``_evaluate``
and call ``self.inner.evaluate``."""

from __future__ import annotations

from typing import Any

import numpy as np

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


class TorqueAndMass(Wrapped):
    """The two objectives of a front of ``inner``: its max torque (N m) and the added mass
    (kg), as ``_pair`` takes them from inner's evaluation of the designs; no loads."""

    name = "torque_and_mass"
    objective_names = ("max_torque_Nm", "added_mass_kg")
    objective_units = ("N m", "kg")

    def __init__(self, inner: BalancingModel) -> None:
        super().__init__(inner)
        for attribute in ("name", "objective_names", "objective_units"):
            setattr(self, attribute, getattr(type(self), attribute))
        self.load_names = ()

    def fingerprint(self) -> dict[str, Any]:
        return {self.name: self.inner.fingerprint()}

    def _pair(self, evaluation: Evaluation, designs: np.ndarray) -> np.ndarray:
        """(n, 2): max torque, added mass of the designs (n, n_variables)."""
        raise NotImplementedError

    def _evaluate(self, designs: Any, return_loads: bool) -> Evaluation:
        e = self.inner.evaluate_validated(designs)
        return Evaluation(self._pair(e, designs), e.violations)
