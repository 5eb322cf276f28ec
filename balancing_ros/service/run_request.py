"""A run request, from either front door, checked once into its model or refused with a code
(no ROS).

``~/start`` asks for a run with the node's settings; an ``~/optimize`` goal overrides them with
its fields and its ``parameters`` for that run only. ``settings_for`` gives the run's settings,
``checked_model`` validates them (the only place a run is checked) and every refusal is a
``Refused`` with its ErrorCode; ``check_update`` checks a parameter update, building only what
it touches.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.registry import REGISTRY, model_spec
from balancing_ros.optimizers import validate_options
from balancing_ros.optimizers.memory import check_memory
from balancing_ros.service.bounds import bound_fields
from balancing_ros.service.model_service import (
    build_model,
    check_settings,
    local_input,
    model_values,
)
from balancing_ros.service.model_settings import MODEL_PARAMETERS
from balancing_ros.service.optimizer_settings import (
    RUN_NAMES,
    SERVICE_NAMES,
    OptimizerSettings,
    goal_options,
    goal_parameters,
)
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import OBJECTIVE_OPTION, STATUS_FAILED, check_run

_INVALID = (ModelInputError, TypeError, ValueError, ArithmeticError)


@dataclass(frozen=True)
class RunRequest:
    """A run asked for: parameter values for this run only, minimize options, the goal's id.

    values: parameter name -> value (run parameters and goal ``parameters``); absent names
    keep the node's values. case_from_model: the request gives no case, so a one-case model
    takes its case (else the node's case_id).
    """

    values: Mapping[str, object] = field(default_factory=dict)
    options: Mapping[str, object] = field(default_factory=dict)
    goal_id: bytes | None = None
    case_from_model: bool = False

    GOAL_FIELDS: ClassVar[tuple[str, ...]] = (
        "model", "case_id", "algorithm", "population_size", "generations", "max_evaluations",
        "seed", "weights", "wall_time_limit", "criterion", "options", "parameters",
    )  # fmt: skip
    """The fields of an Optimize goal that ``from_goal`` takes."""

    @classmethod
    def from_goal(
        cls,
        *,
        model: str,
        case_id: int,
        algorithm: str,
        population_size: int,
        generations: int,
        max_evaluations: int,
        seed: int,
        weights: Sequence[float],
        wall_time_limit: float,
        criterion: str,
        options: str,
        parameters: str,
        goal_id: bytes | None = None,
    ) -> RunRequest:
        """The request of an Optimize goal's fields (empty or 0 where marked: the node's)."""
        values: dict[str, object] = dict(goal_parameters(str(parameters)))
        values.update(
            population_size=int(population_size),
            generations=int(generations),
            max_evaluations=int(max_evaluations),
            seed=int(seed),
        )
        given = {
            "model": model,
            "case_id": int(case_id),
            "algorithm": algorithm,
            "weights": [float(w) for w in weights],
            "wall_time_limit": float(wall_time_limit),
            "criterion": criterion,
        }
        values.update({k: v for k, v in given.items() if v})
        return cls(values, goal_options(str(options)), goal_id, case_from_model=not case_id)


def settings_for(base: OptimizerSettings, request: RunRequest) -> OptimizerSettings:
    """The run's settings: the node's, with the request's values; raises Refused."""
    values = dict(request.values)
    if request.case_from_model:
        spec = REGISTRY.get(str(values.get("model", base.run.model)))
        if spec is not None and len(spec.cases) == 1:
            values["case_id"] = spec.cases[0]
    return base.overridden(values, request.options)


def checked_model(settings: OptimizerSettings) -> BalancingModel | None:
    """Validate a run's settings once; its model, built (raises Refused with the code).

    None for a remote run of a model whose input the model nodes take from a topic: they
    describe it when the run starts.
    """
    config, models = settings.run, settings.models
    try:
        check_run(config)
    except _INVALID as exc:
        raise Refused(ErrorCode.INVALID_REQUEST, str(exc)) from None
    if settings.node.evaluator == "remote" and not local_input(models, config.model):
        return None
    try:
        model = build_model(models, config.model, config.effective_case)
    except _INVALID as exc:
        ready = model_spec(config.model).ready(model_values(models, config.model))
        code = ErrorCode.INVALID_REQUEST if ready else ErrorCode.MODEL_UNAVAILABLE
        raise Refused(code, str(exc)) from None
    try:
        run = validate_options(model, config.algorithm, **config.minimize_kwargs(model))
        _check_objective_option(config.options, model.n_objectives)
    except _INVALID as exc:
        raise Refused(ErrorCode.INVALID_REQUEST, str(exc)) from None
    try:
        check_memory(
            config.algorithm,
            run.population_size,
            model.n_variables,
            model.n_objectives,
            model.n_points,
        )
    except ValueError as exc:
        raise Refused(ErrorCode.TOO_LARGE, str(exc)) from None
    return model


def _check_objective_option(options: Mapping[str, object], n_objectives: int) -> None:
    if OBJECTIVE_OPTION not in options:
        return
    index = options[OBJECTIVE_OPTION]
    if isinstance(index, bool) or not isinstance(index, int):
        raise ValueError(f"option objective must be an objective index, got {index!r}")
    if not 0 <= index < n_objectives:
        raise ValueError(f"option objective must be 0..{n_objectives - 1}, got {index}")


def initial_settings(values: Mapping[str, object]) -> OptimizerSettings:
    """A node's settings at start-up, every model and the run checked; raises Refused."""
    settings = OptimizerSettings.from_values(values)
    try:
        check_settings(settings.models)
    except _INVALID as exc:
        raise Refused(ErrorCode.INVALID_REQUEST, str(exc)) from None
    checked_model(settings)
    return settings


def check_update(current: OptimizerSettings, values: Mapping[str, object]) -> OptimizerSettings:
    """The settings after a parameter update, checked; raises Refused.

    Only what the update touches is checked: the models when a model setting or a batch limit
    changes, the run (building its model) when a run parameter, the evaluator, a batch limit
    or a setting of the run's model changes; an update of the reporting parameters builds
    nothing.
    """
    new = current.overridden(values, current.run.options)
    changed = set(values)
    if changed & (set(MODEL_PARAMETERS) | SERVICE_NAMES):
        try:
            check_settings(new.models)
        except _INVALID as exc:
            raise Refused(ErrorCode.INVALID_REQUEST, str(exc)) from None
    run_inputs = RUN_NAMES | SERVICE_NAMES | {"evaluator", "model_nodes"}
    if changed & run_inputs or any(n.startswith(f"{new.run.model}.") for n in changed):
        checked_model(new)
    return new


def as_refused(exc: Exception) -> Refused:
    """A refusal as it is; any other failure to accept a run as INVALID_REQUEST."""
    if isinstance(exc, Refused):
        return exc
    return Refused(ErrorCode.INVALID_REQUEST, f"cannot accept the run: {type(exc).__name__}: {exc}")


def trigger_message(refused: Refused) -> str:
    """The message of a ``~/start`` refusal: BUSY's names the run; the others say why."""
    return (
        refused.message if refused.code == ErrorCode.BUSY else f"invalid configuration: {refused}"
    )


def refusal_fields(refused: Refused, label: Mapping[str, object]) -> dict[str, object]:
    """The RunResult fields of a request that did not run (status failed, no result)."""
    return {
        **label,
        "status": STATUS_FAILED,
        "message": refused.message,
        "error_code": int(refused.code),
        "active_run_id": refused.active_run_id,
        "best_fitness": float("nan"),
        "best_violation": float("nan"),
        **bound_fields(None, float("nan")),
    }
