"""The interfaces' ERROR_* constants and the core's ErrorCode are one vocabulary."""

from __future__ import annotations

import pytest
from balancing_interfaces.msg import RunResult
from balancing_interfaces.srv import DescribeModel, EvaluateDesigns

from balancing_ros.service.refusals import ErrorCode, Refused


@pytest.mark.parametrize("holder", [RunResult, EvaluateDesigns.Response, DescribeModel.Response])
def test_every_constant_of_an_interface_is_the_core_code_of_that_name(holder: type) -> None:
    constants = {n[6:]: getattr(holder, n) for n in dir(holder) if n.startswith("ERROR_")}
    assert constants, f"{holder.__name__} declares no ERROR_* constants"
    for name, value in constants.items():
        assert ErrorCode[name] == value


def test_the_run_result_names_every_code() -> None:
    assert {n[6:] for n in dir(RunResult) if n.startswith("ERROR_")} == {c.name for c in ErrorCode}


def test_a_refusal_keeps_its_code_and_message() -> None:
    refusal = Refused(ErrorCode.BUSY, "a run is going", active_run_id="r1")
    assert (refusal.code, str(refusal), refusal.active_run_id) == (
        ErrorCode.BUSY,
        "a run is going",
        "r1",
    )
