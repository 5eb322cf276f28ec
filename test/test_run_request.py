"""The run path's core without ROS: typed settings, goal requests, checks and their codes."""

from __future__ import annotations

import json

import pytest

from balancing_ros.nodes.accepted_run import RunSlot, accept
from balancing_ros.service.optimizer_settings import (
    ALL_PARAMETERS,
    GOAL_PARAMETERS,
    RUN_NAMES,
    OptimizerSettings,
)
from balancing_ros.service.refusals import ErrorCode, Refused
from balancing_ros.service.run_request import (
    RunRequest,
    check_update,
    outcome_code,
    refusal_fields,
    settings_for,
)
from balancing_ros.service.runs import STATUS_FAILED, STATUS_SUCCEEDED, RunOutcome
from balancing_ros.service.throttle import FeedbackThrottle

BASE = OptimizerSettings.from_values({})


def goal(**fields: object) -> RunRequest:
    values: dict[str, object] = {
        "model": "", "case_id": 0, "algorithm": "", "population_size": 6, "generations": 3,
        "max_evaluations": 0, "seed": 1, "weights": [], "wall_time_limit": 0.0,
        "criterion": "", "options": "", "parameters": "",
    }  # fmt: skip
    values.update(fields)
    return RunRequest.from_goal(**values)  # type: ignore[arg-type]


def test_the_defaults_are_the_tables_defaults() -> None:
    for name in ALL_PARAMETERS:
        assert name in GOAL_PARAMETERS or name in RUN_NAMES
    assert BASE.node.evaluator == "local" and BASE.node.model_nodes == ("/balancing_model",)
    assert BASE.run.model == "apr20" and BASE.run.generations == 100


def test_goal_parameters_hold_for_the_goal_only() -> None:
    request = goal(model="puma560", parameters=json.dumps({"puma560.step_deg": 30.0,
                                                           "publish_every": 4}))  # fmt: skip
    settings = settings_for(BASE, request)
    assert settings.models.of("puma560")["step_deg"] == 30.0
    assert settings.node.publish_every == 4 and settings.run.model == "puma560"
    assert settings.run.case_id == 0  # puma560's one case, not the node's case_id
    assert BASE.models.of("puma560")["step_deg"] != 30.0 and BASE.node.publish_every == 1
    run = accept(settings)
    assert run.publish_every == 4 and run.model is not None and run.config.population_size == 6


def test_goal_fields_left_empty_take_the_nodes_values() -> None:
    node = BASE.overridden({"algorithm": "jade", "case_id": 2, "criterion": "minmax"})
    settings = settings_for(node, goal())
    assert (settings.run.algorithm, settings.run.case_id, settings.run.criterion) == (
        "jade",
        2,
        "minmax",
    )
    assert settings.run.generations == 3 and settings.run.seed == 1


@pytest.mark.parametrize(
    "text",
    [
        "{not json",
        "[1, 2]",
        '{"no_such_parameter": 1}',
        '{"generations": 5}',
        '{"puma560.step_deg": "fine"}',
        '{"publish_every": 0}',
        '{"remote_timeout": 0.0}',
        '{"evaluator": "elsewhere"}',
        '{"model_nodes": "one"}',
    ],
)
def test_bad_goal_parameters_are_refused_as_invalid(text: str) -> None:
    with pytest.raises(Refused) as refused:
        settings_for(BASE, goal(parameters=text))
    assert refused.value.code == ErrorCode.INVALID_REQUEST and refused.value.message


@pytest.mark.parametrize(
    ("values", "code"),
    [
        ({"algorithm": "no_such_method"}, ErrorCode.INVALID_REQUEST),
        ({"generations": 0, "max_evaluations": 0}, ErrorCode.INVALID_REQUEST),
        ({"population_size": 2_000_000}, ErrorCode.INVALID_REQUEST),
        ({"model": "urdf"}, ErrorCode.MODEL_UNAVAILABLE),
        ({"case_id": 9}, ErrorCode.INVALID_REQUEST),
    ],
)
def test_a_run_that_cannot_run_is_refused_with_its_code(values: dict, code: ErrorCode) -> None:
    with pytest.raises(Refused) as refused:
        accept(BASE.overridden(values))
    assert refused.value.code == code, refused.value.message


def test_a_run_above_the_memory_estimate_is_too_large() -> None:
    huge = {"model": "puma560", "puma560.step_deg": 0.5, "population_size": 1_000_000}
    with pytest.raises(Refused) as refused:
        accept(BASE.overridden(huge))
    assert refused.value.code == ErrorCode.TOO_LARGE, refused.value.message


def test_the_slot_refuses_a_second_run_busy_naming_the_first() -> None:
    slot, first, second = RunSlot(), accept(BASE), accept(BASE)
    slot.reserve(first)
    with pytest.raises(Refused) as refused:
        slot.reserve(second)
    assert refused.value.code == ErrorCode.BUSY
    assert refused.value.active_run_id == first.run_id and first.run_id in str(refused.value)
    slot.release(first)
    slot.reserve(second)
    fields = refusal_fields(refused.value, {"model": "apr20"})
    assert fields["error_code"] == ErrorCode.BUSY and fields["active_run_id"] == first.run_id
    assert fields["status"] == STATUS_FAILED and fields["model"] == "apr20"


def test_an_outcome_has_a_code_only_when_it_failed() -> None:
    def outcome(status: str) -> RunOutcome:
        return RunOutcome("r", BASE.run, 1, status, "", None, 0.0)

    assert outcome_code(outcome(STATUS_FAILED)) == ErrorCode.RUN_FAILED
    assert outcome_code(outcome(STATUS_SUCCEEDED)) == ErrorCode.NONE


def test_an_update_of_the_reporting_builds_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    import balancing_ros.service.run_request as core

    built: list[str] = []
    real = core.build_model
    monkeypatch.setattr(core, "build_model", lambda *a, **k: built.append(a[1]) or real(*a, **k))
    monkeypatch.setattr(core, "check_settings", lambda s: built.append("all"))
    assert check_update(BASE, {"publish_every": 5}).node.publish_every == 5
    assert built == []
    check_update(BASE, {"puma560.step_deg": 30.0})  # another model than the run's
    assert built == ["all"]
    built.clear()
    check_update(BASE, {"generations": 50})
    assert built == ["apr20"]
    with pytest.raises(Refused):
        check_update(BASE, {"evaluator": "nowhere"})


def test_feedback_is_throttled_and_the_last_report_flushed() -> None:
    now = [0.0]
    sent: list[int] = []
    throttle = FeedbackThrottle(sent.append, 1.0, clock=lambda: now[0])
    for i in range(5):
        now[0] = i * 0.4
        throttle(i)
    throttle.flush()
    assert sent == [0, 3, 4]


def test_the_model_service_replies_carry_codes() -> None:
    import numpy as np

    from balancing_ros.service.model_service import ModelService, ModelSettings

    service = ModelService(ModelSettings(max_designs=2))
    assert service.evaluate("apr20", 1, 12, np.ones(12)).error_code == ErrorCode.NONE
    assert service.evaluate("apr20", 1, 12, np.ones(36)).error_code == ErrorCode.TOO_LARGE
    assert service.evaluate("apr20", 1, 12, np.ones(13)).error_code == ErrorCode.INVALID_REQUEST
    assert service.evaluate("scara", 1, 12, np.ones(12)).error_code == ErrorCode.INVALID_REQUEST
    assert service.evaluate("apr20", 9, 12, np.ones(12)).error_code == ErrorCode.INVALID_REQUEST
    assert service.describe("urdf", 0).error_code == ErrorCode.MODEL_UNAVAILABLE
    assert service.describe("apr20", 2).error_code == ErrorCode.NONE


@pytest.mark.parametrize(
    ("values", "code"),
    [
        ({"puma560.params.l1": 1e300}, ErrorCode.INVALID_REQUEST),
        ({"generations": 0, "max_evaluations": 0}, ErrorCode.INVALID_REQUEST),
        ({"model": "urdf"}, ErrorCode.MODEL_UNAVAILABLE),
        ({"model_nodes": [], "evaluator": "remote"}, ErrorCode.INVALID_REQUEST),
    ],
)
def test_start_up_settings_are_checked_whole(values: dict, code: ErrorCode) -> None:
    from balancing_ros.service.run_request import initial_settings

    with pytest.raises(Refused) as refused:
        initial_settings(values)
    assert refused.value.code == code, refused.value.message
    assert initial_settings({"publish_every": 3}).node.publish_every == 3
