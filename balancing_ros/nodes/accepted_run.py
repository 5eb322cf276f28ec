"""A run as the optimiser node accepted it, and the one slot runs take (no rclpy objects).

Everything a run uses is fixed when it is accepted: its options, evaluator, reporting and the
model built with the node's model settings at that moment; later parameter changes do not
touch it. ``settings`` describes all of it as JSON values, ``settings_hash`` identifies it, and
``model_hash`` identifies the model alone (its complete fingerprint: a remote model node must
report the same). ``settings["model_settings"]`` rebuilds the model
(``service.model_identity.model_from_settings``).
"""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

from balancing_ros.export import STEEL_DENSITY
from balancing_ros.models import BalancingModel
from balancing_ros.service.bounds import LowerBound
from balancing_ros.service.model_identity import model_hash, model_record
from balancing_ros.service.model_service import settings_hash
from balancing_ros.service.optimizer_settings import OptimizerSettings
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.run_bounds import run_bound
from balancing_ros.service.run_request import checked_model
from balancing_ros.service.runs import RunConfig, new_run_id, resolve_seed


@dataclass(frozen=True)
class Evaluator:
    """Where a run's designs are evaluated: "local", or "remote" on the model nodes."""

    kind: str = "local"
    model_nodes: tuple[str, ...] = ("/balancing_model",)
    timeout: float = 10.0


@dataclass
class AcceptedRun:
    """A run with its whole configuration fixed; ``cancel`` stops it, ``goal_id`` owns it.

    model_values: the setting values the model was built from (``ModelSettings.of``), kept in
    the settings so that they rebuild it; None: not recorded.
    """

    run_id: str
    seed: int
    config: RunConfig
    model: BalancingModel | None  # None: described by the model nodes when the run starts
    evaluator: Evaluator
    publish_every: int
    min_subscribers: int = 0
    subscriber_timeout: float = 0.0
    goal_id: bytes | None = None
    feedback_period: float = 0.1
    cancel: threading.Event = field(default_factory=threading.Event)
    model_values: Mapping[str, object] | None = None
    bound: LowerBound | None = None  # a proven lower bound of the run's fitness, if any
    density: float = STEEL_DENSITY  # kg/m^3 of the counterweights shown (``design_topics``)

    @cached_property
    def settings(self) -> dict[str, object]:
        c = self.config
        return {
            "run": {
                "model": c.model,
                "case_id": c.effective_case,
                "algorithm": c.algorithm,
                "population_size": c.population_size,
                "generations": c.generations,
                "max_evaluations": c.max_evaluations,
                "seed": self.seed,
                "weights": [float(w) for w in c.weights],
                "criterion": c.criterion,
                "wall_time_limit": c.wall_time_limit,
            },
            "evaluator": {
                "kind": self.evaluator.kind,
                "model_nodes": list(self.evaluator.model_nodes),
                "remote_timeout": self.evaluator.timeout,
            },
            "publish_every": self.publish_every,
            "model_settings": (
                {"model": c.model, "from": "the model nodes"}
                if self.model is None
                else model_record(self.model, c.effective_case, self.model_values)
            ),
        }

    @cached_property
    def settings_json(self) -> str:
        return json.dumps(self.settings, sort_keys=True)

    @cached_property
    def settings_hash(self) -> str:
        return settings_hash(self.settings)

    @cached_property
    def model_hash(self) -> str | None:
        """Of the model's settings; None when the model nodes hold them (a topic's input)."""
        return None if self.model is None else model_hash(self.model)


class RunSlot:
    """The one run the node executes at a time; reserve and release are atomic."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._active: AcceptedRun | None = None

    @property
    def active(self) -> AcceptedRun | None:
        return self._active

    def reserve(self, run: AcceptedRun) -> None:
        """Take the slot for a run; Refused(BUSY) naming the active run when it is taken."""
        with self._lock:
            active = self._active
            if active is not None:
                raise Refused(
                    ErrorCode.BUSY,
                    f"a run is going ({active.run_id}); cancel it or wait for its result",
                    active_run_id=active.run_id,
                )
            self._active = run

    def release(self, run: AcceptedRun) -> None:
        """Free the slot if this run holds it."""
        with self._lock:
            if self._active is run:
                self._active = None

    def cancel(self, goal_id: bytes | None = None) -> AcceptedRun | None:
        """Cancel the active run (only the run of ``goal_id`` when one is given); return it."""
        with self._lock:
            run = self._active
            if run is None or (goal_id is not None and run.goal_id != goal_id):
                return None
            run.cancel.set()
            return run


def accept(settings: OptimizerSettings, goal_id: bytes | None = None) -> AcceptedRun:
    """A run of these settings, checked once and fixed now; raises Refused with the code."""
    model = checked_model(settings)
    seed = resolve_seed(settings.run.seed)
    node = settings.node
    return AcceptedRun(
        run_id=new_run_id(settings.run, seed),
        seed=seed,
        config=settings.run,
        model=model,
        evaluator=Evaluator(node.evaluator, node.model_nodes, node.remote_timeout),
        publish_every=node.publish_every,
        min_subscribers=node.min_subscribers,
        subscriber_timeout=node.subscriber_timeout,
        goal_id=goal_id,
        feedback_period=node.feedback_period,
        model_values=None if model is None else settings.models.of(settings.run.model),
        bound=None if model is None else run_bound(model, settings.run),
        density=settings.models.counterweight_density,
    )
