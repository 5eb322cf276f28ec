"""The linear structure of counterweight problems, for exact optima and proven lower bounds.

A counterweight c is a point mass m_c at s_c along a line of its link, so every load of a
counterweight model is linear in the design quantities z = (1, m_1, m_1 s_1, m_1 s_1^2, ...,
m_C, m_C s_C, m_C s_C^2): ``loads @ z``. With u = m, v = m s, w = m s^2 the position bounds
become s_min u <= v <= s_max u and (for dynamics) v^2 <= u w: the static problems are linear
programmes, the dynamic ones have a convex relaxation. No ROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CounterweightBasis:
    """loads (P, K, 1 + 3 C): K load components (N m or N) at P points per design quantity z;
    groups: per objective, its load components (one: max |load|, several: max Euclidean norm);
    position_bounds, mass_bounds (C, 2): m and kg; static: no load depends on m s^2;
    complete: the P points hold every maximum of the model's grid (False: a subset of it,
    so a minimum over them is still a lower bound)."""

    loads: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    position_bounds: np.ndarray
    mass_bounds: np.ndarray
    static: bool
    complete: bool = True

    @property
    def n_counterweights(self) -> int:
        return len(self.mass_bounds)

    def quantities(self, designs: np.ndarray) -> np.ndarray:
        """z of designs (n, 2 C) = (positions, then masses), shape (n, 1 + 3 C)."""
        c = self.n_counterweights
        s, m = designs[:, :c], designs[:, c:]
        columns = np.stack([m, m * s, m * s * s], axis=2).reshape(len(designs), 3 * c)
        return np.hstack([np.ones((len(designs), 1)), columns])

    def objectives(self, z: np.ndarray) -> np.ndarray:
        """Per-point objective values of one z (1 + 3 C,): |load| or the group's norm, (P, k)."""
        values = self.loads @ z
        return np.stack([np.linalg.norm(values[:, list(g)], axis=1) for g in self.groups], axis=1)


def strided(count: int, most: int) -> np.ndarray:
    """Indices 0..count-1 thinned to at most ``most`` (>= 2), both ends kept."""
    if count <= most:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, most).round().astype(np.intp))


def basis_of(model: object, max_values: int | None = None) -> CounterweightBasis | None:
    """The ``counterweight_basis()`` of a model (looking through wrappers that expose the
    wrapped model as ``inner``; ``max_values``: its size limit, None: the model's default),
    or None for a model without one."""
    while not hasattr(model, "counterweight_basis") and hasattr(model, "inner"):
        model = model.inner
    build = getattr(model, "counterweight_basis", None)
    if build is None:
        return None
    return build() if max_values is None else build(max_values=max_values)


def has_springs(model: object) -> bool:
    """True when a model (or the model it wraps) declares springs."""
    while not hasattr(model, "springs") and hasattr(model, "inner"):
        model = model.inner
    return bool(getattr(model, "springs", ()))
