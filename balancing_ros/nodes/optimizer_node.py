"""Optimiser node: runs optimisations on request and publishes their progress and results.

Doors: ``~/start`` (std_srvs/Trigger: a run of the node's parameters; the reply's message is
the run id or why not) and the action ``~/optimize`` (a goal's fields and ``parameters`` for
that goal only); ``~/cancel``. Both go through ``_serve``: checked once
(``service.run_request``), one run slot, a RunResult with its ``error_code``. Outputs:
``run_topics`` and ``design_topics``. A run executes on a worker thread while a
multi-threaded executor keeps the services responsive. Updates are checked on set and applied
(typed ``OptimizerSettings``) after.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Mapping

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

from balancing_ros.models import BalancingModel
from balancing_ros.nodes.accepted_run import AcceptedRun, RunSlot, accept
from balancing_ros.nodes.conversions import ReportMaker
from balancing_ros.nodes.design_topics import DesignTopics
from balancing_ros.nodes.parameters import (
    declare_model_parameters,
    declare_settings,
    parameter_values,
    pending_values,
)
from balancing_ros.nodes.remote_model import RemoteModel
from balancing_ros.nodes.run_topics import RunTopics
from balancing_ros.nodes.runner import StartupError, run_node
from balancing_ros.optimizers import GenerationInfo
from balancing_ros.service.model_service import model_fingerprint
from balancing_ros.service.optimizer_settings import NODE_SETTINGS
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.run_request import (
    RunRequest,
    as_refused,
    check_update,
    initial_settings,
    refusal_fields,
    settings_for,
    trigger_message,
)
from balancing_ros.service.runs import RUN_PARAMETERS, STATUS_FAILED, RunOutcome, execute_run
from balancing_ros.service.throttle import FeedbackThrottle, ReportPicker

NODE_NAME = "balancing_optimizer"

Accepted = Callable[[AcceptedRun | Refused], None]
"""Told the answer to a request when it is known: the accepted run, or the refusal."""


class OptimizerNode(Node):
    """Runs one optimisation at a time and publishes per-generation reports and results."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        declare_settings(self, RUN_PARAMETERS)
        declare_settings(self, NODE_SETTINGS)
        declare_model_parameters(self)
        try:
            self._settings = initial_settings(parameter_values(self))
        except (Refused, ValueError, TypeError, ArithmeticError) as exc:
            raise StartupError(f"invalid optimiser parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self._slot = RunSlot()
        self._worker: threading.Thread | None = None
        services = MutuallyExclusiveCallbackGroup()
        self._topics = RunTopics(self)
        self._designs = DesignTopics(self)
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

    # Parameters ------------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Check an update against the current settings (building only what it touches)."""
        if any(p.type_ == ParameterType.PARAMETER_NOT_SET for p in params):
            return SetParametersResult(successful=False, reason="parameters cannot be unset")
        try:
            check_update(self._settings, pending_values(params))
        except (Refused, ValueError, TypeError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # an update is refused, never the node's end
            return SetParametersResult(
                successful=False, reason=f"cannot apply the update: {type(exc).__name__}: {exc}"
            )
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply a checked update: the typed settings the next run starts from."""
        self._settings = self._settings.overridden(pending_values(params))

    # The run path ----------------------------------------------------------------------------

    def _serve(
        self,
        request: Callable[[], RunRequest],
        accepted: Accepted,
        send: Callable[[GenerationReport], None] | None = None,
        label: Mapping[str, object] | None = None,
    ) -> RunResult:
        """The one path of a run from either door: check it once, take the slot, run it.

        request: makes the request (and may refuse it); accepted: hears the answer as soon as
        it is known; send: gets the run's reports as feedback (at most one per
        feedback_period seconds); label: the model, case_id and algorithm a refusal names.
        Returns the run's RunResult (also published on ~/result), or a refusal's (status
        failed, error_code set; not published).
        """
        try:
            asked = request()
            run = accept(settings_for(self._settings, asked), asked.goal_id)
            self._slot.reserve(run)
        except Exception as exc:  # a request is refused, never the node's end
            refused = as_refused(exc)
            accepted(refused)
            self.get_logger().warning(f"refused a run: {refused}")
            return RunResult(**refusal_fields(refused, label or {}))
        accepted(run)
        feedback = None if send is None else FeedbackThrottle(send, run.feedback_period)
        return self._run(run, feedback)

    def _run(
        self, run: AcceptedRun, feedback: FeedbackThrottle[GenerationReport] | None
    ) -> RunResult:
        """Execute a reserved run, publishing reports; publish and return its RunResult.

        Whatever happens in the run, it ends with a result and frees the slot.
        """
        try:
            outcome = self._execute(run, feedback)
        except Refused as refused:  # e.g. a model node with another model: its code
            outcome = self._failed(run, refused.message, refused.code)
        except Exception as exc:  # any failure ends the run, not the node
            outcome = self._failed(run, f"{type(exc).__name__}: {exc}")
        finally:
            self._slot.release(run)
        try:
            result = self._result_message(outcome, run)
        except Exception as exc:  # a result goes out whatever the outcome holds
            result = self._result_message(self._failed(run, f"cannot report: {exc}"), run)
        self._topics.result(result)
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

    def _evaluator(self, run: AcceptedRun) -> tuple[BalancingModel, RemoteModel | None]:
        """The run's model: its built one, or the model nodes'; Refused when none answers."""
        if run.evaluator.kind != "remote":
            assert run.model is not None  # a local run's model was built when it was accepted
            return run.model, None
        try:
            remote = RemoteModel(
                self,
                list(run.evaluator.model_nodes),
                run.config.model,
                run.config.effective_case,
                run.evaluator.timeout,
                settings_hash=run.model_hash,
                fingerprint=None if run.model is None else model_fingerprint(run.model),
            )
        except Refused:  # a model node with another model: its code (MODEL_MISMATCH, ...)
            raise
        except Exception as exc:  # the model nodes cannot serve the run
            raise Refused(ErrorCode.MODEL_UNAVAILABLE, f"{type(exc).__name__}: {exc}") from None
        return remote, remote

    def _execute(
        self, run: AcceptedRun, feedback: FeedbackThrottle[GenerationReport] | None
    ) -> RunOutcome:
        self._topics.wait_for_subscribers(run.min_subscribers, run.subscriber_timeout, run.cancel)
        model, remote = self._evaluator(run)
        self._designs.start(run.model, run.feedback_period, run.density)

        def send(report: GenerationReport, first: bool) -> None:
            if first:
                report.settings = run.settings_json
            self._topics.report(report)
            self._designs.best(report.best_parameters)
            if feedback is not None and self.context.ok():
                feedback(report)

        def on_generation(info: GenerationInfo) -> None:
            picker(info.generation, make_report(info, self.get_clock().now().to_msg()))

        make_report = ReportMaker(run, model)

        picker = ReportPicker(run.publish_every, send)
        try:
            outcome = execute_run(
                run.config,
                model,
                seed=run.seed,
                run_id=run.run_id,
                on_generation=on_generation,
                cancel=run.cancel,
                bound=run.bound,
            )
        finally:
            if remote is not None:
                remote.close()
        picker.finish()
        self._designs.finish()
        if feedback is not None and self.context.ok():
            feedback.flush()
        return outcome

    def _result_message(self, outcome: RunOutcome, run: AcceptedRun) -> RunResult:
        msg = RunResult(**outcome.summary())
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.settings_hash = run.settings_hash
        msg.settings = run.settings_json
        return msg

    # The doors -------------------------------------------------------------------------------

    def _on_start(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Run with the node's parameters: the reply is the run id, or why not."""
        answers: list[AcceptedRun | Refused] = []
        answered = threading.Event()

        def accepted(answer: AcceptedRun | Refused) -> None:
            answers.append(answer)
            if isinstance(answer, AcceptedRun):
                threading.current_thread().name = f"run-{answer.run_id}"
                self._worker = threading.current_thread()
            answered.set()

        threading.Thread(target=self._serve, args=(RunRequest, accepted), daemon=True).start()
        answered.wait()
        answer = answers[0]
        if isinstance(answer, Refused):
            response.success, response.message = False, trigger_message(answer)
        else:
            response.success, response.message = True, answer.run_id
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
        """Run a goal's configuration; its result's status and error_code say how it ended."""
        goal = goal_handle.request

        def accepted(answer: AcceptedRun | Refused) -> None:
            if isinstance(answer, AcceptedRun) and goal_handle.is_cancel_requested:
                answer.cancel.set()

        def send(report: GenerationReport) -> None:
            goal_handle.publish_feedback(Optimize.Feedback(report=report))

        label = {"model": goal.model, "case_id": goal.case_id, "algorithm": goal.algorithm}
        goal_id = bytes(goal_handle.goal_id.uuid)
        result = self._serve(lambda: goal_request(goal, goal_id), accepted, send, label)
        if result.status == RunResult.STATUS_SUCCEEDED:
            goal_handle.succeed()
        elif result.status == RunResult.STATUS_CANCELLED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return Optimize.Result(result=result)

    def close(self) -> None:
        """Cancel a running run and wait for it to publish its result."""
        self._slot.cancel()
        if self._worker is not None:
            self._worker.join(timeout=10.0)
        self._action.destroy()


def goal_request(goal: Optimize.Goal, goal_id: bytes) -> RunRequest:
    """The RunRequest of an Optimize goal; raises Refused for malformed options or parameters."""
    fields = {name: getattr(goal, name) for name in RunRequest.GOAL_FIELDS}
    return RunRequest.from_goal(**fields, goal_id=goal_id)


def main(args: list[str] | None = None) -> int:
    return run_node(
        OptimizerNode, args, executor_factory=lambda: MultiThreadedExecutor(num_threads=4)
    )


if __name__ == "__main__":
    sys.exit(main())
