"""Compiled (numba) maxima of the ``urdf`` model's loads: the closed form of
``UrdfModel._objectives`` over the root joint's grid, pruned by upper bounds, one pass per design.

``objectives(loads, mix, box, n_rest, n_torques, force_start, force_count, cos, sin, lower,
scale, out)`` fills out (n, n_torques + len(force_start)) from the designs' loads
(n, C J R + 2 C R) against the model's compact basis: per load component c (the torques, then
the kept force axes of each balanced joint) J parts over the R rest points, whose states' loads
are ``mix`` (S, J) times the parts, then per c the gravity pair (G_c, G_s) over the rest points,
turned by the root joint. box (J - 1,): when the states are every sign of box_j times part j
(part 0 plain), else empty. The root arc is (cos, sin (a,), lower, scale) as in ``grid.Arc``.
The loops over rest points run on contiguous slices (vectorised by the compiler). Import fails
without numba; the model then uses numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar, cast

import numpy as np
from numba import njit

_F = TypeVar("_F", bound=Callable[..., object])
_compile = cast(Callable[[_F], _F], njit(cache=True, nogil=True))


@_compile
def _support(vx: float, vy: float, cos: np.ndarray, sin: np.ndarray, lower: float,
             scale: float) -> float:  # fmt: skip
    na = len(cos)
    best = max(vx * cos[0] + vy * sin[0], vx * cos[na - 1] + vy * sin[na - 1])
    if na < 3:
        return best
    index = math.atan2(vy, vx) - lower
    if index < 0.0:
        index += 2.0 * math.pi
    index = np.rint(index * scale)
    if not index <= na - 1:  # also NaN: the last angle, as numpy's fmin
        index = na - 1
    k = int(index)
    return max(best, vx * cos[k] + vy * sin[k])


@_compile
def _state(row: np.ndarray, mix: np.ndarray, s: int, p0: int, n_rest: int,
           value: np.ndarray) -> None:  # fmt: skip
    """value (R,) = the loads of state s of the component whose parts start at row[p0]."""
    m, part = mix[s, 0], row[p0 : p0 + n_rest]
    for r in range(n_rest):
        value[r] = m * part[r]
    for j in range(1, mix.shape[1]):
        m, part = mix[s, j], row[p0 + j * n_rest : p0 + (j + 1) * n_rest]
        if m != 0.0:
            for r in range(n_rest):
                value[r] += m * part[r]


@_compile
def _spread(row: np.ndarray, box: np.ndarray, p0: int, n_rest: int, spread: np.ndarray) -> None:
    """spread (R,) = sum_j box_j |part j + 1| of the component whose parts start at row[p0]."""
    for r in range(n_rest):
        spread[r] = 0.0
    for j in range(len(box)):
        c, part = box[j], row[p0 + (j + 1) * n_rest : p0 + (j + 2) * n_rest]
        for r in range(n_rest):
            spread[r] += c * abs(part[r])


@_compile
def _torque_exact(row: np.ndarray, g0: int, n_rest: int, k: int, high: np.ndarray,
                  low: np.ndarray, cos: np.ndarray, sin: np.ndarray, lower: float,
                  scale: float) -> float:  # fmt: skip
    """Max over the root arc of the torque (k < R: at rest point k) or of its negative (k - R)."""
    r = k % n_rest
    sign, const = (1.0, high[r]) if k < n_rest else (-1.0, -low[r])
    gc, gs = sign * row[g0 + r], sign * row[g0 + n_rest + r]
    return const + _support(gc, gs, cos, sin, lower, scale)


@_compile
def _torque(row: np.ndarray, mix: np.ndarray, box: np.ndarray, p0: int, g0: int, n_rest: int,
            value: np.ndarray, high: np.ndarray, low: np.ndarray, bound: np.ndarray,
            cos: np.ndarray, sin: np.ndarray, lower: float, scale: float) -> float:  # fmt: skip
    """Max |torque| of one component: parts at row[p0:], gravity (G_c, G_s) at row[g0:]; the
    exact max over the root arc only where its bound (|G| added) reaches the best value.

    With a box of states (every sign of box_j times part j, part 0 plain) the max and min
    over states are part 0 +- sum_j box_j |part j|. value, high, low (R,), bound (2 R): work
    arrays."""
    if len(box):
        _spread(row, box, p0, n_rest, value)
        part = row[p0 : p0 + n_rest]
        for r in range(n_rest):
            high[r] = part[r] + value[r]
            low[r] = part[r] - value[r]
    else:
        _state(row, mix, 0, p0, n_rest, high)
        for r in range(n_rest):
            low[r] = high[r]
        for s in range(1, mix.shape[0]):
            _state(row, mix, s, p0, n_rest, value)
            for r in range(n_rest):
                high[r] = max(high[r], value[r])
                low[r] = min(low[r], value[r])
    g_c, g_s = row[g0 : g0 + n_rest], row[g0 + n_rest : g0 + 2 * n_rest]
    for r in range(n_rest):
        reach = math.sqrt(g_c[r] * g_c[r] + g_s[r] * g_s[r])
        bound[r] = high[r] + reach
        bound[n_rest + r] = reach - low[r]
    top = int(np.argmax(bound))
    best = _torque_exact(row, g0, n_rest, top, high, low, cos, sin, lower, scale)
    margin = 1e-13 * (abs(best) + bound[top])
    for k in range(2 * n_rest):
        if k != top and bound[k] >= best - margin:
            value_k = _torque_exact(row, g0, n_rest, k, high, low, cos, sin, lower, scale)
            best = max(best, value_k)
    return best


@_compile
def _h2(row: np.ndarray, mix: np.ndarray, p0: int, n_axes: int, n_rest: int, s: int,
        r: int) -> float:  # fmt: skip
    """|L|^2 of state s at rest point r of the force whose components start at part p0."""
    n_parts = mix.shape[1]
    total = 0.0
    for a in range(n_axes):
        v = 0.0
        for j in range(n_parts):
            v += mix[s, j] * row[p0 + (a * n_parts + j) * n_rest + r]
        total += v * v
    return total


@_compile
def _force_exact(row: np.ndarray, mix: np.ndarray, p0: int, g0: int, n_axes: int, n_rest: int,
                 s: int, r: int, h2: float, cos: np.ndarray, sin: np.ndarray, lower: float,
                 scale: float) -> float:  # fmt: skip
    """|F|^2 at state s and rest point r (|L|^2 = h2), maximised over the root arc."""
    n_parts = mix.shape[1]
    along_c, along_s, weight2 = 0.0, 0.0, 0.0
    for a in range(n_axes):
        v = 0.0
        for j in range(n_parts):
            v += mix[s, j] * row[p0 + (a * n_parts + j) * n_rest + r]
        gc, gs = row[g0 + 2 * a * n_rest + r], row[g0 + (2 * a + 1) * n_rest + r]
        along_c += v * gc
        along_s += v * gs
        weight2 += gc * gc
    return h2 + weight2 + 2.0 * _support(along_c, along_s, cos, sin, lower, scale)


@_compile
def _force(row: np.ndarray, mix: np.ndarray, p0: int, g0: int, n_axes: int, n_rest: int,
           upper: np.ndarray, value: np.ndarray, squared: np.ndarray, cos: np.ndarray,
           sin: np.ndarray, lower: float, scale: float) -> float:  # fmt: skip
    """Max |force| of one joint whose n_axes components start at part p0 and gravity g0.

    |F|^2 = |L|^2 + |G_c|^2 + 2 support(L . G_c, L . G_s) (the gravity part turns with the root
    joint: |G| = |G_c| = |G_s|) <= (|L| + |G|)^2, so only the (s, r) whose |L| comes near the
    best value are evaluated exactly. upper (R,): max over states of |L|^2; value, squared
    (R,): work arrays.
    """
    n_states, n_parts = mix.shape
    reach = 0.0
    for r in range(n_rest):
        gc2, gs2 = 0.0, 0.0
        for a in range(n_axes):
            gc, gs = row[g0 + 2 * a * n_rest + r], row[g0 + (2 * a + 1) * n_rest + r]
            gc2 += gc * gc
            gs2 += gs * gs
        reach = max(reach, gc2, gs2)
    reach = math.sqrt(reach) * (1.0 + 1e-9)  # max |G| over the rest points
    for r in range(n_rest):
        upper[r] = 0.0
    for s in range(n_states):
        for r in range(n_rest):
            squared[r] = 0.0
        for a in range(n_axes):
            _state(row, mix, s, p0 + a * n_parts * n_rest, n_rest, value)
            for r in range(n_rest):
                squared[r] += value[r] * value[r]
        for r in range(n_rest):
            upper[r] = max(upper[r], squared[r])
    r_top = int(np.argmax(upper))
    s_top, h2_top = 0, -1.0
    for s in range(n_states):
        h2 = _h2(row, mix, p0, n_axes, n_rest, s, r_top)
        if h2 > h2_top:
            s_top, h2_top = s, h2
    best = _force_exact(
        row, mix, p0, g0, n_axes, n_rest, s_top, r_top, h2_top, cos, sin, lower, scale
    )
    distance = max(math.sqrt(max(best, 0.0)) * (1.0 - 1e-12) - reach, 0.0)
    threshold = distance * distance
    for r in range(n_rest):
        if upper[r] < threshold:
            continue
        for s in range(n_states):
            h2 = _h2(row, mix, p0, n_axes, n_rest, s, r)
            if h2 >= threshold and not (r == r_top and s == s_top):
                exact = _force_exact(
                    row, mix, p0, g0, n_axes, n_rest, s, r, h2, cos, sin, lower, scale
                )
                best = max(best, exact)
    return math.sqrt(max(best, 0.0))


@_compile
def objectives(loads: np.ndarray, mix: np.ndarray, box: np.ndarray, n_rest: int, n_torques: int,
               force_start: np.ndarray, force_count: np.ndarray, cos: np.ndarray,
               sin: np.ndarray, lower: float, scale: float, out: np.ndarray) -> None:  # fmt: skip
    n_parts = mix.shape[1]
    n_components = n_torques + int(force_count.sum())
    gravity = n_components * n_parts * n_rest
    value, high, low = np.empty(n_rest), np.empty(n_rest), np.empty(n_rest)
    bound = np.empty(2 * n_rest)
    for i in range(loads.shape[0]):
        row = loads[i]
        for b in range(n_torques):
            p0, g0 = b * n_parts * n_rest, gravity + 2 * b * n_rest
            out[i, b] = _torque(
                row, mix, box, p0, g0, n_rest, value, high, low, bound, cos, sin, lower, scale
            )
        for b in range(len(force_start)):
            c = force_start[b]
            p0, g0 = c * n_parts * n_rest, gravity + 2 * c * n_rest
            out[i, n_torques + b] = _force(
                row, mix, p0, g0, force_count[b], n_rest, high, value, low, cos, sin, lower, scale
            )
