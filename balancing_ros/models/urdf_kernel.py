"""Compiled (numba) maxima of the ``urdf`` model's loads: the closed form of
``UrdfModel._objectives`` over the root joint's grid, pruned by upper bounds, one pass per design.

``objectives(q, basis, blocks, gravity, reach, mix, box, n_rest, n_torques, force_start,
force_count, cos, sin, lower, scale, out)`` fills out (n, n_torques + len(force_start)) from the
design quantities q (n, D) against the model's compact basis (D, C J R + 2 n_torques R): per load
component c (the torques, then the kept force axes of each balanced joint) J parts over the R
rest points, whose states' loads are ``mix`` (S, J) times the parts, then per torque the gravity
pair (G_c, G_s) over the rest points, turned by the root joint. The forces' gravity pairs
(D, 2 F R), per force axis, are computed only where needed; reach (n_forces, D) bounds their
norm: |G| <= sum_d |q_d| reach_d. box (J - 1,): when the states are every sign of box_j times
part j (part 0 plain), else empty. blocks (b, 3): the column ranges (d, first, end) where basis
row d is not 0. The root arc is (cos, sin (a,), lower, scale) as in ``grid.Arc``.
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
def _torque(row: np.ndarray, mix: np.ndarray, box: np.ndarray, p0: int, g0: int, n_rest: int,
            value: np.ndarray, high: np.ndarray, low: np.ndarray, rising: np.ndarray,
            falling: np.ndarray, cos: np.ndarray, sin: np.ndarray, lower: float,
            scale: float) -> float:  # fmt: skip
    """Max |torque| of one component: parts at row[p0:], gravity (G_c, G_s) at row[g0:]; the
    exact max over the root arc only where its bound (|G| added) reaches the best value.

    With a box of states (every sign of box_j times part j, part 0 plain) the max and min
    over states are part 0 +- sum_j box_j |part j|. value, high, low, rising, falling (R,):
    work arrays (max and min over states, bounds of the torque and of its negative)."""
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
        value[r] = math.sqrt(g_c[r] * g_c[r] + g_s[r] * g_s[r])
    for r in range(n_rest):
        rising[r] = high[r] + value[r]
        falling[r] = value[r] - low[r]
    top, top_bound, sign = 0, rising[0], 1.0
    for r in range(n_rest):
        if rising[r] > top_bound:
            top, top_bound, sign = r, rising[r], 1.0
        if falling[r] > top_bound:
            top, top_bound, sign = r, falling[r], -1.0
    const = high[top] if sign > 0 else -low[top]
    best = const + _support(sign * g_c[top], sign * g_s[top], cos, sin, lower, scale)
    threshold = best - 1e-13 * (abs(best) + top_bound)
    for r in range(n_rest):
        if rising[r] >= threshold:
            best = max(best, high[r] + _support(g_c[r], g_s[r], cos, sin, lower, scale))
        if falling[r] >= threshold:
            best = max(best, _support(-g_c[r], -g_s[r], cos, sin, lower, scale) - low[r])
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
def _force_exact(row: np.ndarray, q: np.ndarray, gravity: np.ndarray, mix: np.ndarray, p0: int,
                 f0: int, n_axes: int, n_rest: int, s: int, r: int, h2: float,
                 cos: np.ndarray, sin: np.ndarray, lower: float,
                 scale: float) -> float:  # fmt: skip
    """|F|^2 at state s and rest point r (|L|^2 = h2), maximised over the root arc; the force's
    gravity pairs (G_c, G_s) are q (D,) times gravity (D, 2 F R) from force axis f0 on."""
    n_parts = mix.shape[1]
    along_c, along_s, weight2 = 0.0, 0.0, 0.0
    for a in range(n_axes):
        v = 0.0
        for j in range(n_parts):
            v += mix[s, j] * row[p0 + (a * n_parts + j) * n_rest + r]
        gc, gs = 0.0, 0.0
        column = 2 * (f0 + a) * n_rest + r
        for d in range(len(q)):
            gc += q[d] * gravity[d, column]
            gs += q[d] * gravity[d, column + n_rest]
        along_c += v * gc
        along_s += v * gs
        weight2 += gc * gc
    return h2 + weight2 + 2.0 * _support(along_c, along_s, cos, sin, lower, scale)


@_compile
def _force(row: np.ndarray, q: np.ndarray, gravity: np.ndarray, reach: float, mix: np.ndarray,
           p0: int, f0: int, n_axes: int, n_rest: int, upper: np.ndarray, value: np.ndarray,
           squared: np.ndarray, cos: np.ndarray, sin: np.ndarray, lower: float,
           scale: float) -> float:  # fmt: skip
    """Max |force| of one joint whose n_axes components start at part p0 and gravity axis f0.

    |F|^2 = |L|^2 + |G_c|^2 + 2 support(L . G_c, L . G_s) (the gravity part turns with the root
    joint: |G| = |G_c| = |G_s| <= reach) <= (|L| + reach)^2, so only the (s, r) whose |L| comes
    near the best value are evaluated exactly. upper (R,): max over states of |L|^2; value,
    squared (R,): work arrays.
    """
    n_states, n_parts = mix.shape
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
        row, q, gravity, mix, p0, f0, n_axes, n_rest, s_top, r_top, h2_top, cos, sin, lower,
        scale,
    )  # fmt: skip
    distance = max(math.sqrt(max(best, 0.0)) * (1.0 - 1e-12) - reach, 0.0)
    threshold = distance * distance
    for r in range(n_rest):
        if upper[r] < threshold:
            continue
        for s in range(n_states):
            h2 = _h2(row, mix, p0, n_axes, n_rest, s, r)
            if h2 >= threshold and not (r == r_top and s == s_top):
                exact = _force_exact(
                    row, q, gravity, mix, p0, f0, n_axes, n_rest, s, r, h2, cos, sin, lower,
                    scale,
                )  # fmt: skip
                best = max(best, exact)
    return math.sqrt(max(best, 0.0))


@_compile
def _loads(q: np.ndarray, basis: np.ndarray, blocks: np.ndarray, row: np.ndarray) -> None:
    """row (K,) = q (D,) times basis (D, K), whose nonzero entries lie in the column ranges
    blocks (b, 3) = (d, first, end)."""
    for k in range(len(row)):
        row[k] = 0.0
    for b in range(len(blocks)):
        d, first, end = blocks[b, 0], blocks[b, 1], blocks[b, 2]
        m, part, target = q[d], basis[d, first:end], row[first:end]
        if m != 0.0:
            for k in range(end - first):
                target[k] += m * part[k]


@_compile
def objectives(q: np.ndarray, basis: np.ndarray, blocks: np.ndarray, gravity: np.ndarray,
               reach: np.ndarray, mix: np.ndarray, box: np.ndarray, n_rest: int, n_torques: int,
               force_start: np.ndarray, force_count: np.ndarray, cos: np.ndarray,
               sin: np.ndarray, lower: float, scale: float, out: np.ndarray) -> None:  # fmt: skip
    n_parts = mix.shape[1]
    n_components = n_torques + int(force_count.sum())
    torque_gravity = n_components * n_parts * n_rest
    value, high, low = np.empty(n_rest), np.empty(n_rest), np.empty(n_rest)
    rising, falling = np.empty(n_rest), np.empty(n_rest)
    row = np.empty(basis.shape[1])
    for i in range(q.shape[0]):
        qi = q[i]
        _loads(qi, basis, blocks, row)
        for b in range(n_torques):
            p0, g0 = b * n_parts * n_rest, torque_gravity + 2 * b * n_rest
            out[i, b] = _torque(
                row, mix, box, p0, g0, n_rest, value, high, low, rising, falling, cos, sin,
                lower, scale,
            )  # fmt: skip
        for b in range(len(force_start)):
            c = force_start[b]
            joint_reach = 0.0
            for d in range(len(qi)):
                joint_reach += abs(qi[d]) * reach[b, d]
            out[i, n_torques + b] = _force(
                row, qi, gravity, joint_reach * (1.0 + 1e-9), mix, c * n_parts * n_rest,
                c - n_torques, force_count[b], n_rest, high, value, low, cos, sin, lower, scale,
            )  # fmt: skip
