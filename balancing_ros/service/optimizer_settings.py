"""The optimiser node's settings: its parameter tables and their typed values (no ROS).

Every parameter of the optimiser node is a ``Setting`` of one table: the run parameters
(``RUN_PARAMETERS``, RunConfig's fields), the node's own (``NODE_SETTINGS``), the models'
(``<model>.<setting>``, ``<model>.params.<field>``) and the batch limits (``SERVICE_SETTINGS``).
``OptimizerSettings.from_values`` types a flat mapping of parameter names to values (as ROS
gives them, or as a goal's ``parameters`` JSON gives them) into one frozen dataclass; a value
that does not fit its setting raises Refused(INVALID_REQUEST) naming the parameter.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field

from balancing_ros.models import ModelInputError
from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import (
    ModelSettings,
)
from balancing_ros.service.model_settings import (
    MODEL_PARAMETERS,
    SERVICE_SETTINGS,
    model_settings_from,
    names_of,
    typed,
)
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import RUN_PARAMETERS, RunConfig

EVALUATORS = ("local", "remote")

NODE_SETTINGS = (
    Setting(
        "evaluator",
        "string",
        "local",
        "'local': evaluate in this process; 'remote': on the model_nodes",
    ),
    Setting(
        "model_nodes",
        "string_array",
        ["/balancing_model"],
        "model nodes for remote evaluation; each population is split across them",
    ),
    Setting(
        "remote_timeout", "double", 10.0, "seconds to wait for a model node's reply", 0.01, 3600.0
    ),
    Setting(
        "publish_every",
        "integer",
        1,
        "publish every Nth generation report (the last is always published)",
        1,
        10**6,
    ),
    Setting(
        "min_subscribers",
        "integer",
        0,
        "before a run starts, wait until the reports (~/generation and ~/generation_batch "
        "together) and ~/result each have this many matched subscriptions (e.g. a recorder), "
        "up to subscriber_timeout seconds",
        0,
        1000,
    ),
    Setting("subscriber_timeout", "double", 10.0, "seconds to wait for min_subscribers", 0.0,
            3600.0),
    Setting("feedback_period", "double", 0.1,
            "least seconds between two feedback messages of an action goal (the run's last "
            "report is always sent); 0: one per published report", 0.0, 3600.0),
)  # fmt: skip
"""The optimiser node's own parameters besides RUN_PARAMETERS and the model settings."""

RUN_NAMES = frozenset(s.name for s in RUN_PARAMETERS)
NODE_NAMES = frozenset(s.name for s in NODE_SETTINGS)
SERVICE_NAMES = frozenset(s.name for s in SERVICE_SETTINGS)
ALL_PARAMETERS: dict[str, Setting] = {
    **names_of({"": (*RUN_PARAMETERS, *NODE_SETTINGS, *SERVICE_SETTINGS)}),
    **MODEL_PARAMETERS,
}
"""Every parameter of the optimiser node -> its setting."""
GOAL_PARAMETERS = frozenset(ALL_PARAMETERS) - RUN_NAMES
"""The names a goal's ``parameters`` may hold (the run parameters are the goal's own fields)."""


@dataclass(frozen=True)
class NodeSettings:
    """The optimiser node's own parameters (NODE_SETTINGS), typed; see their descriptions."""

    evaluator: str = "local"
    model_nodes: tuple[str, ...] = ("/balancing_model",)
    remote_timeout: float = 10.0
    publish_every: int = 1
    min_subscribers: int = 0
    subscriber_timeout: float = 10.0
    feedback_period: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "model_nodes", tuple(self.model_nodes))

    def check(self) -> None:
        """Raise ModelInputError unless the evaluator can be used."""
        if self.evaluator not in EVALUATORS:
            raise ModelInputError(
                f"evaluator must be one of {', '.join(EVALUATORS)}, got {self.evaluator!r}"
            )
        if self.evaluator == "remote" and not self.model_nodes:
            raise ModelInputError("evaluator 'remote' needs at least one name in model_nodes")


def run_config_from(values: Mapping[str, object], options: Mapping[str, object]) -> RunConfig:
    """A RunConfig from flat values (absent names: the defaults) and minimize options."""
    kwargs = {s.name: typed(s, values[s.name], s.name) for s in RUN_PARAMETERS if s.name in values}
    if "weights" in kwargs:
        kwargs["weights"] = tuple(kwargs["weights"])
    return RunConfig(**kwargs, options=dict(options))


@dataclass(frozen=True)
class OptimizerSettings:
    """Everything the optimiser's parameters decide, typed: the run, the node, the models.

    values: the flat parameter values these were typed from (name -> value).
    """

    run: RunConfig
    node: NodeSettings
    models: ModelSettings
    values: Mapping[str, object] = field(default_factory=dict, compare=False)

    @classmethod
    def from_values(
        cls, values: Mapping[str, object], options: Mapping[str, object] | None = None
    ) -> OptimizerSettings:
        """Type flat parameter values; raise Refused(INVALID_REQUEST) naming a bad one."""
        try:
            node = NodeSettings(
                **{
                    s.name: typed(s, values[s.name], s.name)
                    for s in NODE_SETTINGS
                    if s.name in values
                }
            )
            node.check()
            return cls(
                run=run_config_from(values, options or {}),
                node=node,
                models=model_settings_from(values),
                values=dict(values),
            )
        except (ModelInputError, TypeError, ValueError, ArithmeticError) as exc:
            raise Refused(ErrorCode.INVALID_REQUEST, str(exc)) from None

    def overridden(
        self, values: Mapping[str, object], options: Mapping[str, object] | None = None
    ) -> OptimizerSettings:
        """These settings with some parameters' values (and the run's options) replaced."""
        return OptimizerSettings.from_values({**self.values, **values}, options)


def json_object(text: str, what: str) -> dict[str, object]:
    """A goal field's JSON object ('' for an empty one); Refused(INVALID_REQUEST) otherwise."""
    try:
        value = json.loads(text) if text.strip() else {}
    except ValueError as exc:
        raise Refused(ErrorCode.INVALID_REQUEST, f"{what} are not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise Refused(ErrorCode.INVALID_REQUEST, f"{what} must be a JSON object, got {text!r}")
    return value


def goal_parameters(text: str) -> dict[str, object]:
    """A goal's ``parameters``: a JSON object of optimiser parameter names -> values ('' for
    none); raises Refused(INVALID_REQUEST) for malformed JSON, a name that is no parameter of
    the node, or a run parameter (those are the goal's own fields)."""
    parameters = json_object(text, "goal parameters")
    run = sorted(set(parameters) & RUN_NAMES)
    if run:
        raise Refused(
            ErrorCode.INVALID_REQUEST,
            f"goal parameters {', '.join(run)} are fields of the goal: give them there",
        )
    unknown = sorted(set(parameters) - GOAL_PARAMETERS)
    if unknown:
        raise Refused(
            ErrorCode.INVALID_REQUEST,
            f"goal parameters can be model settings, the evaluator's and the reporting "
            f"parameters; not {', '.join(unknown)}",
        )
    return parameters


def goal_options(text: str) -> dict[str, object]:
    """A goal's ``options`` (a JSON object of further minimize options; '' for none)."""
    options = json_object(text, "goal options")
    return options
