"""What a pymoo algorithm allocates (no pymoo import: the methods import ``pymoo_run``, and
pymoo with it, only when they run)."""

from __future__ import annotations

from balancing_ros.optimizers.settings import RunShape

DESIGN_BYTES = 8192
"""Bytes per design of the population that pymoo's ``Individual`` objects hold at once (the
population, its offspring and their merge, each an object with its own small arrays)."""
PAIR_BYTES = 24
"""Bytes per (offspring, population) pair of pymoo's duplicate elimination: its float64
distance matrix, the int64 upper-triangle indices of a comparison with itself, two masks."""


def pymoo_memory(shape: RunShape, duplicates: bool) -> dict[str, int]:
    """What a pymoo algorithm of ``shape.population`` allocates: its individuals and, with
    duplicate elimination (the initial sampling and every mating), the pairwise distances of
    the offspring to themselves and to the population."""
    p = shape.population
    parts = {"pymoo individuals": p * DESIGN_BYTES}
    if duplicates:
        parts["duplicate elimination (pairwise distances)"] = p * p * PAIR_BYTES
    return parts
