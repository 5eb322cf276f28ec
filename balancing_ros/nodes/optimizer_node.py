"""Optimiser node: runs optimisations on request and publishes their progress and results.

Services ``~/start`` and ``~/cancel`` (std_srvs/Trigger) run with the node's parameters; the
action ``~/optimize`` (balancing_interfaces/action/Optimize) runs with the goal's configuration.
Topics: ``~/generation`` (GenerationReport, every ``publish_every`` generations and the last),
``~/generation_batch`` (the same reports, many per GenerationBatch, for recorders: see
``report_batches``) and ``~/result`` (RunResult, transient-local: a late subscriber still gets
the last result).
One run at a time; it runs on a worker thread while a multi-threaded executor keeps the services
responsive. A run's configuration is fixed when it is accepted (``accepted_run``); every goal is
accepted, and one that cannot run is aborted with the reason in its result.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from balancing_interfaces.action import Optimize
from balancing_interfaces.msg import GenerationReport, RunResult
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger

from balancing_ros.models import BalancingModel
from balancing_ros.models.registry import REGISTRY
from balancing_ros.models.spec import Setting
from balancing_ros.nodes.accepted_run import AcceptedRun, Evaluator, RunSlot
from balancing_ros.nodes.conversions import float_array
from balancing_ros.nodes.parameters import (
    Pending,
    check_in_range,
    declare_model_parameters,
    declare_settings,
    model_settings,
    values_of,
)
from balancing_ros.nodes.qos import GENERATION_QOS, RESULT_QOS
from balancing_ros.nodes.remote_model import RemoteModel
from balancing_ros.nodes.report_archive import ReportArchive
from balancing_ros.nodes.report_batches import ReportBatches
from balancing_ros.nodes.runner import StartupError, run_node
from balancing_ros.optimizers import GenerationInfo
from balancing_ros.service.model_service import (
    ModelSettings,
    check_settings,
    local_input,
    model_fingerprint,
)
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.runs import (
    RUN_PARAMETERS,
    STATUS_FAILED,
    RunConfig,
    RunOutcome,
    check_config,
    check_run,
    config_from_values,
    execute_run,
    new_run_id,
    resolve_seed,
)

NODE_NAME = "balancing_optimizer"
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


class FeedbackThrottle:
    """Sends an action goal's reports as feedback, at most one per ``period`` seconds.

    A report that comes sooner is held back; ``flush`` sends the last one held (the run's last
    report), so a client always sees where the run ended. Thousands of reports a second as
    feedback cost the node and every client more CPU than the run itself.
    """

    def __init__(self, send: Callable[[GenerationReport], None], period: float) -> None:
        self._send, self._period = send, period
        self._next = 0.0
        self._held: GenerationReport | None = None

    def __call__(self, report: GenerationReport) -> None:
        now = time.monotonic()
        if now >= self._next:
            self._held = None
            self._next = now + self._period
            self._send(report)
        else:
            self._held = report

    def flush(self) -> None:
        if self._held is not None:
            report, self._held = self._held, None
            self._send(report)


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
        declare_settings(self, RUN_PARAMETERS)
        declare_settings(self, NODE_SETTINGS)
        declare_model_parameters(self)
        try:
            check_settings(model_settings(self))
            self._check(self._config_from({}), model_settings(self), self._evaluator_from({}))
        except (ValueError, TypeError, ArithmeticError) as exc:
            raise StartupError(f"invalid optimiser parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._slot = RunSlot()
        self._worker: threading.Thread | None = None
        services = MutuallyExclusiveCallbackGroup()
        self._remote_group = ReentrantCallbackGroup()
        self._generation_pub = self.create_publisher(
            GenerationReport, "~/generation", GENERATION_QOS
        )
        self._result_pub = self.create_publisher(RunResult, "~/result", RESULT_QOS)
        self._archive = ReportArchive(self)
        self._batches = ReportBatches(self)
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

    def _config_from(self, pending: Pending) -> RunConfig:
        return config_from_values(values_of(self, RUN_PARAMETERS, "", pending))

    def _node_values(self, pending: Pending) -> dict[str, object]:
        """The node's own parameters (NODE_SETTINGS), typed and checked."""
        return values_of(self, NODE_SETTINGS, "", pending)

    def _evaluator_from(self, pending: Pending) -> Evaluator:
        values = self._node_values(pending)
        return Evaluator(
            str(values["evaluator"]),
            tuple(str(n) for n in values["model_nodes"]),  # type: ignore[attr-defined]
            float(values["remote_timeout"]),  # type: ignore[arg-type]
        )

    @staticmethod
    def _check(
        config: RunConfig, settings: ModelSettings, evaluator: Evaluator
    ) -> BalancingModel | None:
        """The run's model, built and checked once; raises ValueError.

        None for a remote run of a model whose input the model nodes take from a topic: they
        describe it when the run starts (and the run fails with the reason if they cannot).
        """
        if evaluator.kind not in EVALUATORS:
            raise ValueError(
                f"evaluator must be one of {', '.join(EVALUATORS)}, got {evaluator.kind!r}"
            )
        if evaluator.kind == "remote" and not evaluator.model_nodes:
            raise ValueError("evaluator 'remote' needs at least one name in model_nodes")
        if evaluator.kind == "remote" and not local_input(settings, config.model):
            check_run(config)
            return None
        return check_config(config, settings)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        pending = {p.name: p for p in params}
        if any(p.type_ == ParameterType.PARAMETER_NOT_SET for p in params):
            return SetParametersResult(successful=False, reason="parameters cannot be unset")
        try:
            settings = model_settings(self, pending)
            check_settings(settings)
            self._node_values(pending)
            self._check(self._config_from(pending), settings, self._evaluator_from(pending))
        except (ValueError, TypeError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # an update is refused, never the node's end
            return SetParametersResult(
                successful=False, reason=f"cannot apply the update: {type(exc).__name__}: {exc}"
            )
        return SetParametersResult(successful=True)

    def _config_from_goal(self, goal: Optimize.Goal) -> RunConfig:
        """The goal's run; its numbers must lie in the ranges of the same-named parameters."""
        for name in ("population_size", "generations", "max_evaluations", "wall_time_limit"):
            check_in_range(self, name, getattr(goal, name), f"goal {name}")
        defaults = self._config_from({})
        model = goal.model or defaults.model
        return RunConfig(
            model=model,
            case_id=int(goal.case_id) or _default_case(model, defaults.case_id),
            algorithm=goal.algorithm or defaults.algorithm,
            population_size=int(goal.population_size),
            generations=int(goal.generations),
            max_evaluations=int(goal.max_evaluations),
            seed=int(goal.seed),
            weights=tuple(float(w) for w in goal.weights) or defaults.weights,
            criterion=goal.criterion or defaults.criterion,
            options=goal_options(goal.options),
            wall_time_limit=float(goal.wall_time_limit) or defaults.wall_time_limit,
        )

    def _accept(self, config: RunConfig, goal_id: bytes | None = None) -> AcceptedRun:
        """Fix a run's whole configuration now; raise ValueError when it cannot run."""
        settings = model_settings(self)
        model = self._check(config, settings, self._evaluator_from({}))
        seed = resolve_seed(config.seed)
        values = self._node_values({})
        return AcceptedRun(
            run_id=new_run_id(config, seed),
            seed=seed,
            config=config,
            model=model,
            evaluator=self._evaluator_from({}),
            publish_every=int(values["publish_every"]),  # type: ignore[call-overload]
            min_subscribers=int(values["min_subscribers"]),  # type: ignore[call-overload]
            subscriber_timeout=float(values["subscriber_timeout"]),  # type: ignore[arg-type]
            goal_id=goal_id,
            model_values=None if model is None else settings.of(config.model),
        )

    # Runs ----------------------------------------------------------------------------------

    def _run(self, run: AcceptedRun, feedback: FeedbackThrottle | None = None) -> RunResult:
        """Execute a reserved run, publishing reports; publish and return its RunResult.

        Whatever happens in the run, it ends with a result and frees the slot.
        """
        try:
            outcome = self._execute(run, feedback)
        except Refused as exc:  # e.g. a model node with another model: its code
            outcome = self._failed(run, f"{type(exc).__name__}: {exc}", exc.code)
        except Exception as exc:  # any failure ends the run, not the node
            outcome = self._failed(run, f"{type(exc).__name__}: {exc}")
        finally:
            self._slot.release(run)
        try:
            result = self._result_message(outcome, run)
        except Exception as exc:  # a result goes out whatever the outcome holds
            result = self._result_message(self._failed(run, f"cannot report: {exc}"), run)
        result.reports_published = self._archive.finish(run.run_id)
        self._guarded(self._batches.flush)
        self._publish(self._result_pub, result)
        self.get_logger().info(
            f"run {outcome.run_id} {outcome.status}: best {result.best_fitness:.6g} after "
            f"{result.evaluations} evaluations in {outcome.wall_time:.3f} s"
            + ("" if outcome.status != STATUS_FAILED else f": {outcome.message}")
        )
        return result

    @staticmethod
    def _failed(
        run: AcceptedRun, message: str, code: ErrorCode = ErrorCode.RUN_FAILED
    ) -> RunOutcome:
        return RunOutcome(
            run.run_id, run.config, run.seed, STATUS_FAILED, message, None, 0.0, error_code=code
        )

    def _execute(self, run: AcceptedRun, feedback: FeedbackThrottle | None) -> RunOutcome:
        self._wait_for_subscribers(run)
        config, remote = run.config, None
        last: list[GenerationReport] = []
        first = [True]
        try:
            model = run.model
            if run.evaluator.kind == "remote":
                remote = RemoteModel(
                    self,
                    list(run.evaluator.model_nodes),
                    config.model,
                    config.effective_case,
                    run.evaluator.timeout,
                    settings_hash=run.model_hash,
                    fingerprint=None if run.model is None else model_fingerprint(run.model),
                )
                model = remote
            assert model is not None  # a local run's model was built when it was accepted

            def on_generation(info: GenerationInfo) -> None:
                report = self._report(run, model, info)
                last[:] = [report]
                if info.generation % run.publish_every == 0:
                    if first[0]:
                        report.settings = run.settings_json
                        first[0] = False
                    self._publish_report(report, feedback)
                    last.clear()

            outcome = execute_run(
                config,
                model,
                seed=run.seed,
                run_id=run.run_id,
                on_generation=on_generation,
                cancel=run.cancel,
            )
        finally:
            if remote is not None:
                remote.close()
        if last:
            self._publish_report(last[0], feedback)
        if feedback is not None and self.context.ok():
            feedback.flush()
        return outcome

    def _wait_for_subscribers(self, run: AcceptedRun) -> None:
        """Hold a run until its topics have min_subscribers matched subscriptions (or timeout)."""
        wanted = run.min_subscribers
        deadline = time.monotonic() + run.subscriber_timeout
        results = self._result_pub.get_subscription_count
        while min(self._generation_subscribers(), results()) < wanted:
            if time.monotonic() > deadline:
                self.get_logger().warning(f"starting with fewer than {wanted} subscribers")
                break
            if run.cancel.wait(0.02):
                break
        self._batches.look()  # batch from the run's first report if a recorder is there now

    def _generation_subscribers(self) -> int:
        """Subscriptions to the reports: on ``~/generation`` and on ``~/generation_batch``."""
        return self._generation_pub.get_subscription_count() + self._batches.subscribers()

    def _publish(self, publisher: Any, msg: Any) -> None:
        """Publish unless the node is shutting down (a run cancelled by SIGINT ends quietly)."""
        self._guarded(lambda: publisher.publish(msg))

    def _guarded(self, send: Callable[[], object]) -> None:
        """Call ``send``; its failure counts only while the node is not shutting down."""
        try:
            send()
        except Exception:
            if self.context.ok():
                raise

    def _publish_report(self, report: GenerationReport, feedback: FeedbackThrottle | None) -> None:
        """Serialize a report once: the same bytes go to the archive, a batch and ~/generation."""
        data = serialize_message(report)
        self._archive.add(report, data)
        if self._batches.wanted():
            self._guarded(lambda: self._batches.keep(report, data))
        self._publish(self._generation_pub, data)
        if feedback is not None and self.context.ok():
            feedback(report)

    def _report(
        self, run: AcceptedRun, model: BalancingModel, info: GenerationInfo
    ) -> GenerationReport:
        msg = GenerationReport()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id = run.run_id
        msg.model = run.config.model
        msg.case_id = run.config.effective_case
        msg.algorithm = run.config.algorithm
        msg.seed = run.seed
        msg.settings_hash = run.settings_hash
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

    def _result_message(self, outcome: RunOutcome, run: AcceptedRun | None = None) -> RunResult:
        msg = RunResult(**outcome.summary())
        msg.header.stamp = self.get_clock().now().to_msg()
        if run is not None:
            msg.settings_hash = run.settings_hash
            msg.settings = run.settings_json
        return msg

    # Services and action ---------------------------------------------------------------------

    def _on_start(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            run = self._accept(self._config_from({}))
        except (ValueError, TypeError, ArithmeticError) as exc:
            response.success, response.message = False, f"invalid configuration: {exc}"
            return response
        refused = self._slot.reserve(run)
        if refused is not None:
            response.success, response.message = False, refused
            return response
        self._worker = threading.Thread(
            target=self._run, args=(run,), name=f"run-{run.run_id}", daemon=True
        )
        self._worker.start()
        response.success, response.message = True, run.run_id
        return response

    def _on_cancel(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        run = self._slot.cancel()
        if run is None:
            response.success, response.message = False, "no run is going"
        else:
            response.success, response.message = True, f"cancelling {run.run_id}"
        return response

    def _on_goal(self, _: Optimize.Goal) -> GoalResponse:
        """Accept every goal: one that cannot run is aborted with the reason in its result."""
        return GoalResponse.ACCEPT

    def _on_cancel_goal(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        """Cancel the goal's own run (a goal that has none yet is cancelled when it starts)."""
        self._slot.cancel(bytes(goal_handle.goal_id.uuid))
        return CancelResponse.ACCEPT

    def _execute_goal(self, goal_handle: ServerGoalHandle) -> Optimize.Result:
        goal = goal_handle.request
        try:
            run = self._accept(self._config_from_goal(goal), bytes(goal_handle.goal_id.uuid))
        except (ValueError, TypeError, ArithmeticError) as exc:
            return self._refuse_goal(goal_handle, f"invalid goal: {exc}")
        refused = self._slot.reserve(run)
        if refused is not None:
            return self._refuse_goal(goal_handle, refused)
        if goal_handle.is_cancel_requested:
            run.cancel.set()

        def send(report: GenerationReport) -> None:
            goal_handle.publish_feedback(Optimize.Feedback(report=report))

        period = float(self.get_parameter("feedback_period").value)
        result = self._run(run, FeedbackThrottle(send, period))
        if result.status == RunResult.STATUS_SUCCEEDED:
            goal_handle.succeed()
        elif result.status == RunResult.STATUS_CANCELLED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return Optimize.Result(result=result)

    def _refuse_goal(self, goal_handle: ServerGoalHandle, reason: str) -> Optimize.Result:
        """Abort a goal that cannot run: status failed, the reason in its message."""
        goal = goal_handle.request
        self.get_logger().warning(f"refused goal: {reason}")
        goal_handle.abort()
        return Optimize.Result(
            result=RunResult(
                model=goal.model,
                case_id=goal.case_id,
                algorithm=goal.algorithm,
                status=STATUS_FAILED,
                message=reason,
                best_fitness=float("nan"),
                best_violation=float("nan"),
            )
        )

    def close(self) -> None:
        """Cancel a running run and wait for it to publish its result."""
        self._slot.cancel()
        if self._worker is not None:
            self._worker.join(timeout=10.0)
        self._action.destroy()


def _default_case(model_name: str, node_case: int) -> int:
    """A goal's case when it gives none: a one-case model's case, else the node's case_id."""
    spec = REGISTRY.get(model_name)
    return spec.cases[0] if spec is not None and len(spec.cases) == 1 else node_case


def main(args: list[str] | None = None) -> int:
    return run_node(
        OptimizerNode, args, executor_factory=lambda: MultiThreadedExecutor(num_threads=4)
    )


if __name__ == "__main__":
    sys.exit(main())
