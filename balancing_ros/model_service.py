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

from balancing_ros.models import MODELS, BalancingModel, ModelInputError, get_model

APR20_CASES = (1, 2, 3)
PUMA560_CASES = (0,)
# PUMA-560 has one case, 0; case_id 1 names the same case, so a configuration made for APR 20's
# default case 1 stays valid when its model becomes puma560.
PUMA560_CASE_ALIASES = {1: 0}
CASE_RULE = "apr20: case_id 1, 2 or 3; puma560: case_id 0 (1 names the same case)"

DEFAULT_MAX_DESIGNS = 100_000
DEFAULT_MAX_LOAD_VALUES = 20_000_000


@dataclass(frozen=True)
class ModelSettings:
    """Settings the model node's parameters give to the models.

    apr20_grid: 0 for the paper's 4 workspace corners, n >= 2 for an n x n grid.
    puma560_step_deg: grid step of both joint angles in degrees.
    *_params: overrides of the fixed parameters (field name -> value, SI units).
    max_designs: largest batch accepted; max_load_values: largest number of per-point load
    values (designs x points x components) returned in one reply.
    """

    apr20_grid: int = 0
    apr20_constraints: str = "deflection"
    puma560_step_deg: float = 20.0
    puma560_variant: str = "exact"
    apr20_params: Mapping[str, float] = field(default_factory=dict)
    puma560_params: Mapping[str, float] = field(default_factory=dict)
    max_designs: int = DEFAULT_MAX_DESIGNS
    max_load_values: int = DEFAULT_MAX_LOAD_VALUES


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
    settings_hash: str = ""
    settings: str = ""


def params_type(model_name: str) -> type:
    """The frozen dataclass of a model's fixed parameters."""
    if model_name == "apr20":
        from balancing_ros.models.apr20 import APR20Params

        return APR20Params
    if model_name == "puma560":
        from balancing_ros.models.puma560 import PUMA560Params

        return PUMA560Params
    raise ModelInputError(f"unknown model {model_name!r}; known models: {', '.join(MODELS)}")


def canonical_case(model_name: str, case_id: int) -> int:
    """The case a request's case_id names (see CASE_RULE); raises ModelInputError otherwise."""
    if model_name not in MODELS:
        raise ModelInputError(f"unknown model {model_name!r}; known models: {', '.join(MODELS)}")
    case_id = int(case_id)
    if model_name == "puma560":
        case_id = PUMA560_CASE_ALIASES.get(case_id, case_id)
    cases = APR20_CASES if model_name == "apr20" else PUMA560_CASES
    if case_id not in cases:
        raise ModelInputError(f"{model_name} has no case_id {case_id} ({CASE_RULE})")
    return case_id


def model_kwargs(settings: ModelSettings, model_name: str, case_id: int) -> dict[str, object]:
    """Keyword arguments of ``get_model`` for a model, case and node settings."""
    case_id = canonical_case(model_name, case_id)
    if model_name == "apr20":
        params = params_type("apr20")(**settings.apr20_params)
        return {
            "case": case_id,
            "grid": settings.apr20_grid or None,
            "constraints": settings.apr20_constraints,
            "params": params,
        }
    if model_name == "puma560":
        params = params_type("puma560")(**settings.puma560_params)
        return {
            "step_deg": settings.puma560_step_deg,
            "variant": settings.puma560_variant,
            "params": params,
        }
    raise ModelInputError(f"unknown model {model_name!r}; known models: {', '.join(MODELS)}")


def build_model(settings: ModelSettings, model_name: str, case_id: int) -> BalancingModel:
    """Build the model a request names, with the node's settings; raises ModelInputError.

    Settings under which the model cannot be built (a value too large to square, ...) or under
    which the centre of its bounds does not evaluate to finite numbers are refused.
    """
    try:
        model = get_model(model_name, **model_kwargs(settings, model_name, case_id))
        probe = (np.asarray(model.lower_bounds) + np.asarray(model.upper_bounds)) / 2.0
        with np.errstate(all="ignore"):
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


def check_settings(settings: ModelSettings) -> None:
    """Raise ModelInputError unless every model (every APR 20 case) builds with the settings."""
    for name, cases in (("apr20", APR20_CASES), ("puma560", PUMA560_CASES)):
        for case in cases:
            build_model(settings, name, case)


def model_fingerprint(model: BalancingModel) -> dict[str, object]:
    """Everything that decides a built model's evaluations, as plain JSON values."""
    described: dict[str, object] = {"model": model.name, "n_points": int(model.n_points)}
    for attribute in ("case", "grid", "constraints", "step_deg", "profile", "variant"):
        if hasattr(model, attribute):
            described[attribute] = getattr(model, attribute)
    described["fixed_parameters"] = {k: repr(float(v)) for k, v in model.fixed_parameters().items()}
    return described


def settings_hash(settings: Mapping[str, object]) -> str:
    """A short, stable hash of JSON-able settings (sorted keys)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class ModelService:
    """Builds models on first use and answers evaluation and description requests."""

    def __init__(self, settings: ModelSettings | None = None) -> None:
        self._settings = settings or ModelSettings()
        self._models: dict[tuple[str, int], BalancingModel] = {}
        self._hashes: dict[tuple[str, int], str] = {}

    @property
    def settings(self) -> ModelSettings:
        return self._settings

    def configure(self, settings: ModelSettings) -> None:
        """Replace the settings after checking that every model builds with them.

        Raises ModelInputError (and keeps the old settings) when one does not.
        """
        check_settings(settings)
        self._settings = settings
        self._models.clear()
        self._hashes.clear()

    def model(self, model_name: str, case_id: int) -> BalancingModel:
        key = (model_name, canonical_case(model_name, case_id))
        if key not in self._models:
            model = build_model(self._settings, *key)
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
            raise ModelInputError(
                f"{n} designs in one request exceed the limit of {self._settings.max_designs}; "
                "split the batch"
            )
        return model.validate(flat.reshape(n, n_variables))
