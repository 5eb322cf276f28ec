"""Optimiser node: runs optimisations on request and publishes their progress and results.

Services ``~/start`` and ``~/cancel`` (std_srvs/Trigger) run with the node's parameters; the
action ``~/optimize`` (balancing_interfaces/action/Optimize) runs with the goal's configuration.
Topics: ``~/generation`` (GenerationReport, every ``publish_every`` generations and the last) and
``~/result`` (RunResult, transient-local: a late subscriber still gets the last result).
One run at a time; it runs on a worker thread while a multi-threaded executor keeps the services
responsive.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, field

from balancing_interfaces.action import Optimize
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from balancing_ros.model_service import ModelSettings
from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.nodes.conversions import float_array
from balancing_ros.nodes.model_parameters import (
    declare_model_parameters,
    descriptor,
    float_range,
    integer_range,
    model_settings,
)
from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS
from balancing_ros.nodes.remote_model import RemoteEvaluationError, RemoteModel
from balancing_ros.nodes.runner import StartupError, run_node
from balancing_ros.optimizers import GenerationInfo
from balancing_ros.runs import (
    STATUS_FAILED,
    RunConfig,
    RunOutcome,
    check_config,
    execute_run,
    new_run_id,
    resolve_seed,
)

NODE_NAME = "balancing_optimizer"
EVALUATORS = ("local", "remote")


@dataclass
class ActiveRun:
    """The run in progress: its id and the event that cancels it."""

    run_id: str
    cancel: threading.Event = field(default_factory=threading.Event)


def goal_options(text: str) -> dict[str, object]:
    """A goal's ``options`` (a JSON object of further minimize options; '' for none)."""
    options = json.loads(text) if text else {}
    if not isinstance(options, dict):
        raise ValueError(f"goal options must be a JSON object, got {text!r}")
    return options


class OptimizerNode(Node):
    """Runs one optimisation at a time and publishes per-generation reports and results."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        defaults = RunConfig()
        self.declare_parameter("model", defaults.model, descriptor("'apr20' or 'puma560'"))
        self.declare_parameter(
            "case_id", defaults.case_id, descriptor("APR 20 case 1-3", **integer_range(1, 3))
        )
        self.declare_parameter(
            "algorithm", defaults.algorithm, descriptor("optimiser: one of optimizers.METHODS")
        )
        self.declare_parameter(
            "population_size",
            defaults.population_size,
            descriptor(
                "designs per generation (0: the algorithm's default)", **integer_range(0, 10**6)
            ),
        )
        self.declare_parameter(
            "generations",
            defaults.generations,
            descriptor("generations (0: until max_evaluations)", **integer_range(0, 10**7)),
        )
        self.declare_parameter(
            "max_evaluations",
            defaults.max_evaluations,
            descriptor(
                "evaluation budget (0: no limit beyond generations)", **integer_range(0, 10**10)
            ),
        )
        self.declare_parameter(
            "seed", defaults.seed, descriptor("random seed; negative draws one (reported)")
        )
        self.declare_parameter(
            "weights",
            list(defaults.weights),
            descriptor("PUMA-560 min-max weights of f1..f4, non-negative, summing to 1"),
        )
        self.declare_parameter(
            "criterion",
            defaults.criterion,
            descriptor(
                "PUMA-560 fitness: 'weighted_sum' (Table 1 as printed) or 'minmax' (eq. 12)"
            ),
        )
        self.declare_parameter(
            "evaluator",
            "local",
            descriptor("'local': evaluate in this process; 'remote': on the model_nodes"),
        )
        self.declare_parameter(
            "model_nodes",
            ["/balancing_model"],
            descriptor("model nodes for remote evaluation; each population is split across them"),
        )
        self.declare_parameter(
            "remote_timeout",
            10.0,
            descriptor("seconds to wait for a model node's reply", **float_range(0.01, 3600.0)),
        )
        self.declare_parameter(
            "publish_every",
            1,
            descriptor(
                "publish every Nth generation report (the last is always published)",
                **integer_range(1, 10**6),
            ),
        )
        self.declare_parameter(
            "min_subscribers",
            0,
            descriptor(
                "before a run starts, wait until ~/generation and ~/result each have this many "
                "matched subscriptions (e.g. a recorder), up to subscriber_timeout seconds",
                **integer_range(0, 1000),
            ),
        )
        self.declare_parameter(
            "subscriber_timeout",
            10.0,
            descriptor("seconds to wait for min_subscribers", **float_range(0.0, 3600.0)),
        )
        declare_model_parameters(self)
        try:
            self._check(self._config_from({}), model_settings(self), self._evaluator_from({}))
        except (ValueError, ModelInputError) as exc:
            raise StartupError(f"invalid optimiser parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lock = threading.Lock()
        self._active: ActiveRun | None = None
        self._worker: threading.Thread | None = None
        services = MutuallyExclusiveCallbackGroup()
        self._remote_group = ReentrantCallbackGroup()
        self._generation_pub = self.create_publisher(
            GenerationReport, "~/generation", GENERATION_QOS
        )
        self._result_pub = self.create_publisher(RunResult, "~/result", RESULT_QOS)
        self.create_service(Trigger, "~/start", self._on_start, callback_group=services)
        self.create_service(Trigger, "~/cancel", self._on_cancel, callback_group=services)
        self._action = ActionServer(
            self,
            Optimize,
            "~/optimize",
            execute_callback=self._execute_goal,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel_goal,
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info("ready: ~/start, ~/cancel, ~/optimize")

    # Configuration -------------------------------------------------------------------------

    def _value(self, name: str, pending: dict[str, Parameter]) -> object:
        return (pending.get(name) or self.get_parameter(name)).value

    def _config_from(self, pending: dict[str, Parameter]) -> RunConfig:
        value = lambda name: self._value(name, pending)  # noqa: E731
        return RunConfig(
            model=str(value("model")),
            case_id=int(value("case_id")),
            algorithm=str(value("algorithm")),
            population_size=int(value("population_size")),
            generations=int(value("generations")),
            max_evaluations=int(value("max_evaluations")),
            seed=int(value("seed")),
            weights=tuple(float(w) for w in value("weights")),
            criterion=str(value("criterion")),
        )

    def _evaluator_from(self, pending: dict[str, Parameter]) -> tuple[str, list[str], float]:
        return (
            str(self._value("evaluator", pending)),
            [str(n) for n in self._value("model_nodes", pending)],
            float(self._value("remote_timeout", pending)),
        )

    @staticmethod
    def _check(
        config: RunConfig, settings: ModelSettings, evaluator: tuple[str, list[str], float]
    ) -> BalancingModel:
        kind, model_nodes, _ = evaluator
        if kind not in EVALUATORS:
            raise ValueError(f"evaluator must be one of {', '.join(EVALUATORS)}, got {kind!r}")
        if kind == "remote" and not model_nodes:
            raise ValueError("evaluator 'remote' needs at least one name in model_nodes")
        return check_config(config, settings)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        pending = {p.name: p for p in params}
        if any(p.type_ == ParameterType.PARAMETER_NOT_SET for p in params):
            return SetParametersResult(successful=False, reason="parameters cannot be unset")
        try:
            self._check(
                self._config_from(pending),
                model_settings(self, pending),
                self._evaluator_from(pending),
            )
        except (ValueError, TypeError, ModelInputError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _config_from_goal(self, goal: Optimize.Goal) -> RunConfig:
        defaults = self._config_from({})
        return RunConfig(
            model=goal.model or defaults.model,
            case_id=int(goal.case_id) or defaults.case_id,
            algorithm=goal.algorithm or defaults.algorithm,
            population_size=int(goal.population_size),
            generations=int(goal.generations),
            max_evaluations=int(goal.max_evaluations),
            seed=int(goal.seed),
            weights=tuple(goal.weights) or defaults.weights,
            criterion=goal.criterion or defaults.criterion,
            options=goal_options(goal.options),
        )

    # Runs ----------------------------------------------------------------------------------

    def _reserve(self, config: RunConfig) -> tuple[ActiveRun, int] | str:
        """Claim the run slot; return the run and its seed, or why it cannot start."""
        with self._lock:
            if self._active is not None:
                return f"a run is going ({self._active.run_id}); cancel it or wait for its result"
            seed = resolve_seed(config.seed)
            self._active = ActiveRun(new_run_id(config, seed))
            return self._active, seed

    def _release(self) -> None:
        with self._lock:
            self._active = None

    def _run(
        self,
        config: RunConfig,
        active: ActiveRun,
        seed: int,
        feedback: object | None = None,
    ) -> RunResult:
        """Execute a reserved run, publishing reports; publish and return its RunResult."""
        self._wait_for_subscribers()
        kind, model_nodes, timeout = self._evaluator_from({})
        remote: RemoteModel | None = None
        last: list[GenerationReport] = []
        every = int(self.get_parameter("publish_every").value)
        try:
            model = check_config(config, model_settings(self))
            if kind == "remote":
                remote = RemoteModel(
                    self, model_nodes, config.model, config.effective_case, timeout
                )
                model = remote

            def on_generation(info: GenerationInfo) -> None:
                report = self._report(config, active.run_id, seed, model, info)
                last[:] = [report]
                if info.generation % every == 0:
                    self._publish_report(report, feedback)
                    last.clear()

            outcome = execute_run(
                config,
                model,
                seed=seed,
                run_id=active.run_id,
                on_generation=on_generation,
                cancel=active.cancel,
            )
        except (ValueError, ModelInputError, RemoteEvaluationError) as exc:
            outcome = RunOutcome(active.run_id, config, seed, STATUS_FAILED, str(exc), None, 0.0)
        finally:
            if remote is not None:
                remote.close()
        if last:
            self._publish_report(last[0], feedback)
        result = self._result_message(outcome)
        self._release()
        self._publish(self._result_pub, result)
        self.get_logger().info(
            f"run {outcome.run_id} {outcome.status}: best {result.best_fitness:.6g} after "
            f"{result.evaluations} evaluations in {outcome.wall_time:.3f} s"
        )
        return result

    def _wait_for_subscribers(self) -> None:
        """Hold a run until its topics have min_subscribers matched subscriptions (or timeout)."""
        wanted = int(self.get_parameter("min_subscribers").value)
        deadline = time.monotonic() + float(self.get_parameter("subscriber_timeout").value)
        publishers = (self._generation_pub, self._result_pub)
        while any(p.get_subscription_count() < wanted for p in publishers):
            if time.monotonic() > deadline:
                self.get_logger().warning(f"starting with fewer than {wanted} subscribers")
                return
            time.sleep(0.02)

    def _publish(self, publisher: object, msg: object) -> None:
        """Publish unless the node is shutting down (a run cancelled by SIGINT ends quietly)."""
        try:
            publisher.publish(msg)
        except Exception:
            if self.context.ok():
                raise

    def _publish_report(self, report: GenerationReport, feedback: object | None) -> None:
        self._publish(self._generation_pub, report)
        if feedback is not None and self.context.ok():
            feedback(report)

    def _report(
        self, config: RunConfig, run_id: str, seed: int, model: BalancingModel, info: GenerationInfo
    ) -> GenerationReport:
        msg = GenerationReport()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id = run_id
        msg.model = config.model
        msg.case_id = config.effective_case
        msg.algorithm = config.algorithm
        msg.seed = seed
        msg.generation = int(info.generation)
        msg.evaluations = int(info.nfev)
        msg.best_fitness = float(info.fun)
        msg.mean_fitness = float(info.mean_fitness)
        msg.best_violation = float(info.violation)
        msg.best_parameters = float_array(info.x)
        msg.parameter_names = list(model.variable_names)
        msg.best_objectives = float_array(info.objectives)
        msg.objective_names = list(model.objective_names)
        return msg

    def _result_message(self, outcome: RunOutcome) -> RunResult:
        msg = RunResult(**outcome.summary())
        msg.header.stamp = self.get_clock().now().to_msg()
        return msg

    # Services and action ---------------------------------------------------------------------

    def _on_start(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            config = self._config_from({})
            self._check(config, model_settings(self), self._evaluator_from({}))
        except (ValueError, ModelInputError) as exc:
            response.success, response.message = False, f"invalid configuration: {exc}"
            return response
        reserved = self._reserve(config)
        if isinstance(reserved, str):
            response.success, response.message = False, reserved
            return response
        active, seed = reserved
        self._worker = threading.Thread(
            target=self._run, args=(config, active, seed), name=f"run-{active.run_id}", daemon=True
        )
        self._worker.start()
        response.success, response.message = True, active.run_id
        return response

    def _on_cancel(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            active = self._active
            if active is None:
                response.success, response.message = False, "no run is going"
                return response
            active.cancel.set()
        response.success, response.message = True, f"cancelling {active.run_id}"
        return response

    def _on_goal(self, goal: Optimize.Goal) -> GoalResponse:
        try:
            self._check(
                self._config_from_goal(goal), model_settings(self), self._evaluator_from({})
            )
        except (ValueError, ModelInputError) as exc:
            self.get_logger().warning(f"rejected goal: invalid configuration: {exc}")
            return GoalResponse.REJECT
        with self._lock:
            if self._active is not None:
                self.get_logger().warning(f"rejected goal: run {self._active.run_id} is going")
                return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel_goal(self, _: ServerGoalHandle) -> CancelResponse:
        with self._lock:
            if self._active is not None:
                self._active.cancel.set()
        return CancelResponse.ACCEPT

    def _execute_goal(self, goal_handle: ServerGoalHandle) -> Optimize.Result:
        config = self._config_from_goal(goal_handle.request)
        reserved = self._reserve(config)
        if isinstance(reserved, str):
            goal_handle.abort()
            return Optimize.Result(result=RunResult(status=STATUS_FAILED, message=reserved))
        active, seed = reserved

        def feedback(report: GenerationReport) -> None:
            if goal_handle.is_cancel_requested:
                active.cancel.set()
            goal_handle.publish_feedback(Optimize.Feedback(report=report))

        result = self._run(config, active, seed, feedback)
        if result.status == RunResult.STATUS_SUCCEEDED:
            goal_handle.succeed()
        elif result.status == RunResult.STATUS_CANCELLED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return Optimize.Result(result=result)

    def close(self) -> None:
        """Cancel a running run and wait for it to publish its result."""
        with self._lock:
            if self._active is not None:
                self._active.cancel.set()
        if self._worker is not None:
            self._worker.join(timeout=10.0)
        self._action.destroy()


def main(args: list[str] | None = None) -> int:
    return run_node(
        OptimizerNode, args, executor_factory=lambda: MultiThreadedExecutor(num_threads=4)
    )


if __name__ == "__main__":
    sys.exit(main())
