"""The proven lower bound of a run's fitness, computed once when the run is accepted (no ROS).

- static counterweight problems with torque objectives: the linear programme's optimum
  (``optimizers.counterweight_lp``, source "lp"): the global optimum itself;
- other counterweight problems (a speed profile, force objectives): the convex relaxation
  (``optimizers.relaxation``, source "relaxation");
- models that declare non-negative objectives (``BalancingModel.objectives_nonnegative``) and
  no counterweight basis: 0 (source "zero").

Both programmes take the run's fitness as ``minimize`` builds it (weights, criterion, the
ideal it resolves, or one objective) with |f_i - f0_i| relaxed to (f_i - f0_i)^+, so the
bound holds for every ideal. Bounds are cached by the model's settings hash, the fitness and
the mass cap (``BOUND_CACHE_SIZE`` of them); their cost is bounded by the basis' size limit
and the programmes' round limits (a bound of fewer points is weaker, never wrong). A model with
springs, or one whose programme fails, has no bound (None).
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict

import numpy as np

from balancing_ros.models import BalancingModel
from balancing_ros.models.counterweight_basis import CounterweightBasis, basis_of, has_springs
from balancing_ros.optimizers import counterweight_lp, relaxation, validate_options
from balancing_ros.optimizers.api import resolve_ideal
from balancing_ros.optimizers.counterweight_lp import Fitness
from balancing_ros.service.bounds import LowerBound
from balancing_ros.service.model_identity import model_hash
from balancing_ros.service.runs import OBJECTIVE_OPTION, RunConfig

BOUND_CACHE_SIZE = 64
BASIS_VALUES = 4_000_000
"""Largest basis (floats) a bound is computed from; a larger grid is thinned (weaker bound)."""
MASS_CAP_OPTION = "max_added_mass"

_cache: OrderedDict[tuple[object, ...], LowerBound | None] = OrderedDict()
_bases: weakref.WeakKeyDictionary[BalancingModel, CounterweightBasis | None] = (
    weakref.WeakKeyDictionary()
)
_lock = threading.Lock()


def run_fitness(model: BalancingModel, config: RunConfig) -> Fitness:
    """The run's fitness as ``minimize`` builds it (the "model" ideal resolved as the run's
    method resolves it)."""
    objective = config.options.get(OBJECTIVE_OPTION)
    if objective is not None:
        return Fitness(objective=int(objective))  # type: ignore[call-overload]
    if model.n_objectives == 1:
        return Fitness(objective=0)
    settings = validate_options(model, config.algorithm, **config.minimize_kwargs(model))
    s = settings.scalarisation
    ideal, _ = resolve_ideal(model, s["ideal"], config.algorithm)
    return Fitness(criterion=s["criterion"], weights=s["weights"], ideal=ideal)


def run_bound(model: BalancingModel, config: RunConfig) -> LowerBound | None:
    """A proven lower bound of the run's fitness over its design space, or None."""
    try:
        fitness = run_fitness(model, config)
    except Exception:  # a run that cannot resolve its fitness has no bound
        return None
    cap = config.options.get(MASS_CAP_OPTION)
    key = (
        model_hash(model),
        fitness.objective,
        fitness.criterion,
        None if fitness.weights is None else tuple(np.asarray(fitness.weights).tolist()),
        None if fitness.ideal is None else tuple(np.asarray(fitness.ideal).tolist()),
        cap,
    )
    with _lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    bound = _compute(model, fitness, None if cap is None else float(cap))  # type: ignore[arg-type]
    with _lock:
        _cache[key] = bound
        while len(_cache) > BOUND_CACHE_SIZE:
            _cache.popitem(last=False)
    return bound


def _basis(model: BalancingModel) -> CounterweightBasis | None:
    """The model's basis, built once per model object."""
    with _lock:
        if model in _bases:
            return _bases[model]
    basis = basis_of(model, BASIS_VALUES)
    with _lock:
        _bases[model] = basis
    return basis


def _compute(model: BalancingModel, fitness: Fitness, cap: float | None) -> LowerBound | None:
    if has_springs(model):
        return None
    try:
        basis = _basis(model)
    except ValueError:
        return None
    if basis is None:
        return LowerBound(0.0, "zero") if model.objectives_nonnegative else None
    try:
        if basis.static and all(len(g) == 1 for g in basis.groups):
            solution = counterweight_lp.solve(basis, fitness, cap)
            return LowerBound(min(solution.value, solution.dual_bound), "lp")
        return LowerBound(relaxation.solve(basis, fitness, cap).bound, "relaxation")
    except Exception:  # a programme that fails proves nothing: no bound
        return None
