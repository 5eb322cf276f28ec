"""Compiled (numba) maxima of the PUMA-560 loads: the same pruned closed form as
``PUMA560Model._objectives``, one pass per design without temporaries.

``objectives(loads, weight, cos, sin, lower, scale, n2, c, out)`` fills out (n, 4) from the
designs' loads (n, 6 c + 4 n2) against the model's basis (torques, forces, gravity blocks, see
``PUMA560Model``), weights g (m1 + m2 + m3 + x3 + x4, m2 + m3 + x4) (n, 2) and the theta1 arc
(cos, sin (a,), lower, scale as in ``_Arc``). Import fails without numba; the model then uses
numpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _support(vx, vy, cos, sin, lower, scale):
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


@njit(cache=True, nogil=True)
def objectives(loads, weight, cos, sin, lower, scale, n2, c, out):
    n = loads.shape[0]
    r = c // n2
    bound = np.empty(2 * n2)
    const = np.empty(2 * n2)
    h2 = np.empty(c)
    for i in range(n):
        row = loads[i]
        for j in range(2):
            t0, g0 = j * c, 6 * c + 2 * j * n2
            for k in range(n2):
                high, low = row[t0 + k], row[t0 + k]
                for s in range(1, r):
                    v = row[t0 + s * n2 + k]
                    high, low = max(high, v), min(low, v)
                gc, gs = row[g0 + k], row[g0 + n2 + k]
                reach = math.sqrt(gc * gc + gs * gs)
                const[k], const[n2 + k] = high, -low
                bound[k], bound[n2 + k] = high + reach, -low + reach
            top = np.argmax(bound)
            sign = 1.0 if top < n2 else -1.0
            kk = top % n2
            lower_value = const[top] + _support(
                sign * row[g0 + kk], sign * row[g0 + n2 + kk], cos, sin, lower, scale
            )
            margin = 1e-13 * (abs(lower_value) + bound[top])
            for k in range(2 * n2):
                if bound[k] >= lower_value - margin and k != top:
                    sign = 1.0 if k < n2 else -1.0
                    kk = k % n2
                    value = const[k] + _support(
                        sign * row[g0 + kk], sign * row[g0 + n2 + kk], cos, sin, lower, scale
                    )
                    lower_value = max(lower_value, value)
            out[i, j] = lower_value
        for j in range(2):
            u0, n0 = 2 * c + 2 * j * c, 2 * c + 2 * j * c + c
            w = weight[i, j]
            for k in range(c):
                hu, hn = row[u0 + k], row[n0 + k]
                h2[k] = hu * hu + hn * hn
            top = np.argmax(h2)
            best = (
                h2[top]
                + w * w
                + _support(2.0 * w * row[n0 + top], 2.0 * w * row[u0 + top], cos, sin, lower, scale)
            )
            reach = math.sqrt(max(best, 0.0)) * (1.0 - 1e-12) - abs(w)
            reach = max(reach, 0.0)
            threshold = reach * reach
            for k in range(c):
                if h2[k] >= threshold and k != top:
                    value = (
                        h2[k]
                        + w * w
                        + _support(
                            2.0 * w * row[n0 + k], 2.0 * w * row[u0 + k], cos, sin, lower, scale
                        )
                    )
                    best = max(best, value)
            out[i, 2 + j] = math.sqrt(max(best, 0.0))
