"""Optimisers for the balancing models (no ROS): TLBO as published and the papers' comparisons.

``minimize(model, method, seed=...)`` runs any method in ``METHODS`` on a model from
``balancing_ros.models.get_model``; ``validate_options`` checks a request without running it.
"""

from __future__ import annotations

from balancing_ros.optimizers.api import (
    ideal_vector,
    minimize,
    minimize_objective,
    validate_options,
)
from balancing_ros.optimizers.registry import REGISTRY
from balancing_ros.optimizers.result import (
    GenerationInfo,
    History,
    OptimizeResult,
    ParetoFront,
    Status,
)
from balancing_ros.optimizers.settings import MethodSpec, RunSettings

METHODS: tuple[str, ...] = tuple(REGISTRY)

__all__ = [
    "METHODS",
    "REGISTRY",
    "GenerationInfo",
    "History",
    "MethodSpec",
    "OptimizeResult",
    "ParetoFront",
    "RunSettings",
    "Status",
    "ideal_vector",
    "minimize",
    "minimize_objective",
    "validate_options",
]
