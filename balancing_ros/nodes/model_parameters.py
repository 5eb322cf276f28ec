"""ROS parameters that set the models' grid, constraints and fixed parameters.

Shared by the model node (which serves evaluations) and the optimiser node (whose local
evaluator builds the same models), so both read a params file the same way.
"""

from __future__ import annotations

import dataclasses
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from balancing_ros.model_service import ModelSettings, params_type
from balancing_ros.models import MODELS, ModelInputError

# The value of a fixed parameter that the requested case sets (APR 20's d and m7).
FROM_CASE = "case"


def descriptor(description: str, **ranges: object) -> ParameterDescriptor:
    """A parameter descriptor with a description and optional integer/floating-point ranges."""
    return ParameterDescriptor(description=description, **ranges)


def integer_range(low: int, high: int) -> dict[str, list[IntegerRange]]:
    return {"integer_range": [IntegerRange(from_value=low, to_value=high, step=1)]}


def float_range(low: float, high: float) -> dict[str, list[FloatingPointRange]]:
    return {"floating_point_range": [FloatingPointRange(from_value=low, to_value=high)]}


def declare_model_parameters(node: Node) -> None:
    """Declare the model-settings parameters with the paper's values as defaults."""
    defaults = ModelSettings()
    node.declare_parameter(
        "apr20.grid",
        defaults.apr20_grid,
        descriptor(
            "APR 20 workspace points: 0 for the paper's 4 corners, n >= 2 for an n x n grid",
            **integer_range(0, 201),
        ),
    )
    node.declare_parameter(
        "apr20.constraints",
        defaults.apr20_constraints,
        descriptor("APR 20 constraint set: 'deflection' (spring deflection limits) or 'none'"),
    )
    node.declare_parameter(
        "puma560.step_deg",
        defaults.puma560_step_deg,
        descriptor(
            "PUMA-560 joint-angle grid step in degrees (20 as in the paper's GA)",
            **float_range(0.25, 60.0),
        ),
    )
    node.declare_parameter(
        "puma560.variant",
        defaults.puma560_variant,
        descriptor("PUMA-560 dynamics: 'exact' or 'koski1990' (literature reproduction)"),
    )
    node.declare_parameter(
        "max_designs",
        defaults.max_designs,
        descriptor("Largest number of designs accepted in one request", **integer_range(1, 10**7)),
    )
    node.declare_parameter(
        "max_load_values",
        defaults.max_load_values,
        descriptor(
            "Largest number of per-point load values (designs x points x components) per reply",
            **integer_range(1, 5 * 10**8),
        ),
    )
    for model_name in MODELS:
        for field in dataclasses.fields(params_type(model_name)):
            name = f"{model_name}.params.{field.name}"
            description = f"{model_name} fixed parameter {field.name} (SI units)"
            if field.default is None:
                node.declare_parameter(
                    name,
                    FROM_CASE,
                    ParameterDescriptor(
                        description=f"{description}: a number, or '{FROM_CASE}' for the value "
                        "of the requested case",
                        dynamic_typing=True,
                    ),
                )
            else:
                node.declare_parameter(name, float(field.default), descriptor(description))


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


def model_settings(node: Node, pending: dict[str, Parameter] | None = None) -> ModelSettings:
    """The model settings from the node's parameters, with pending (not yet set) updates applied."""
    pending = pending or {}

    def value(name: str) -> object:
        param = pending.get(name) or node.get_parameter(name)
        return param.value

    params: dict[str, dict[str, float]] = {}
    for model_name in MODELS:
        params[model_name] = {}
        for field in dataclasses.fields(params_type(model_name)):
            name = f"{model_name}.params.{field.name}"
            number = fixed_parameter(name, value(name), from_case=field.default is None)
            if number is not None:
                params[model_name][field.name] = number
    grid = int(value("apr20.grid"))
    if grid == 1:
        raise ModelInputError("apr20.grid must be 0 (the 4 corners) or at least 2")
    return ModelSettings(
        apr20_grid=grid,
        apr20_constraints=str(value("apr20.constraints")),
        puma560_step_deg=float(value("puma560.step_deg")),
        puma560_variant=str(value("puma560.variant")),
        apr20_params=params["apr20"],
        puma560_params=params["puma560"],
        max_designs=int(value("max_designs")),
        max_load_values=int(value("max_load_values")),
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
