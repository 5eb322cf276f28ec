"""A model wrapper that lets a run be stopped in the middle of a generation (no ROS).

``InterruptibleModel`` evaluates a population in chunks of about
``memory.CHUNK_POINT_EVALUATIONS`` designs x points (at least ``MIN_CHUNK`` designs, and of
nearly equal sizes: numpy's results for a design can differ in the last bit between a batch of
one or two designs and a larger one, never between the larger ones) and, before each chunk,
checks a cancel event and a wall-time deadline; either raises ``RunInterrupted``, which ends
``minimize`` within one chunk. It counts the designs it evaluated, so an interrupted run still
reports its exact number of evaluations.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from balancing_ros.models.base import BalancingModel, Evaluation
from balancing_ros.optimizers.memory import CHUNK_POINT_EVALUATIONS, MIN_CHUNK


class RunInterrupted(Exception):
    """A run was stopped between two evaluation chunks; ``reason`` is "cancelled" or "time"."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class InterruptibleModel(BalancingModel):
    """Evaluates through ``model`` in chunks, stopping on ``cancel`` or after ``deadline``.

    deadline: a ``time.monotonic()`` value, or None for no wall-time limit.
    """

    def __init__(
        self,
        model: BalancingModel,
        cancel: threading.Event,
        deadline: float | None = None,
        chunk_point_evaluations: int = CHUNK_POINT_EVALUATIONS,
    ) -> None:
        self.inner = model
        self.cancel = cancel
        self.deadline = deadline
        self.evaluations = 0
        self.name = model.name
        self.variable_names = model.variable_names
        self.units = model.units
        self.objective_names = model.objective_names
        self.load_names = model.load_names
        self.lower_bounds = model.lower_bounds
        self.upper_bounds = model.upper_bounds
        self._chunk = max(MIN_CHUNK, chunk_point_evaluations // max(1, model.n_points))

    @property
    def n_points(self) -> int:
        return self.inner.n_points

    def fixed_parameters(self) -> dict[str, float]:
        return self.inner.fixed_parameters()

    def fingerprint(self) -> dict[str, object]:
        return self.inner.fingerprint()

    def check(self) -> None:
        """Raise RunInterrupted when the run was cancelled or its time is up."""
        if self.cancel.is_set():
            raise RunInterrupted("cancelled")
        if self.deadline is not None and time.monotonic() >= self.deadline:
            raise RunInterrupted("time")

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        parts = []
        count = -(-len(designs) // self._chunk)
        for chunk in np.array_split(designs, count):
            self.check()
            part = self.inner.evaluate_validated(chunk, return_loads)
            self.evaluations += len(chunk)
            parts.append(part)
        if len(parts) == 1:
            return parts[0]
        loads = np.concatenate([p.loads for p in parts]) if return_loads else None
        return Evaluation(
            np.concatenate([p.objectives for p in parts]),
            np.concatenate([p.violations for p in parts]),
            loads,
        )
