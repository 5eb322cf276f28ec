"""Balancing models (no ROS): APR 20 spring balancing, PUMA-560 and URDF counterweight balancing.

Each model is registered in ``balancing_ros.models.registry`` with its settings, cases and
reference data; ``get_model`` builds any of them by name.
"""

from __future__ import annotations

from balancing_ros.models.base import BalancingModel, Evaluation, ModelInputError
from balancing_ros.models.registry import REGISTRY, model_spec

MODELS: tuple[str, ...] = tuple(REGISTRY)
"""The registered models, all served by the nodes."""


def get_model(name: str, **settings: object) -> BalancingModel:
    """Build a model by name with its constructor's keyword arguments.

    name: "apr20" (settings: case 1-3, grid, constraints, params) or "puma560"
    (settings: step_deg, profile, variant, params, engine) or "urdf" (settings: see
    ``balancing_ros.models.urdf.UrdfModel``). Raises ModelInputError for an unknown
    name or invalid settings.
    """
    return model_spec(name).construct(**settings)


__all__ = ["MODELS", "REGISTRY", "BalancingModel", "Evaluation", "ModelInputError", "get_model"]
