"""Common shape of the balancing models: designs in, objectives, violations and loads out."""

from __future__ import annotations

import dataclasses
import hashlib
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_ABS_DESIGN = 1e9
"""Largest magnitude accepted for any design variable (SI units); far beyond every bound."""


class ModelInputError(ValueError):
    """Raised when designs or settings given to a model are malformed."""


@dataclass(frozen=True)
class Evaluation:
    """Result of evaluating a population.

    objectives: (n, n_objectives); violations: (n,), total constraint violation, 0 when
    feasible; loads: (n, n_points, n_components) per-point loads, or None when not asked for.
    """

    objectives: np.ndarray
    violations: np.ndarray
    loads: np.ndarray | None = None


class BalancingModel(ABC):
    """A balancing design problem evaluated on whole populations.

    Subclasses set the class attributes and implement ``_evaluate``.
    """

    name: str
    variable_names: tuple[str, ...]
    units: tuple[str, ...]
    objective_names: tuple[str, ...]
    objective_units: tuple[str, ...]
    load_names: tuple[str, ...]
    lower_bounds: np.ndarray
    upper_bounds: np.ndarray
    objectives_nonnegative: bool = False
    """True when no design has a negative objective (so 0 is a proven lower bound)."""

    @property
    def n_variables(self) -> int:
        return len(self.variable_names)

    @property
    def n_objectives(self) -> int:
        return len(self.objective_names)

    @property
    @abstractmethod
    def n_points(self) -> int:
        """Number of per-point load rows returned for one design."""

    @abstractmethod
    def fixed_parameters(self) -> dict[str, float]:
        """The fixed (non-design) parameters as a flat name -> value mapping, SI units."""

    @abstractmethod
    def fingerprint(self) -> dict[str, Any]:
        """Everything that decides this model's evaluations, as JSON values (no NaN).

        Complete: two models whose evaluations of any design differ have different
        fingerprints (``model_service.settings_hash`` hashes it). Large inputs, such as a
        robot description, enter as their ``text_sha256``.
        """

    @abstractmethod
    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        """Evaluate validated designs of shape (n, n_variables)."""

    def validate(self, designs: object) -> np.ndarray:
        """Return designs as a float64 array of shape (n, n_variables), or raise ModelInputError."""
        try:
            array = np.asarray(designs, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ModelInputError(f"designs must be numeric: {exc}") from None
        if array.ndim == 1 and array.size == self.n_variables:
            array = array.reshape(1, -1)
        if array.ndim != 2 or array.shape[1] != self.n_variables:
            raise ModelInputError(
                f"designs must have shape (n, {self.n_variables}) for model {self.name!r}, "
                f"got {array.shape}"
            )
        if array.shape[0] == 0:
            raise ModelInputError("designs is empty: at least one design is needed")
        if not np.all(np.isfinite(array)):
            bad = np.argwhere(~np.isfinite(array))[0]
            raise ModelInputError(
                f"designs must be finite: design {bad[0]}, variable "
                f"{self.variable_names[bad[1]]!r} is {array[bad[0], bad[1]]}"
            )
        if np.any(np.abs(array) > MAX_ABS_DESIGN):
            bad = np.argwhere(np.abs(array) > MAX_ABS_DESIGN)[0]
            raise ModelInputError(
                f"design values must lie within +-{MAX_ABS_DESIGN:g}: design {bad[0]}, variable "
                f"{self.variable_names[bad[1]]!r} is {array[bad[0], bad[1]]}"
            )
        return array

    def evaluate(self, designs: object, return_loads: bool = False) -> Evaluation:
        """Evaluate a population.

        designs: (n, n_variables) array-like (a single design of length n_variables is taken
        as n = 1). Returns an ``Evaluation``; loads only when ``return_loads`` is true.
        """
        return self._evaluate(self.validate(designs), return_loads)

    def evaluate_validated(self, designs: np.ndarray, return_loads: bool = False) -> Evaluation:
        """``evaluate`` of designs that ``validate`` already returned (a wrapper that splits a
        validated population into chunks checks it once, not once per chunk)."""
        return self._evaluate(designs, return_loads)

    def bounds_violation(self, designs: np.ndarray) -> np.ndarray:
        """Sum over variables of the distance outside [lower, upper], shape (n,)."""
        below = np.maximum(self.lower_bounds - designs, 0.0)
        above = np.maximum(designs - self.upper_bounds, 0.0)
        return (below + above).sum(axis=1)


def check_parameters(
    params: Any,
    *,
    non_negative: tuple[str, ...] = (),
    positive: tuple[str, ...] = (),
    optional: tuple[str, ...] = (),
) -> None:
    """Raise ModelInputError unless every field of a parameters dataclass is a finite number
    (None allowed for the ``optional`` ones), the ``non_negative`` ones >= 0 and the
    ``positive`` ones > 0."""
    kind = type(params).__name__
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        if value is None and field.name in optional:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ModelInputError(f"{kind}.{field.name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ModelInputError(f"{kind}.{field.name} must be finite, got {value}")
    for name in non_negative:
        value = getattr(params, name)
        if value is not None and value < 0:
            raise ModelInputError(f"{kind}.{name} must be >= 0, got {value}")
    for name in positive:
        if getattr(params, name) <= 0:
            raise ModelInputError(f"{kind}.{name} must be > 0, got {getattr(params, name)}")


def text_sha256(text: str) -> str:
    """The SHA-256 of a text (UTF-8), 64 hex digits."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def floats(values: Any) -> list[float]:
    """A sequence or array of numbers as a JSON list of floats."""
    return [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


def parameters_as_dict(params: Any) -> dict[str, float]:
    """Flatten a frozen dataclass of scalar parameters to name -> float."""
    return {f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)}
