"""Why a request or a run was refused or failed, as a code (no ROS).

The codes are the ``ERROR_*`` constants of ``RunResult.msg``, ``EvaluateDesigns.srv`` and
``DescribeModel.srv`` (a test checks that they agree). Clients decide on the code, never on
the message, which is for people.
"""

from __future__ import annotations

from enum import IntEnum


class ErrorCode(IntEnum):
    """What went wrong; 0 when nothing did."""

    NONE = 0
    INVALID_REQUEST = 1
    """The request or run configuration is malformed or outside the accepted ranges."""
    BUSY = 2
    """The node is running another run (RunResult.active_run_id names it)."""
    TOO_LARGE = 3
    """Above a size limit: the memory estimate, a batch, a grid, a campaign."""
    MODEL_UNAVAILABLE = 4
    """The model cannot be built yet (not configured, waiting for its input) or no model
    node answers."""
    MODEL_MISMATCH = 5
    """A model node evaluates another model than the run's settings name (its fingerprint
    differs)."""
    RUN_FAILED = 6
    """The run was accepted and then failed (an evaluation error, memory, a lost model node)."""


class Refused(Exception):
    """A refusal with its code; ``str()`` is the message for people.

    active_run_id: with BUSY, the run that holds the node.
    """

    def __init__(self, code: ErrorCode, message: str, active_run_id: str = "") -> None:
        super().__init__(message)
        self.code = ErrorCode(code)
        self.message = message
        self.active_run_id = active_run_id
