"""The registry of optimisers: method name -> ``MethodSpec``. Register new methods here."""

from __future__ import annotations

from balancing_ros.optimizers import (
    de,
    exact,
    hybrid,
    minmax_ga,
    nsga2,
    pareto,
    pymoo_ga,
    scipy_local,
    tlbo,
)
from balancing_ros.optimizers.settings import MethodSpec

REGISTRY: dict[str, MethodSpec] = {
    "tlbo": tlbo.SPEC,
    "nm": scipy_local.NELDER_MEAD,
    "cg": scipy_local.CONJUGATE_GRADIENT,
    "ga": pymoo_ga.SPEC,
    "nsga2": nsga2.SPEC,
    "de": de.SPEC,
    "minmax_ga": minmax_ga.SPEC,
    "hybrid": hybrid.SPEC,
    "pareto": pareto.SPEC,
    "exact": exact.SPEC,
}
