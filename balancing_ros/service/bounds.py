"""A run's distance to the limit: a proven lower bound of its fitness and the relative gap."""

from __future__ import annotations

import math
from dataclasses import dataclass

#: What can prove a lower bound (RunResult.lower_bound_source).
SOURCES = ("lp", "relaxation", "zero")


@dataclass(frozen=True)
class LowerBound:
    """value: a proven lower bound of the scalar fitness over the design space (its units);
    source: one of SOURCES."""

    value: float
    source: str

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"lower bound source {self.source!r} is not one of {SOURCES}")
        if math.isnan(self.value):
            raise ValueError("a lower bound is a number, not NaN")


def relative_gap(best: float, bound: float) -> float:
    """(best - bound) / max(|best|, 1e-12); NaN when either is not finite."""
    if not (math.isfinite(best) and math.isfinite(bound)):
        return math.nan
    return (best - bound) / max(abs(best), 1e-12)


def bound_fields(bound: LowerBound | None, best: float) -> dict[str, object]:
    """The lower_bound, gap and lower_bound_source fields of a RunResult or GenerationReport."""
    if bound is None:
        return {"lower_bound": math.nan, "gap": math.nan, "lower_bound_source": ""}
    return {
        "lower_bound": float(bound.value),
        "gap": relative_gap(best, bound.value),
        "lower_bound_source": bound.source,
    }
