"""Table 1 of Coello Coello, Christiansen and Hernández Aguirre: PUMA-560 counterweight designs.

Thirty Pareto-optimal and single-objective designs, fifteen weight vectors each solved by Koski and
Osyczka (1990, random plus simplex search) and by the authors' genetic algorithm. The paper
recomputed all printed objectives on a 1-degree grid (its GA itself ran on a 20-degree grid).
Values are as printed; use them as fixtures to compare a model against, never as model output.

Fields of a row:
  source   "koski" (Koski and Osyczka's design) or "ga" (the genetic algorithm's design);
  weights  (w1, w2, w3, w4) of the weighted min-max criterion; a single 1 marks the optimum of one
           objective (the first eight rows, which form the ideal vector);
  f        printed (f1, f2, f3, f4): maximum |torque| of joints 1, 2 in N m, maximum reaction force
           of joints 1, 2 in N;
  x        printed (x1, x2, x3, x4): counterweight distances behind joints 1, 2 in m and
           counterweight masses on links 1, 2 in kg;
  lp       printed deviation L_p(f) of eq. (14);
  note     known defect of the printed row, empty when none is known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MISCOPIED_X = (
    "x is identical to the GA row with the same weights although f differs: the Koski design "
    "was mis-copied"
)


@dataclass(frozen=True)
class Table1Row:
    """One printed row of Table 1 (units: f in N m / N, x in m / kg)."""

    source: str
    weights: tuple[float, float, float, float]
    f: tuple[float, float, float, float]
    x: tuple[float, float, float, float]
    lp: float
    note: str = ""

    @property
    def is_single_objective(self) -> bool:
        """True for the rows that minimise one objective alone (weight vector with a single 1)."""
        return max(self.weights) == 1.0


def _row(source: str, w: str, f: str, x: str, lp: float, note: str = "") -> Table1Row:
    def parse(text: str) -> tuple[float, float, float, float]:
        a, b, c, d = (float(v) for v in text.split())
        return (a, b, c, d)

    return Table1Row(source, parse(w), parse(f), parse(x), lp, note)


TABLE1: tuple[Table1Row, ...] = (
    _row("koski", "1 0 0 0", "112.75 39.06 750.60 303.09", "0.199 0.199 34.98 5.77", 20.72),
    _row("ga", "1 0 0 0", "92.03 40.21 687.37 217.41", "0.1568 0.200 35.0 1.299", 0.0),
    _row("koski", "0 1 0 0", "216.76 30.21 713.05 452.31", "0.175 0.114 10.24 14.86", 0.62),
    _row("ga", "0 1 0 0", "168.92 29.59 891.62 444.14", "0.200 0.0932 35.0 15.0", 0.0),
    _row("koski", "0 0 1 0", "133.11 41.94 374.82 195.23", "0.198 0.14 0.001 0.002", 0.02),
    _row("ga", "0 0 1 0", "133.10 41.94 374.80 195.21", "0.200 0.200 0.0 0.001", 0.0),
    _row("koski", "0 0 0 1", "111.99 41.94 485.66 195.21", "0.191 0.198 14.3 0.001", 0.02),
    _row("ga", "0 0 0 1", "105.36 41.94 693.39 195.19", "0.200 0.0932 35.0 0.001", 0.0),
    _row(
        "koski",
        "0.25 0.25 0.25 0.25",
        "138.88 38.93 510.18 268.92",
        "0.186 0.198 7.95 4.06",
        0.3809,
    ),
    _row(
        "ga", "0.25 0.25 0.25 0.25", "133.16 41.87 375.73 195.92", "0.200 0.200 0.029 0.045", 0.2170
    ),
    _row("koski", "0.3 0.3 0.2 0.2", "139.91 37.98 612.36 298.39", "0.171 0.184 16.9 5.66", 0.4737),
    _row("ga", "0.3 0.3 0.2 0.2", "102.45 41.87 532.12 195.92", "0.200 0.200 20.46 0.045", 0.2431),
    _row(
        "koski",
        "0.35 0.35 0.15 0.15",
        "152.99 37.74 667.45 336.62",
        "0.194 0.182 19.6 7.59",
        0.5540,
    ),
    _row(
        "ga", "0.35 0.35 0.15 0.15", "96.99 40.70 581.09 209.56", "0.200 0.200 25.055 0.853", 0.2438
    ),
    _row("koski", "0.4 0.4 0.1 0.1", "152.76 38.85 800.85 344.61", "0.130 0.193 32.9 7.84", 0.5793),
    _row("ga", "0.4 0.4 0.1 0.1", "94.71 40.20 615.27 215.86", "0.200 0.1778 27.689 1.237", 0.2298),
    _row("koski", "0.2 0.2 0.3 0.3", "136.76 38.91 505.85 264.17", "0.190 0.197 8.05 3.82", 0.3711),
    _row("ga", "0.2 0.2 0.3 0.3", "133.15 41.87 375.76 195.92", "0.200 0.200 0.033 0.045", 0.1742),
    _row(
        "koski",
        "0.15 0.15 0.35 0.35",
        "139.62 38.63 457.88 245.80",
        "0.200 0.200 0.039 0.044",
        0.2917,
        MISCOPIED_X,
    ),
    _row(
        "ga", "0.15 0.15 0.35 0.35", "133.14 41.87 375.79 195.91", "0.200 0.200 0.039 0.044", 0.1315
    ),
    _row(
        "koski", "0.1 0.1 0.4 0.4", "141.63 39.46 408.89 228.29", "0.103 0.114 0.138 2.08", 0.1915
    ),
    _row("ga", "0.1 0.1 0.4 0.4", "133.16 41.87 375.72 195.91", "0.200 0.200 0.03 0.044", 0.08862),
    _row("koski", "0.5 0.1 0.2 0.2", "99.44 41.46 592.53 202.09", "0.172 0.093 26.5 0.45", 0.2036),
    _row("ga", "0.5 0.1 0.2 0.2", "98.91 41.88 553.41 195.84", "0.200 0.200 23.244 0.04", 0.1749),
    _row("koski", "0.1 0.5 0.2 0.2", "153.03 35.75 645.41 335.46", "0.198 0.157 17.0 7.84", 0.4584),
    _row("ga", "0.1 0.5 0.2 0.2", "133.25 41.84 375.83 196.25", "0.200 0.200 0.0 0.065", 0.2533),
    _row("koski", "0.4 0.2 0.2 0.2", "121.99 38.42 606.99 258.65", "0.148 0.182 20.6 3.6", 0.3788),
    _row("ga", "0.4 0.2 0.2 0.2", "98.91 41.87 553.44 195.91", "0.200 0.200 23.243 0.044", 0.2090),
    _row("koski", "0.2 0.4 0.2 0.2", "162.68 39.11 583.60 319.94", "0.152 0.198 10.3 6.6", 0.5215),
    _row("ga", "0.2 0.4 0.2 0.2", "133.16 41.87 375.74 195.92", "0.200 0.200 0.031 0.045", 0.2566),
)


def designs(rows: tuple[Table1Row, ...] = TABLE1) -> np.ndarray:
    """Printed designs x of the rows, shape (len(rows), 4)."""
    return np.array([row.x for row in rows], dtype=np.float64)


def printed_objectives(rows: tuple[Table1Row, ...] = TABLE1) -> np.ndarray:
    """Printed objectives f of the rows, shape (len(rows), 4)."""
    return np.array([row.f for row in rows], dtype=np.float64)


def ideal_vector() -> np.ndarray:
    """Best printed value of each objective over the single-objective rows, shape (4,)."""
    f = printed_objectives(tuple(row for row in TABLE1 if row.is_single_objective))
    return f.min(axis=0)


def weight_vectors(rows: tuple[Table1Row, ...] = TABLE1) -> np.ndarray:
    """The distinct weight vectors of the rows in printed order, shape (15, 4) for Table 1."""
    weights: list[tuple[float, ...]] = []
    for row in rows:
        if row.weights not in weights:
            weights.append(row.weights)
    return np.array(weights, dtype=np.float64)


#: Table 1's ideal vector f0 = (92.03, 29.59, 374.80, 195.19): N m, N m, N, N.
TABLE1_IDEAL = ideal_vector()
TABLE1_IDEAL.flags.writeable = False
