"""The one toy model the tests share: quadratic objectives on a box, with counts and records.

``ToyModel`` evaluates f_i(x) = offset_i + |x - centre_i|^2 (k objectives, m variables), with
the bounds violation and optionally the constraint x1 + x2 >= 1 (and a violation of 1 added
everywhere with ``always_infeasible``). It counts every design it evaluates (``count``) and keeps
each evaluated batch (``batches``). The named toys below are the settings the tests use.
"""

from __future__ import annotations

import numpy as np

from balancing_ros.models.base import BalancingModel, Evaluation


class ToyModel(BalancingModel):
    """f_i = offset_i + |x - centre_i|^2 on [lower, upper]; centres (k, m), offsets (k,)."""

    load_names = ()

    def __init__(
        self,
        name: str,
        lower: list[float],
        upper: list[float],
        centres: list[list[float]],
        offsets: list[float],
        *,
        constrained: bool = False,
        always_infeasible: bool = False,
    ) -> None:
        self.name = name
        self.lower_bounds = np.array(lower, dtype=np.float64)
        self.upper_bounds = np.array(upper, dtype=np.float64)
        self.variable_names = tuple(f"x{i + 1}" for i in range(len(lower)))
        self.units = ("-",) * len(lower)
        self.objective_names = (
            ("f",) if len(offsets) == 1 else tuple(f"f{i + 1}" for i in range(len(offsets)))
        )
        self.centres = np.array(centres, dtype=np.float64)
        self.offsets = np.array(offsets, dtype=np.float64)
        self.constrained = constrained
        self.always_infeasible = always_infeasible
        self.count = 0
        self.batches: list[np.ndarray] = []

    @property
    def n_points(self) -> int:
        return 0

    def fixed_parameters(self) -> dict[str, float]:
        return {}

    def fingerprint(self) -> dict[str, object]:
        return {
            "bounds": [self.lower_bounds.tolist(), self.upper_bounds.tolist()],
            "centres": self.centres.tolist(),
            "offsets": self.offsets.tolist(),
            "constrained": self.constrained,
            "always_infeasible": self.always_infeasible,
        }

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        self.count += len(designs)
        self.batches.append(designs.copy())
        f = ((designs[:, None, :] - self.centres[None]) ** 2).sum(axis=2) + self.offsets
        violation = self.bounds_violation(designs) + float(self.always_infeasible)
        if self.constrained:
            violation += np.maximum(1.0 - designs[:, 0] - designs[:, 1], 0.0)
        return Evaluation(f, violation)


def constrained_sphere(always_infeasible: bool = False) -> ToyModel:
    """f = |x|^2 on [-2, 2]^3 subject to x1 + x2 >= 1: optimum f = 0.5 at (0.5, 0.5, 0)."""
    return ToyModel(
        "constrained_sphere",
        [-2.0] * 3,
        [2.0] * 3,
        [[0.0] * 3],
        [0.0],
        constrained=True,
        always_infeasible=always_infeasible,
    )


def two_objectives() -> ToyModel:
    """f1 = 1 + x1^2 + x2^2, f2 = 1 + (x1 - 2)^2 + x2^2 on [-1, 3] x [-1, 1]; the Pareto front
    is x2 = 0, 0 <= x1 <= 2."""
    return ToyModel("two_objectives", [-1.0, -1.0], [3.0, 1.0], [[0, 0], [2, 0]], [1.0, 1.0])


def two_parabolas() -> ToyModel:
    """f1 = (x - 1)^2 + 1, f2 = (x + 1)^2 + 2 on [-3, 3]: ideal vector (1, 2)."""
    return ToyModel("parabolas", [-3.0], [3.0], [[1.0], [-1.0]], [1.0, 2.0])


def appendix_sphere() -> ToyModel:
    """The first seed's Appendix: f = x1^2 + x2^2 on [-100, 100]^2."""
    return ToyModel("sphere", [-100.0, -100.0], [100.0, 100.0], [[0.0, 0.0]], [0.0])
