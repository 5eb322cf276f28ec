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
            from_case = field.default is None
            node.declare_parameter(
                f"{model_name}.params.{field.name}",
                math.nan if from_case else float(field.default),
                descriptor(
                    f"{model_name} fixed parameter {field.name} (SI units)"
                    + ("; NaN takes the value of the requested case" if from_case else "")
                ),
            )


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
            number = float(value(f"{model_name}.params.{field.name}"))
            if not (field.default is None and math.isnan(number)):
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
