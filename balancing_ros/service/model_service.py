"""Batch evaluation and description of the models, as the model node serves them (no ROS).

Requests arrive as flat arrays (the shape ROS messages carry); replies are plain dataclasses
with ``success`` and ``message``. Nothing a request contains can raise out of this module: a
malformed request gives ``success=False`` and a message that says what was wrong.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import REGISTRY, model_spec
from balancing_ros.models.spec import Values

DEFAULT_MAX_DESIGNS = 100_000
DEFAULT_MAX_LOAD_VALUES = 20_000_000


@dataclass(frozen=True)
class ModelSettings:
    """Settings the model node's parameters give to the models.

    values: model name -> setting name -> value (the registry's settings, fixed parameters as
    ``params.<field>``; missing ones take their defaults), e.g.
    ``{model: {"step_deg": 1.0}}``. max_designs: largest batch
    accepted; max_load_values: largest number of per-point load values (designs x points x
    components) returned in one reply.
    """

    values: Mapping[str, Values] = field(default_factory=dict)
    max_designs: int = DEFAULT_MAX_DESIGNS
    max_load_values: int = DEFAULT_MAX_LOAD_VALUES

    def of(self, model_name: str) -> dict[str, object]:
        """Every setting of a model: its defaults with these values applied."""
        return {**model_spec(model_name).defaults(), **self.values.get(model_name, {})}


@dataclass
class EvaluationReply:
    """Reply to an evaluation request; arrays are flat, row-major."""

    success: bool
    message: str
    n_designs: int = 0
    n_objectives: int = 0
    objectives: list[float] = field(default_factory=list)
    objective_names: list[str] = field(default_factory=list)
    violations: list[float] = field(default_factory=list)
    loads: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loads_shape: list[int] = field(default_factory=list)
    load_names: list[str] = field(default_factory=list)


@dataclass
class DescriptionReply:
    """Reply to a describe request."""

    success: bool
    message: str
    variable_names: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    lower_bounds: list[float] = field(default_factory=list)
    upper_bounds: list[float] = field(default_factory=list)
    objective_names: list[str] = field(default_factory=list)
    load_names: list[str] = field(default_factory=list)
    n_points: int = 0
    fixed_parameter_names: list[str] = field(default_factory=list)
    fixed_parameter_values: list[float] = field(default_factory=list)


def settings_from_flat(flat: Mapping[str, object], **limits: int) -> ModelSettings:
    """ModelSettings from flat parameter names (``<model>.<setting>``, ``<model>.params.<f>``).

    Names of no registered model setting are ignored (a params file holds other parameters
    too); a value of the wrong type raises ModelInputError naming the parameter.
    """
    values: dict[str, dict[str, object]] = {}
    for name, spec in REGISTRY.items():
        known = {s.name: s for s in spec.settings}
        for key, value in flat.items():
            if not key.startswith(f"{name}."):
                continue
            sub = key[len(name) + 1 :]
            if sub in known:
                values.setdefault(name, {})[sub] = known[sub].coerce(value, key)
            elif sub.startswith("params.") and sub[7:] in {f.name for f in spec.fixed_fields()}:
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ModelInputError(f"{key} must be a number, got {value!r}")
                values.setdefault(name, {})[sub] = float(value)
    return ModelSettings(values=values, **limits)


def build_model(settings: ModelSettings, model_name: str, case_id: int) -> BalancingModel:
    """Build the model a request names, with the node's settings; raises ModelInputError."""
    spec = model_spec(model_name)
    values = settings.of(model_name)
    if not spec.ready(values):
        raise ModelInputError(f"model {model_name!r} is not configured: {missing(model_name)}")
    return spec.model(case_id, values)


def missing(model_name: str) -> str:
    """What a model that is not ready still needs (its settings' names)."""
    spec = model_spec(model_name)
    if spec.topic_setting is not None:
        topic, filled = spec.topic_setting
        return (
            f"set one of {model_name}.file, {model_name}.{filled}, or {model_name}.{topic} "
            "(and publish on that topic)"
        )
    return "its settings are incomplete"


def check_settings(settings: ModelSettings, deferred: Collection[str] = ()) -> None:
    """Raise ModelInputError unless every model that is ready builds with the settings
    (those in ``deferred`` are left to the first request that names them)."""
    for name, spec in REGISTRY.items():
        if name not in deferred and spec.ready(settings.of(name)):
            build_model(settings, name, spec.cases[0])


class ModelService:
    """Builds models on first use and answers evaluation and description requests."""

    def __init__(self, settings: ModelSettings | None = None) -> None:
        self._settings = settings or ModelSettings()
        self._models: dict[tuple[str, int], BalancingModel] = {}

    def configure(self, settings: ModelSettings, deferred: Collection[str] = ()) -> None:
        """Replace the settings after checking that every model that is ready builds with them
        (a model still waiting for an input, such as a robot description, and those in
        ``deferred`` are checked when a request names them).

        Raises ModelInputError (and keeps the old settings) when one does not.
        """
        check_settings(settings, deferred)
        self._settings = settings
        self._models.clear()

    def model(self, model_name: str, case_id: int) -> BalancingModel:
        key = (model_name, model_spec(model_name).canonical_case(case_id))
        if key not in self._models:
            self._models[key] = build_model(self._settings, *key)
        return self._models[key]

    def describe(self, model_name: str, case_id: int) -> DescriptionReply:
        try:
            model = self.model(model_name, case_id)
        except ModelInputError as exc:
            return DescriptionReply(False, str(exc))
        fixed = model.fixed_parameters()
        return DescriptionReply(
            success=True,
            message="",
            variable_names=list(model.variable_names),
            units=list(model.units),
            lower_bounds=[float(v) for v in model.lower_bounds],
            upper_bounds=[float(v) for v in model.upper_bounds],
            objective_names=list(model.objective_names),
            load_names=list(model.load_names),
            n_points=int(model.n_points),
            fixed_parameter_names=list(fixed),
            fixed_parameter_values=[float(v) for v in fixed.values()],
        )

    def evaluate(
        self,
        model_name: str,
        case_id: int,
        n_variables: int,
        designs: Sequence[float] | np.ndarray,
        return_loads: bool = False,
    ) -> EvaluationReply:
        """Evaluate a flat row-major batch of designs."""
        try:
            model = self.model(model_name, case_id)
            matrix = self._designs_matrix(model, n_variables, designs)
            if return_loads:
                per_design = model.n_points * len(model.load_names)
                limit = self._settings.max_load_values
                if matrix.shape[0] * per_design > limit:
                    raise ModelInputError(
                        f"per-point loads for {matrix.shape[0]} designs would be "
                        f"{matrix.shape[0] * per_design} values, above the limit of {limit}; ask "
                        f"for loads on at most {limit // per_design} designs per request"
                    )
            result = model.evaluate(matrix, return_loads=return_loads)
        except ModelInputError as exc:
            return EvaluationReply(False, str(exc))
        except (ValueError, FloatingPointError, MemoryError) as exc:
            return EvaluationReply(False, f"evaluation failed: {type(exc).__name__}: {exc}")
        reply = EvaluationReply(
            success=True,
            message="",
            n_designs=matrix.shape[0],
            n_objectives=model.n_objectives,
            objectives=result.objectives.ravel().tolist(),
            objective_names=list(model.objective_names),
            violations=result.violations.tolist(),
            load_names=list(model.load_names),
        )
        if return_loads and result.loads is not None:
            reply.loads = np.ascontiguousarray(result.loads, dtype=np.float64).ravel()
            reply.loads_shape = [int(s) for s in result.loads.shape]
        return reply

    def _designs_matrix(
        self, model: BalancingModel, n_variables: int, designs: Sequence[float] | np.ndarray
    ) -> np.ndarray:
        flat = np.asarray(designs, dtype=np.float64).ravel()
        if n_variables != model.n_variables:
            raise ModelInputError(
                f"n_variables is {n_variables}, but model {model.name!r} has "
                f"{model.n_variables} design variables ({', '.join(model.variable_names)})"
            )
        if flat.size == 0:
            raise ModelInputError("designs is empty: send at least one design")
        if flat.size % n_variables:
            raise ModelInputError(
                f"designs has {flat.size} values, not a multiple of n_variables = {n_variables}"
            )
        n = flat.size // n_variables
        if n > self._settings.max_designs:
            raise ModelInputError(
                f"{n} designs in one request exceed the limit of {self._settings.max_designs}; "
                "split the batch"
            )
        return model.validate(flat.reshape(n, n_variables))
