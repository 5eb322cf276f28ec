"""ROS parameters from settings tables: descriptors, declaration, reading as flat values.

Every node parameter is declared here from a table of ``Setting``s: the models' settings from
the model registry (``<model>.<setting>``, ``<model>.params.<field>``; declared by the model node,
which serves evaluations, and by the optimiser node, whose local evaluator builds the same models,
so both read a params file the same way) and the optimiser's tables
(``service.optimizer_settings``). Numbers and arrays are typed dynamically, so that ``1`` in a
params file is a valid double and an empty list (which has no type of its own) a valid list;
the nodes type the values they read with their settings dataclass and check them in their
on-set callback. An array left empty is declared as an empty list of its type.
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import ModelSettings
from balancing_ros.service.model_settings import (
    SERVICE_SETTINGS,
    model_settings_from,
    model_tables,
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


def declare_model_parameters(node: Node) -> None:
    """Declare every model's settings (defaults: the papers' values) and the batch limits."""
    for prefix, table in model_tables().items():
        declare_settings(node, table, prefix)
    declare_settings(node, SERVICE_SETTINGS)


def parameter_values(node: Node) -> dict[str, Any]:
    """Parameter name -> value of every parameter of the node (arrays as lists)."""
    names = list(node.get_parameters_by_prefix(""))
    return {param.name: plain(param.value) for param in node.get_parameters(names)}


def values_of(node: Node, settings: Iterable[Setting], prefix: str = "") -> dict[str, Any]:
    """Setting name -> the node's parameter ``prefix + name`` as the setting's type."""
    out = {}
    for setting in settings:
        name = prefix + setting.name
        out[setting.name] = setting.coerce(plain(node.get_parameter(name).value), name)
    return out


def pending_values(params: Iterable[Parameter]) -> dict[str, Any]:
    """Parameter name -> value of the parameters of an update (arrays as lists)."""
    return {p.name: plain(p.value) for p in params}


def plain(value: object) -> Any:
    """A parameter value as plain Python: a list for an array of any kind."""
    return list(value) if isinstance(value, list | tuple | array.array) else value


def model_settings(node: Node) -> ModelSettings:
    """The model settings of the node's parameters."""
    return model_settings_from(parameter_values(node))
