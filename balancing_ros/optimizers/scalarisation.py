"""How several objectives become one fitness: weights, criterion and the ideal vector.

Between ``problem`` (which takes any fitness function) and ``api`` (which resolves the ideal
vector by running optimisations): the options are checked here, published ideal vectors and a
model's default ideal come from the model registry, and the criteria themselves are the pure
maths of ``minmax``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancing_ros.models.base import BalancingModel
from balancing_ros.models.registry import REGISTRY, published_ideal
from balancing_ros.optimizers import minmax

MODEL_IDEAL = "model"
_PUBLISHED = [name for spec in REGISTRY.values() for name in spec.published_ideals]
IDEAL_CHOICES: tuple[str, ...] = (MODEL_IDEAL, *_PUBLISHED)
"""Named ideals: "model" (computed on the model) and the published ones of the registry."""


@dataclass(frozen=True)
class Scalarisation:
    """How a model's objectives (n, k) become one fitness value per design (n,).

    One objective: fitness = that objective (``objective_index``). Several: the min-max
    ``criterion`` of ``balancing_ros.optimizers.minmax`` with ``weights`` (k,) and ``ideal``
    f0 (k,).
    """

    objective_index: int | None = None
    weights: np.ndarray | None = None
    criterion: str | None = None
    ideal: np.ndarray | None = None

    def __call__(self, objectives: np.ndarray) -> np.ndarray:
        if self.objective_index is not None:
            return objectives[:, self.objective_index]
        assert self.weights is not None and self.ideal is not None and self.criterion is not None
        return minmax.criterion_values(objectives, self.weights, self.ideal, self.criterion)


def check_scalarisation(
    model: BalancingModel,
    weights: object = None,
    criterion: object = None,
    ideal: object = None,
) -> dict[str, object]:
    """Validate the scalarisation options for a model; return them normalised, or raise.

    One objective: weights, criterion and ideal must be left out. Several: weights default to
    equal weights, criterion to "weighted_sum", ideal to ``default_ideal(model)``; ideal may be
    a published ideal the model's registry entry declares ("table1": Table 1's printed f0),
    "model" (``ideal_vector`` of the model, computed once per model object, its evaluations
    reported as ``ideal_nfev``, not charged to the run's budget) or k numbers.
    """
    k = model.n_objectives
    if k == 1:
        given = [name for name, v in (("weights", weights), ("criterion", criterion),
                                      ("ideal", ideal)) if v is not None]  # fmt: skip
        if given:
            raise ValueError(
                f"{', '.join(given)} apply to models with several objectives; model "
                f"{model.name!r} has one ({model.objective_names[0]})"
            )
        return {}
    w = np.full(k, 1.0 / k) if weights is None else minmax.check_weights(weights, k)
    criterion = "weighted_sum" if criterion is None else criterion
    if criterion not in minmax.CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(minmax.CRITERIA)}")
    ideal = default_ideal(model) if ideal is None else ideal
    if isinstance(ideal, str):
        if ideal not in IDEAL_CHOICES:
            raise ValueError(f"ideal must be k numbers or one of {', '.join(IDEAL_CHOICES)}")
        if ideal != MODEL_IDEAL and ideal not in _published(model):
            owners = [s.name for s in REGISTRY.values() if ideal in s.published_ideals]
            raise ValueError(
                f"ideal={ideal!r} is the published ideal of {', '.join(owners)}, not of "
                f"{model.name!r}"
            )
    else:
        ideal = minmax.check_ideal(ideal, k)
    return {"weights": w, "criterion": criterion, "ideal": ideal}


def default_ideal(model: BalancingModel) -> str:
    """The ideal a model's registry entry chooses when none is given ("model" otherwise)."""
    spec = REGISTRY.get(model.name)
    return MODEL_IDEAL if spec is None else spec.default_ideal(model)


def named_ideal(name: str) -> np.ndarray:
    """A published ideal vector by name (a writable copy)."""
    return published_ideal(name).copy()


def _published(model: BalancingModel) -> tuple[str, ...]:
    spec = REGISTRY.get(model.name)
    return () if spec is None else tuple(spec.published_ideals)
