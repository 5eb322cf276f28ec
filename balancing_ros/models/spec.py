"""What a model module declares for the registry: its settings, cases, factory, reference data.

A ``ModelSpec`` is all that the nodes, the runs and the optimisers need to know about a model
besides the ``BalancingModel`` it builds: the node parameters are declared from its ``settings``
(``<model>.<setting>``) and its fixed-parameter dataclass (``<model>.params.<field>``).
No ROS here: a setting names its parameter type as a string.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balancing_ros.models.base import BalancingModel, ModelInputError

# Parameter types a setting can have (the names of rcl_interfaces' ParameterType, lower case).
SETTING_TYPES = (
    "bool",
    "integer",
    "double",
    "string",
    "bool_array",
    "integer_array",
    "double_array",
    "string_array",
)

Values = Mapping[str, Any]
"""Setting values of one model by setting name; fixed parameters as ``params.<field>``."""


@dataclass(frozen=True)
class Setting:
    """One setting of a model, declared on the nodes as the parameter ``<model>.<name>``.

    type: one of ``SETTING_TYPES`` (arrays declared with their type, so an empty list in a
    params file still has one); low, high: the accepted range of a number, inclusive.
    """

    name: str
    type: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        if self.type not in SETTING_TYPES:
            raise ValueError(f"setting {self.name}: unknown type {self.type!r}")

    def coerce(self, value: Any, name: str | None = None) -> Any:
        """value as this setting's type (an integer is a double too), or ModelInputError naming
        the parameter ``name`` (default: the setting's name)."""
        name = name or self.name
        kind = self.type.removesuffix("_array")
        items = value if kind != self.type else [value]
        if kind != self.type and (isinstance(value, str | bytes) or not _is_sequence(value)):
            raise ModelInputError(f"{name} must be a list ({self.type}), got {value!r}")
        checked = [_coerce_item(kind, item, name) for item in items]
        if kind == "double" and kind == self.type:
            self._check_range(checked[0], name)
        return checked if kind != self.type else checked[0]

    def _check_range(self, number: float, name: str) -> None:
        if (self.low is not None and number < self.low) or (
            self.high is not None and number > self.high
        ):
            raise ModelInputError(f"{name} must lie in [{self.low}, {self.high}], got {number}")


def _is_sequence(value: Any) -> bool:
    try:
        iter(value)
    except TypeError:
        return False
    return True


def _coerce_item(kind: str, item: Any, name: str) -> Any:
    """One value of a setting of type kind ("bool", "integer", "double" or "string")."""
    if kind == "string":
        if not isinstance(item, str):
            raise ModelInputError(f"{name} must be text, got {item!r}")
        return item
    if kind == "bool":
        if not isinstance(item, bool):
            raise ModelInputError(f"{name} must be true or false, got {item!r}")
        return item
    numeric = isinstance(item, int | float | np.integer | np.floating) and not isinstance(
        item, bool
    )
    if kind == "integer":
        if not numeric or not math.isfinite(float(item)) or float(item) != int(item):
            raise ModelInputError(f"{name} must be an integer, got {item!r}")
        return int(item)
    if not numeric:
        raise ModelInputError(f"{name} must be a number, got {item!r}")
    return float(item)


@dataclass(frozen=True)
class ModelSpec:
    """A registered model.

    construct(**kwargs): the model class (``get_model``'s keyword arguments);
    build(case, values) -> the model for a case and setting values (defaults filled in; fixed
    parameters given as numbers, a NaN meaning "from the case"); cases: the valid case ids (the
    first is the default); case_aliases: other ids naming a case; settings: see ``Setting``;
    params_type: the frozen dataclass of fixed parameters (None: none); ready(values): False
    while the settings do not yet describe a model (e.g. no robot description given), then a
    request names what is missing instead of the node refusing its parameters; check(values):
    raises ModelInputError for settings that can never build, even before the model is ready;
    topic_setting: (setting that names a topic, setting its messages fill);
    reference_point: hypervolume reference point of the objectives (k,); published_ideals:
    name -> ideal vector (k,) printed in a paper; default_ideal(model): the ideal a
    multi-objective run uses when none is given ("model" or a published name);
    front_weights: name -> weight vectors (q, k) whose picks an NSGA-II front reports.
    """

    name: str
    summary: str
    construct: Callable[..., BalancingModel]
    build: Callable[[int, Values], BalancingModel]
    cases: tuple[int, ...] = (0,)
    case_aliases: Mapping[int, int] = field(default_factory=dict)
    settings: tuple[Setting, ...] = ()
    params_type: type | None = None
    ready: Callable[[Values], bool] = lambda values: True
    check: Callable[[Values], None] = lambda values: None
    topic_setting: tuple[str, str] | None = None
    reference_point: tuple[float, ...] | None = None
    published_ideals: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    default_ideal: Callable[[BalancingModel], str] = lambda model: "model"
    front_weights: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def case_rule(self) -> str:
        """The valid case ids in words, e.g. ``apr20: case_id 1, 2 or 3``."""
        cases = [str(c) for c in self.cases]
        text = cases[0] if len(cases) == 1 else f"{', '.join(cases[:-1])} or {cases[-1]}"
        aliases = ", ".join(
            f"{a} names the same case" if len(self.cases) == 1 else f"{a} names case {c}"
            for a, c in self.case_aliases.items()
        )
        return f"{self.name}: case_id {text}" + (f" ({aliases})" if aliases else "")

    def canonical_case(self, case_id: int) -> int:
        """The case a case_id names; raises ModelInputError for any other id."""
        case = self.case_aliases.get(int(case_id), int(case_id))
        if case not in self.cases:
            raise ModelInputError(f"{self.name} has no case_id {case_id} ({self.case_rule})")
        return case

    def defaults(self) -> dict[str, Any]:
        """Every setting's default value, fixed parameters included (NaN: from the case)."""
        values = {s.name: s.default for s in self.settings}
        for f in self.fixed_fields():
            default = f.default
            values[f"params.{f.name}"] = math.nan if default is None else float(default)  # type: ignore[arg-type]
        return values

    def fixed_fields(self) -> tuple[dataclasses.Field[Any], ...]:
        """The fields of ``params_type`` (empty without one)."""
        return () if self.params_type is None else dataclasses.fields(self.params_type)

    def fixed_parameters(self, values: Values) -> Any:
        """The ``params_type`` instance the ``params.<field>`` values give (NaN: the default)."""
        assert self.params_type is not None
        given = {}
        for f in self.fixed_fields():
            number = float(values.get(f"params.{f.name}", math.nan))
            if not (f.default is None and math.isnan(number)):
                given[f.name] = number
        return self.params_type(**given)

    def model(self, case_id: int, values: Values | None = None) -> BalancingModel:
        """The model for a case_id and setting values (missing ones take their defaults)."""
        full = {**self.defaults(), **(values or {})}
        unknown = sorted(set(full) - set(self.defaults()))
        if unknown:
            raise ModelInputError(f"unknown {self.name} settings: {', '.join(unknown)}")
        try:
            return self.build(self.canonical_case(case_id), full)
        except TypeError as exc:
            raise ModelInputError(f"invalid settings for {self.name!r}: {exc}") from None
