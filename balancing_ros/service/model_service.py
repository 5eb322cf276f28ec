"""Batch evaluation and description of the models, as the model node serves them (no ROS).

Requests arrive as flat arrays (the shape ROS messages carry); replies are plain dataclasses
with ``success`` and ``message``. Nothing a request contains can raise out of this module: a
malformed request gives ``success=False`` and a message that says what was wrong.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from balancing_ros.export import STEEL_DENSITY
from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import REGISTRY, model_spec
from balancing_ros.models.spec import Values
from balancing_ros.service.model_cache import MODEL_CACHE, ModelCache, cache_key
from balancing_ros.service.refusals import ErrorCode, Refused

CASE_RULE = "; ".join(spec.case_rule for spec in REGISTRY.values())
"""Which case_id each model takes."""

DEFAULT_MAX_DESIGNS = 100_000
DEFAULT_MAX_LOAD_VALUES = 20_000_000


@dataclass(frozen=True)
class ModelSettings:
    """Settings the model node's parameters give to the models.

    values: model name -> setting name -> value (the registry's settings, fixed parameters as
    ``params.<field>``; missing ones take their defaults), e.g.
    ``{model: {"step_deg": 1.0}}``. max_designs: largest batch
    accepted; max_load_values: largest number of per-point load values (designs x points x
    components) returned in one reply; counterweight_density: kg/m^3 of the spheres of a
    balanced description.
    """

    values: Mapping[str, Values] = field(default_factory=dict)
    max_designs: int = DEFAULT_MAX_DESIGNS
    max_load_values: int = DEFAULT_MAX_LOAD_VALUES
    counterweight_density: float = STEEL_DENSITY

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
    settings_hash: str = ""
    error_code: int = ErrorCode.NONE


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
    objective_units: list[str] = field(default_factory=list)
    load_names: list[str] = field(default_factory=list)
    n_points: int = 0
    fixed_parameter_names: list[str] = field(default_factory=list)
    fixed_parameter_values: list[float] = field(default_factory=list)
    settings_hash: str = ""
    settings: str = ""
    error_code: int = ErrorCode.NONE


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


def model_values(
    settings: ModelSettings, model_name: str, fed: str | None = None
) -> dict[str, object]:
    """A model's setting values, with the text last received on the topic its settings name
    (if they name one) as the setting that topic fills."""
    spec = model_spec(model_name)
    values = settings.of(model_name)
    if topic_of(settings, model_name):
        assert spec.topic_setting is not None
        values[spec.topic_setting[1]] = fed or ""
    return values


def topic_of(settings: ModelSettings, model_name: str) -> str:
    """The topic a model's settings take an input from ("" for none)."""
    spec = model_spec(model_name)
    if spec.topic_setting is None:
        return ""
    return str(settings.of(model_name)[spec.topic_setting[0]] or "")


def local_input(settings: ModelSettings, model_name: str) -> bool:
    """Whether a model can be built from the settings alone (it takes no input from a topic)."""
    return not topic_of(settings, model_name)


def build_model(
    settings: ModelSettings,
    model_name: str,
    case_id: int,
    fed: str | None = None,
    cache: ModelCache | None = MODEL_CACHE,
) -> BalancingModel:
    """Build the model a request names, with the node's settings; raises ModelInputError.

    Settings under which the model cannot be built (a value too large to square, ...) or under
    which the centre of its bounds does not evaluate to finite numbers are refused. A model
    built before from the same values is taken from ``cache`` (None: always build).
    """
    spec = model_spec(model_name)
    values = model_values(settings, model_name, fed)
    spec.check(settings.of(model_name))
    if not spec.ready(values):
        if topic_of(settings, model_name):
            raise ModelInputError(
                f"model {model_name!r} is waiting for its input on "
                f"{topic_of(settings, model_name)}: nothing has arrived yet"
            )
        raise ModelInputError(f"model {model_name!r} is not configured: {missing(model_name)}")
    case = spec.canonical_case(case_id)
    if cache is None:
        return _checked_build(model_name, case, values)
    key = cache_key(model_name, case, values)
    return cache.get(key, lambda: _checked_build(model_name, case, values))


def _checked_build(model_name: str, case: int, values: Values) -> BalancingModel:
    """The model of these values, refused unless the centre of its bounds evaluates finite."""
    spec = model_spec(model_name)
    try:
        with np.errstate(all="ignore"):  # an overflow is reported as the error below
            model = spec.model(case, values)
            probe = (np.asarray(model.lower_bounds) + np.asarray(model.upper_bounds)) / 2.0
            evaluation = model.evaluate(probe[None, :])
    except ModelInputError:
        raise
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise ModelInputError(
            f"invalid settings for {model_name!r}: {type(exc).__name__}: {exc}"
        ) from None
    if not (np.isfinite(evaluation.objectives).all() and np.isfinite(evaluation.violations).all()):
        raise ModelInputError(
            f"invalid settings for {model_name!r}: the centre of the bounds evaluates to "
            f"{evaluation.objectives.ravel().tolist()} (not finite); a parameter is out of range"
        )
    return model


def request_code(model_name: str, case_id: int) -> ErrorCode:
    """Why a request's model cannot be had: INVALID_REQUEST for an unknown model or case,
    MODEL_UNAVAILABLE for one that cannot be built now (not configured, waiting for input)."""
    if model_name not in REGISTRY:
        return ErrorCode.INVALID_REQUEST
    try:
        canonical_case(model_name, case_id)
    except ModelInputError:
        return ErrorCode.INVALID_REQUEST
    return ErrorCode.MODEL_UNAVAILABLE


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


def check_settings(settings: ModelSettings) -> None:
    """Raise ModelInputError unless every model builds with the settings (in every case) that
    can: those that are ready and take no input from a topic (checked when it arrives)."""
    for name, spec in REGISTRY.items():
        spec.check(settings.of(name))
        if not topic_of(settings, name) and spec.ready(settings.of(name)):
            for case in spec.cases:
                build_model(settings, name, case)


def canonical_case(model_name: str, case_id: int) -> int:
    """The case a request's case_id names (see CASE_RULE); raises ModelInputError otherwise."""
    spec = model_spec(model_name)
    try:
        return spec.canonical_case(case_id)
    except ModelInputError:
        raise ModelInputError(f"{model_name} has no case_id {case_id} ({CASE_RULE})") from None


def model_fingerprint(model: BalancingModel) -> dict[str, object]:
    """Everything that decides a built model's evaluations, as plain JSON values: its name,
    number of points and ``model.fingerprint()``."""
    return {"model": model.name, "n_points": int(model.n_points), **model.fingerprint()}


def settings_hash(settings: Mapping[str, object]) -> str:
    """A short, stable hash of JSON-able settings (sorted keys)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class ModelService:
    """Builds models on first use and answers evaluation and description requests."""

    def __init__(self, settings: ModelSettings | None = None) -> None:
        self._settings = settings or ModelSettings()
        self._models: dict[tuple[str, int], BalancingModel] = {}
        self._fed: dict[str, str] = {}
        self._fed_good: set[str] = set()  # models built from the text in _fed
        self._hashes: dict[tuple[str, int], str] = {}

    def configure(self, settings: ModelSettings) -> None:
        """Replace the settings after checking them (``check_settings``: a model still waiting
        for an input, such as a robot description, is checked when a request names it).

        Raises ModelInputError (and keeps the old settings) when one does not build.
        """
        check_settings(settings)
        old = {name: topic_of(self._settings, name) for name in REGISTRY}
        self._settings = settings
        self._fed = {n: t for n, t in self._fed.items() if topic_of(settings, n) == old[n]}
        self._fed_good &= set(self._fed)
        self._models.clear()
        self._hashes.clear()

    @property
    def settings(self) -> ModelSettings:
        """The settings in use."""
        return self._settings

    def topics(self) -> dict[str, str]:
        """Model name -> the topic its settings take an input from, for those that name one."""
        return {n: topic_of(self._settings, n) for n in REGISTRY if topic_of(self._settings, n)}

    def feed(self, model_name: str, text: str) -> None:
        """The text arrived on a model's topic: the model is rebuilt from it, in every case.

        Raises ModelInputError when it cannot be built from the text; then the last text it
        was built from stays in use (with none, requests report this error).
        """
        try:
            built = {
                (model_name, case): build_model(self._settings, model_name, case, text)
                for case in model_spec(model_name).cases
            }
        except ModelInputError:
            if model_name not in self._fed_good:
                self._fed[model_name] = text
                self._forget(model_name)
            raise
        self._fed[model_name] = text
        self._fed_good.add(model_name)
        self._forget(model_name)
        for key, model in built.items():
            self._models[key] = model
            self._hashes[key] = settings_hash(model_fingerprint(model))

    def _forget(self, model_name: str) -> None:
        self._models = {k: m for k, m in self._models.items() if k[0] != model_name}
        self._hashes = {k: h for k, h in self._hashes.items() if k[0] != model_name}

    def model(self, model_name: str, case_id: int) -> BalancingModel:
        key = (model_name, canonical_case(model_name, case_id))
        if key not in self._models:
            model = build_model(self._settings, *key, self._fed.get(model_name))
            self._models[key] = model
            self._hashes[key] = settings_hash(model_fingerprint(model))
        return self._models[key]

    def settings_hash(self, model_name: str, case_id: int) -> str:
        """``settings_hash(model_fingerprint(...))`` of a model as it is evaluated now."""
        self.model(model_name, case_id)
        return self._hashes[(model_name, canonical_case(model_name, case_id))]

    def describe(self, model_name: str, case_id: int) -> DescriptionReply:
        try:
            model = self.model(model_name, case_id)
        except ModelInputError as exc:
            return DescriptionReply(False, str(exc), error_code=request_code(model_name, case_id))
        fixed = model.fixed_parameters()
        return DescriptionReply(
            success=True,
            message="",
            variable_names=list(model.variable_names),
            units=list(model.units),
            lower_bounds=[float(v) for v in model.lower_bounds],
            upper_bounds=[float(v) for v in model.upper_bounds],
            objective_names=list(model.objective_names),
            objective_units=list(model.objective_units),
            load_names=list(model.load_names),
            n_points=int(model.n_points),
            fixed_parameter_names=list(fixed),
            fixed_parameter_values=[float(v) for v in fixed.values()],
            settings_hash=self.settings_hash(model_name, case_id),
            settings=json.dumps(model_fingerprint(model), sort_keys=True),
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
        except ModelInputError as exc:
            return EvaluationReply(False, str(exc), error_code=request_code(model_name, case_id))
        try:
            matrix = self._designs_matrix(model, n_variables, designs)
            if return_loads:
                per_design = model.n_points * len(model.load_names)
                limit = self._settings.max_load_values
                if matrix.shape[0] * per_design > limit:
                    raise Refused(
                        ErrorCode.TOO_LARGE,
                        f"per-point loads for {matrix.shape[0]} designs would be "
                        f"{matrix.shape[0] * per_design} values, above the limit of {limit}; ask "
                        f"for loads on at most {limit // per_design} designs per request",
                    )
            result = model.evaluate(matrix, return_loads=return_loads)
        except Refused as exc:
            return EvaluationReply(False, exc.message, error_code=exc.code)
        except ModelInputError as exc:
            return EvaluationReply(False, str(exc), error_code=ErrorCode.INVALID_REQUEST)
        except (ValueError, FloatingPointError, MemoryError) as exc:
            code = (
                ErrorCode.TOO_LARGE if isinstance(exc, MemoryError) else ErrorCode.INVALID_REQUEST
            )
            message = f"evaluation failed: {type(exc).__name__}: {exc}"
            return EvaluationReply(False, message, error_code=code)
        reply = EvaluationReply(
            success=True,
            message="",
            n_designs=matrix.shape[0],
            n_objectives=model.n_objectives,
            objectives=result.objectives.ravel().tolist(),
            objective_names=list(model.objective_names),
            violations=result.violations.tolist(),
            load_names=list(model.load_names),
            settings_hash=self.settings_hash(model_name, case_id),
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
            raise Refused(
                ErrorCode.TOO_LARGE,
                f"{n} designs in one request exceed the limit of {self._settings.max_designs}; "
                "split the batch",
            )
        return model.validate(flat.reshape(n, n_variables))
