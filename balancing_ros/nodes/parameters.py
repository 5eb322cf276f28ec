"""ROS parameters from settings tables: descriptors, declaration, typed reading.

Every node parameter is declared here from a table of ``Setting``s: the models' settings from
the model registry (``<model>.<setting>``, ``<model>.params.<field>``; declared by the model node,
which serves evaluations, and by the optimiser node, whose local evaluator builds the same models,
so both read a params file the same way) and the optimiser's run parameters (``RUN_PARAMETERS``).
Numbers and arrays are typed dynamically, so that ``1`` in a params file is a valid double and
an empty list (which has no type of its own) a valid list, and checked against their setting's
type on every update; an array left empty is declared as an empty list of its type.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from balancing_ros.models import ModelInputError
from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import (
    DEFAULT_MAX_DESIGNS,
    DEFAULT_MAX_LOAD_VALUES,
    ModelSettings,
)

Pending = Mapping[str, Parameter]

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
)

_TYPES = {
    "bool": Parameter.Type.BOOL,
    "integer": Parameter.Type.INTEGER,
    "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING,
    "bool_array": Parameter.Type.BOOL_ARRAY,
    "integer_array": Parameter.Type.INTEGER_ARRAY,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}


def descriptor(description: str, **fields: object) -> ParameterDescriptor:
    """A parameter descriptor: a description and any other field (ranges, read_only, ...)."""
    return ParameterDescriptor(description=description, **fields)


def read_only(description: str, **fields: object) -> ParameterDescriptor:
    """A descriptor of a parameter that is set at start-up only."""
    return descriptor(description, read_only=True, **fields)


def integer_range(low: int, high: int) -> dict[str, list[IntegerRange]]:
    return {"integer_range": [IntegerRange(from_value=int(low), to_value=int(high), step=1)]}


def float_range(low: float, high: float) -> dict[str, list[FloatingPointRange]]:
    return {"floating_point_range": [FloatingPointRange(from_value=low, to_value=high)]}


def setting_descriptor(setting: Setting, **fields: object) -> ParameterDescriptor:
    """The descriptor a setting's parameter is declared with."""
    ranges: dict[str, Any] = {}
    if setting.low is not None or setting.high is not None:
        low = -math.inf if setting.low is None else setting.low
        high = math.inf if setting.high is None else setting.high
        if setting.type == "integer":
            ranges = integer_range(int(max(low, -(2**63))), int(min(high, 2**63 - 1)))
        elif math.isfinite(low) and math.isfinite(high):
            ranges = float_range(float(low), float(high))
    # typed on reading (Setting.coerce): an integer is a double too, and an empty list in a
    # params file or a dump has no type of its own (rcl reads it as a boolean array)
    dynamic = setting.type in ("double", "double_array") or setting.type.endswith("_array")
    return descriptor(setting.description, dynamic_typing=dynamic, **ranges, **fields)


def declare_settings(
    node: Node, settings: Iterable[Setting], prefix: str = "", **fields: object
) -> None:
    """Declare ``prefix + name`` for every setting, with its default and descriptor."""
    for setting in settings:
        name = prefix + setting.name
        desc = setting_descriptor(setting, **fields)
        empty = isinstance(setting.default, list | tuple) and not setting.default
        if desc.dynamic_typing:
            node.declare_parameter(name, None if empty else setting.default, desc)
        elif empty:
            node.declare_parameter(name, _TYPES[setting.type], desc)
        else:
            node.declare_parameter(name, setting.default, desc)
        if node.get_parameter_or(name).type_ == Parameter.Type.NOT_SET:
            node.set_parameters([Parameter(name, _TYPES[setting.type], list(setting.default))])


def fixed_settings(model_name: str) -> tuple[Setting, ...]:
    """A model's fixed parameters as settings: numbers, FROM_CASE for those the case sets."""
    out = []
    for f in REGISTRY[model_name].fixed_fields():
        description = f"{model_name} fixed parameter {f.name} (SI units)"
        if f.default is None:
            default: object = FROM_CASE
            description += f": a number, or '{FROM_CASE}' for the value of the requested case"
        else:
            default = float(f.default)  # type: ignore[arg-type]
        out.append(Setting(f.name, "double", default, description))
    return tuple(out)


def declare_model_parameters(node: Node) -> None:
    """Declare every model's settings (defaults: the papers' values) and the batch limits."""
    for name, spec in REGISTRY.items():
        declare_settings(node, spec.settings, f"{name}.")
        declare_settings(node, fixed_settings(name), f"{name}.params.")
    declare_settings(node, SERVICE_SETTINGS)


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


def values_of(
    node: Node, settings: Iterable[Setting], prefix: str = "", pending: Pending | None = None
) -> dict[str, object]:
    """Setting name -> typed value of the node's parameters, pending updates applied."""
    pending = pending or {}
    out = {}
    for setting in settings:
        name = prefix + setting.name
        param = pending.get(name) or node.get_parameter(name)
        out[setting.name] = setting.coerce(param.value, name)
    return out


def model_settings(node: Node, pending: Pending | None = None) -> ModelSettings:
    """The model settings from the node's parameters, with pending (not yet set) updates applied."""
    pending = pending or {}
    values: dict[str, dict[str, object]] = {}
    for name, spec in REGISTRY.items():
        values[name] = values_of(node, spec.settings, f"{name}.", pending)
        for f in spec.fixed_fields():
            key = f"{name}.params.{f.name}"
            raw = (pending.get(key) or node.get_parameter(key)).value
            number = fixed_parameter(key, raw, from_case=f.default is None)
            if number is not None:
                values[name][f"params.{f.name}"] = number
    limits = values_of(node, SERVICE_SETTINGS, "", pending)
    return ModelSettings(
        values=values,
        max_designs=int(limits["max_designs"]),  # type: ignore[call-overload]
        max_load_values=int(limits["max_load_values"]),  # type: ignore[call-overload]
    )


def check_in_range(node: Node, name: str, value: float, what: str) -> None:
    """Raise ValueError unless value lies in the declared range of the node's parameter name."""
    described = node.describe_parameter(name)
    for bounds in (*described.integer_range, *described.floating_point_range):
        if not (bounds.from_value <= value <= bounds.to_value):
            raise ValueError(
                f"{what} = {value} is outside the range of the parameter {name}: "
                f"{bounds.from_value} to {bounds.to_value}"
            )
