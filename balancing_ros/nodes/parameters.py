"""ROS parameters from settings tables: descriptors, declaration, typed reading.

Every node parameter is declared here from a table of ``Setting``s: the models' settings from
the model registry (``<model>.<setting>``, ``<model>.params.<field>``; declared by the model node,
which serves evaluations, and by the optimiser node, whose local evaluator builds the same models,
so both read a params file the same way) and the optimiser's run parameters (``RUN_PARAMETERS``).
Numbers are typed dynamically so that ``1`` in a params file is a valid double, and checked
here; arrays are declared with their type even when empty (an empty list has no type of its own).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import (
    DEFAULT_MAX_DESIGNS,
    DEFAULT_MAX_LOAD_VALUES,
    ModelSettings,
)

Pending = Mapping[str, Parameter]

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
    numeric = setting.type in ("double", "double_array")
    return descriptor(setting.description, dynamic_typing=numeric, **ranges, **fields)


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


def model_setting_tables() -> list[tuple[str, tuple[Setting, ...]]]:
    """(prefix, settings) of every registered model: its settings, then its fixed parameters."""
    tables = []
    for name, spec in REGISTRY.items():
        tables.append((f"{name}.", spec.settings))
        defaults = spec.defaults()
        fixed = tuple(
            Setting(
                f.name,
                "double",
                defaults[f"params.{f.name}"],
                f"{name} fixed parameter {f.name} (SI units)"
                + ("; NaN takes the value of the requested case" if f.default is None else ""),
            )
            for f in spec.fixed_fields()
        )
        tables.append((f"{name}.params.", fixed))
    return tables


def declare_model_parameters(node: Node) -> None:
    """Declare every model's settings (defaults: the papers' values) and the batch limits."""
    for prefix, settings in model_setting_tables():
        declare_settings(node, settings, prefix)
    declare_settings(node, SERVICE_SETTINGS)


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
    values: dict[str, dict[str, object]] = {}
    for prefix, settings in model_setting_tables():
        model = prefix.split(".", 1)[0]
        sub = prefix[len(model) + 1 :]
        for key, value in values_of(node, settings, prefix, pending).items():
            values.setdefault(model, {})[sub + key] = value
    limits = values_of(node, SERVICE_SETTINGS, "", pending)
    return ModelSettings(
        values=values,
        max_designs=int(limits["max_designs"]),  # type: ignore[call-overload]
        max_load_values=int(limits["max_load_values"]),  # type: ignore[call-overload]
    )
