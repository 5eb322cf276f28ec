"""The model settings as node parameters: their tables, typing and the models' settings from
flat parameter values (no ROS; shared by every node, and importing no optimiser).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from balancing_ros.export import STEEL_DENSITY
from balancing_ros.models import ModelInputError
from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import (
    DEFAULT_MAX_DESIGNS,
    DEFAULT_MAX_LOAD_VALUES,
    ModelSettings,
)

# The value of a fixed parameter that the requested case sets (a parameter whose default is None).
FROM_CASE = "case"

SERVICE_SETTINGS = (
    Setting(
        "max_designs",
        "integer",
        DEFAULT_MAX_DESIGNS,
        "Largest number of designs accepted in one request",
        1,
        10**7,
    ),
    Setting(
        "max_load_values",
        "integer",
        DEFAULT_MAX_LOAD_VALUES,
        "Largest number of per-point load values (designs x points x components) per reply",
        1,
        5 * 10**8,
    ),
    Setting(
        "counterweight_density",
        "double",
        STEEL_DENSITY,
        "kg/m^3 of the spheres that show the counterweights in a balanced robot description "
        "and in the optimiser's markers (default: steel)",
        1.0,
        1e6,
    ),
)
"""The batch limits of the model service and the density of the balanced description (declared
by both nodes)."""


def fixed_settings(model_name: str) -> tuple[Setting, ...]:
    """A model's fixed parameters as settings: numbers, FROM_CASE for those the case sets."""
    out = []
    for f in REGISTRY[model_name].fixed_fields():
        description = f"{model_name} fixed parameter {f.name} (SI units)"
        default: object = FROM_CASE
        if f.default is None:
            description += f": a number, or '{FROM_CASE}' for the value of the requested case"
        elif isinstance(f.default, int | float):
            default = float(f.default)
        out.append(Setting(f.name, "double", default, description))
    return tuple(out)


def model_tables() -> dict[str, tuple[Setting, ...]]:
    """Prefix (``<model>.``, ``<model>.params.``) -> the settings declared under it."""
    tables: dict[str, tuple[Setting, ...]] = {}
    for name, spec in REGISTRY.items():
        tables[f"{name}."] = tuple(spec.settings)
        tables[f"{name}.params."] = fixed_settings(name)
    return tables


def names_of(tables: Mapping[str, Iterable[Setting]]) -> dict[str, Setting]:
    return {prefix + s.name: s for prefix, table in tables.items() for s in table}


MODEL_PARAMETERS: dict[str, Setting] = names_of(model_tables())
"""Every model setting's parameter name -> its setting."""


def fixed_parameter(name: str, value: object, from_case: bool) -> float | None:
    """A fixed parameter's number, or None for "the requested case's value" (from_case only).

    Besides FROM_CASE, a from-case parameter takes NaN (the older form) and numbers written as
    text (how ``ros2 param load`` reads back a value such as 1e-05).
    """
    if isinstance(value, bool):
        raise ModelInputError(f"{name} must be a number, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
    elif from_case and isinstance(value, str):
        if value.strip().lower() in (FROM_CASE, "nan", ".nan"):
            return None
        try:
            number = float(value)
        except ValueError:
            raise ModelInputError(
                f"{name} must be a number or '{FROM_CASE}', got {value!r}"
            ) from None
    else:
        raise ModelInputError(f"{name} must be a number, got {value!r}")
    if from_case and math.isnan(number):
        return None
    return number


def typed(setting: Setting, value: object, name: str) -> Any:
    """value as its setting's type, inside the setting's range; raises ModelInputError."""
    out = setting.coerce(value, name)
    if setting.type == "integer" and (
        (setting.low is not None and out < setting.low)
        or (setting.high is not None and out > setting.high)
    ):
        raise ModelInputError(f"{name} must lie in [{setting.low}, {setting.high}], got {out}")
    return out


def model_settings_from(values: Mapping[str, object]) -> ModelSettings:
    """The models' settings from flat parameter values (absent names: their defaults)."""
    by_model: dict[str, dict[str, object]] = {}
    for name, spec in REGISTRY.items():
        own = by_model.setdefault(name, {})
        for setting in spec.settings:
            key = f"{name}.{setting.name}"
            if key in values:
                own[setting.name] = setting.coerce(values[key], key)
        for f in spec.fixed_fields():
            key = f"{name}.params.{f.name}"
            if key in values:
                number = fixed_parameter(key, values[key], from_case=f.default is None)
                if number is not None:
                    own[f"params.{f.name}"] = number
    limits = {s.name: typed(s, values.get(s.name, s.default), s.name) for s in SERVICE_SETTINGS}
    return ModelSettings(values=by_model, **limits)
