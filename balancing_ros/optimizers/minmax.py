"""Min-max machinery of the second seed (Coello Coello et al., eqs. 11-14).

All functions take objectives of shape (n, k) (or (k,)), weights (k,) and the ideal vector f0
(k,), and return one value per design, shape (n,) (or a float for a single design).

Two criteria are offered, and they are not the same thing:

- ``"weighted_sum"``: z of eq. (13) *as printed*. The printed t5..t8 repeat t1..t4, so
  z_i = max(t_i, t_{i+4}) = |f0_i - f_i| / f0_i and z = sum_i w_i |f0_i - f_i| / f0_i is a weighted
  sum of relative deviations, not a max. This is what the paper's GA minimised (its fitness is
  1/z), and eq. (14)'s L_p reduces to the same sum, so this criterion reproduces Table 1.
- ``"minmax"``: the true weighted min-max of eq. (12), max_i w_i |f0_i - f_i| / f0_i. It leads to
  very different designs.

An ideal value of 0 (an objective that can vanish: the ``urdf`` model's added mass is 0 without
counterweights) has no relative deviation; its term is then the absolute deviation |f_i| in the
objective's own units (``relative_deviations``), so every criterion stays finite and a front of
torque against added mass can be searched from the model's own ideal vector.

L_p of eq. (14) takes rho_i = f0_i or f_i(x), "whichever gives the maximum", i.e.
rho_i = min(f0_i, f_i); for f_i >= f0_i it is sum_i w_i (f_i - f0_i) / f0_i, the weighted sum
above. Table 1's compromise rows confirm this, except Koski's (.25, .25, .25, .25) row: its
printed 0.3809 recomputes to 0.3909 (a typo). For the eight single-objective rows Table 1 prints
instead the absolute difference f_i - f0_i of the optimised objective (e.g. 112.75 - 92.03 =
20.72), see ``single_objective_deviation``.

The ideal vector (eq. 11) is each objective minimised alone: ``optimizers.ideal_vector``
computes it on a model; the one printed in Table 1 is the registry's published ideal "table1"
(also ``TABLE1_IDEAL`` here). Pure maths: this module imports no model and no optimiser.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CRITERIA = ("weighted_sum", "minmax")

_WEIGHT_SUM_TOL = 1e-6


def check_weights(weights: object, n_objectives: int) -> np.ndarray:
    """Weights as a float array (k,), each >= 0 and summing to 1, or raise ValueError."""
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"weights must be {n_objectives} numbers, got {weights!r}") from None
    if w.shape != (n_objectives,):
        raise ValueError(f"weights must be {n_objectives} numbers, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be finite and >= 0, got {w.tolist()}")
    if abs(w.sum() - 1.0) > _WEIGHT_SUM_TOL:
        raise ValueError(f"weights must sum to 1, got {w.tolist()} (sum {w.sum():.9g})")
    return w


def check_ideal(ideal: object, n_objectives: int) -> np.ndarray:
    """Ideal vector as a float array (k,) of finite positive values, or raise ValueError."""
    try:
        f0 = np.asarray(ideal, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"ideal must be {n_objectives} numbers, got {ideal!r}") from None
    if f0.shape != (n_objectives,):
        raise ValueError(f"ideal must be {n_objectives} numbers, got shape {f0.shape}")
    if not np.all(np.isfinite(f0)) or np.any(f0 <= 0):
        raise ValueError(f"ideal values must be finite and > 0, got {f0.tolist()}")
    return f0


def relative_deviations(objectives: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    """|f0_i - f_i| / f0_i, same shape as objectives; for an ideal value f0_i = 0 (an objective
    whose own minimum is 0, such as added mass) the absolute deviation |f_i| in its units."""
    f = np.asarray(objectives, dtype=np.float64)
    f0 = np.asarray(ideal, dtype=np.float64)
    return np.abs(f0 - f) / np.where(f0 == 0.0, 1.0, f0)


def weighted_minmax(objectives: np.ndarray, weights: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    """True weighted min-max criterion of eq. (12): max_i w_i |f0_i - f_i| / f0_i."""
    return (np.asarray(weights) * relative_deviations(objectives, ideal)).max(axis=-1)


def ga_criterion(objectives: np.ndarray, weights: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    """z of eq. (13) as printed (the GA maximises 1/z): sum_i w_i max(t_i, t_{i+4}).

    t_{i+4} is printed equal to t_i = |f0_i - f_i| / f0_i, so z is the weighted sum of relative
    deviations.
    """
    return (np.asarray(weights) * relative_deviations(objectives, ideal)).sum(axis=-1)


def lp_deviation(objectives: np.ndarray, weights: np.ndarray, ideal: np.ndarray) -> np.ndarray:
    """L_p(f) of eq. (14): sum_i w_i |f0_i - f_i| / rho_i with rho_i = min(f0_i, f_i)."""
    f = np.asarray(objectives, dtype=np.float64)
    f0 = np.asarray(ideal, dtype=np.float64)
    rho = np.minimum(f0, f)
    return (np.asarray(weights) * np.abs(f0 - f) / rho).sum(axis=-1)


def single_objective_deviation(
    objectives: np.ndarray, weights: np.ndarray, ideal: np.ndarray
) -> np.ndarray:
    """Table 1's deviation for a one-hot weight vector: f_i - f0_i of the objective with w_i = 1.

    In objective units (N m or N); negative when the design beats the ideal value.
    """
    i = int(np.argmax(weights))
    return np.asarray(objectives, dtype=np.float64)[..., i] - float(np.asarray(ideal)[i])


def criterion_values(
    objectives: np.ndarray, weights: np.ndarray, ideal: np.ndarray, criterion: str
) -> np.ndarray:
    """The named criterion ("weighted_sum" = eq. 13 as printed, "minmax" = eq. 12), (n,)."""
    if criterion == "weighted_sum":
        return ga_criterion(objectives, weights, ideal)
    if criterion == "minmax":
        return weighted_minmax(objectives, weights, ideal)
    raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(CRITERIA)}")


def __getattr__(name: str) -> Any:
    """``TABLE1_IDEAL``: Table 1's ideal f0 = (92.03, 29.59, 374.80, 195.19), N m, N m, N, N."""
    if name == "TABLE1_IDEAL":
        from balancing_ros.models.registry import published_ideal

        return published_ideal("table1")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
