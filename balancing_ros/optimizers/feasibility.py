"""Deb's feasibility rules (Deb 2000): the one comparison every optimiser here uses.

A design is feasible when its total constraint violation is 0. Between two designs:
a feasible one beats an infeasible one; two feasible ones compare by fitness (lower wins); two
infeasible ones compare by violation (lower wins).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def deb_better(
    fitness_a: ArrayLike,
    violation_a: ArrayLike,
    fitness_b: ArrayLike,
    violation_b: ArrayLike,
) -> np.ndarray:
    """Elementwise: is a strictly better than b under Deb's rules? Arrays broadcast, bool out."""
    feasible_a = np.asarray(violation_a) <= 0.0
    feasible_b = np.asarray(violation_b) <= 0.0
    both_feasible = feasible_a & feasible_b
    by_fitness = np.asarray(fitness_a) < np.asarray(fitness_b)
    by_violation = np.asarray(violation_a) < np.asarray(violation_b)
    return np.where(
        both_feasible, by_fitness, np.where(feasible_a != feasible_b, feasible_a, by_violation)
    )


def deb_order(fitness: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """Indices sorting designs from best to worst under Deb's rules (stable: ties keep order)."""
    fitness = np.asarray(fitness, dtype=np.float64)
    violation = np.asarray(violation, dtype=np.float64)
    infeasible = violation > 0.0
    return np.lexsort((np.where(infeasible, violation, fitness), infeasible))


def deb_best(fitness: np.ndarray, violation: np.ndarray) -> int:
    """Index of the best design under Deb's rules (the first one on ties)."""
    return int(deb_order(fitness, violation)[0])
