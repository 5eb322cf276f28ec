"""PUMA-560: the project's best min-max design per weight vector of Table 1 vs the GA row's L_p.

For each of Table 1's 15 weight vectors the candidates are TLBO and DE on the 20-degree grid
(10,000 evaluations each), TLBO on the 1-degree grid (2,000 evaluations) and the NSGA-II front's
pick (one run, 10,000 evaluations on the 20-degree grid); all are evaluated on the 1-degree grid
(Table 1's values come from one) and the best is kept. Compromise rows minimise eq. (13) as
printed (the weighted sum, equal to L_p of eq. 14) with Table 1's ideal vector and are compared
by L_p; single-objective rows minimise their objective and are compared, as Table 1 does, by the
difference f_i - f0_i (negative: below Table 1's ideal value); "ours <= GA" allows half a unit
of the last printed digit. The run is repeated on the model's "koski1990" literature-reproduction
variant. Prints Markdown tables.
Run: ``python bench/puma560_minmax.py``.
"""

from __future__ import annotations

import time

import numpy as np

from balancing_ros.models import get_model
from balancing_ros.models.base import BalancingModel
from balancing_ros.models.puma560_table1 import TABLE1, Table1Row
from balancing_ros.optimizers import minimize, minimize_objective
from balancing_ros.optimizers.minmax import (
    TABLE1_IDEAL,
    lp_deviation,
    single_objective_deviation,
    weighted_minmax,
)
from balancing_ros.optimizers.nsga2 import table1_weights

COARSE_EVALUATIONS = 10_000
FINE_EVALUATIONS = 2_000
SEED = 0


def deviation(objectives: np.ndarray, weights: np.ndarray) -> float:
    """Table 1's measure: L_p (eq. 14), or f_i - f0_i for a one-hot weight vector."""
    if weights.max() == 1.0:
        return float(single_objective_deviation(objectives, weights, TABLE1_IDEAL))
    return float(lp_deviation(objectives, weights, TABLE1_IDEAL))


def candidates(
    coarse: BalancingModel, fine: BalancingModel, weights: np.ndarray
) -> list[tuple[str, np.ndarray, int]]:
    """(label, design, evaluations) of each candidate method for one weight vector."""
    runs = []
    for label, model, method, budget, population in (
        ("tlbo 20°", coarse, "tlbo", COARSE_EVALUATIONS, 50),
        ("de 20°", coarse, "de", COARSE_EVALUATIONS, 60),
        ("tlbo 1°", fine, "tlbo", FINE_EVALUATIONS, 20),
    ):
        common = {"seed": SEED, "max_evaluations": budget, "population_size": population}
        if weights.max() == 1.0:
            result = minimize_objective(model, int(np.argmax(weights)), method, **common)
        else:
            result = minimize(model, method, weights=weights, ideal="table1", **common)
        runs.append((label, result.x, result.nfev))
    return runs


def table(variant: str) -> None:
    coarse = get_model("puma560", step_deg=20, variant=variant)
    fine = get_model("puma560", step_deg=1, variant=variant)
    start = time.perf_counter()
    front = minimize(
        coarse, "nsga2", seed=SEED, generations=99, population_size=100, ideal="table1"
    ).front
    print(
        f"\n### PUMA-560, variant {variant!r}: NSGA-II front of {len(front.x)} designs, "
        f"hypervolume {front.hypervolume:.4f} (20° grid, reference "
        f"{front.reference_point.tolist()})\n"
    )
    print("| w | GA L_p (printed) | GA design here | ours | ours ≤ GA | ours ≤ GA design here "
          "| f1 f2 f3 f4 (1°) | x1 x2 x3 x4 | from | evaluations |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    wins = wins_here = 0
    for i, (weights, row) in enumerate(zip(table1_weights(), _ga_rows(), strict=True)):
        runs = candidates(coarse, fine, weights)
        runs.append(("nsga2 pick", front.x[front.picks[i]], COARSE_EVALUATIONS))
        designs = np.array([x for _, x, _ in runs])
        objectives = fine.evaluate(designs).objectives
        scores = np.array([deviation(f, weights) for f in objectives])
        best = int(np.argmin(scores))
        ga_here = deviation(fine.evaluate(np.array(row.x)).objectives[0], weights)
        ok = scores[best] <= row.lp + _printed_tolerance(row)
        ok_here = scores[best] <= ga_here
        wins, wins_here = wins + ok, wins_here + ok_here
        print(
            f"| {_w(weights)} | {row.lp:.4g} | {ga_here:.4g} | {scores[best]:.4g} | "
            f"{_yes(ok)} | {_yes(ok_here)} | {_v(objectives[best], 2)} | "
            f"{_v(designs[best], 4)} | {runs[best][0]} | {runs[best][2]} |"
        )
    print(
        f"\n{wins}/15 weight vectors at or below the GA row's printed L_p, {wins_here}/15 at or "
        f"below the GA design evaluated on this model ({time.perf_counter() - start:.0f} s)."
    )


def true_minmax_table() -> None:
    """Designs of the true weighted min-max (eq. 12) for the compromise weight vectors."""
    coarse = get_model("puma560")
    fine = get_model("puma560", step_deg=1)
    print("\n### True weighted min-max (eq. 12), exact model, TLBO 10,000 evaluations (20°)\n")
    print("| w | eq. 12 value | L_p | f1 f2 f3 f4 (1°) | x1 x2 x3 x4 |")
    print("|---|---|---|---|---|")
    for weights in table1_weights():
        if weights.max() == 1.0:
            continue
        result = minimize(
            coarse, "tlbo", seed=SEED, max_evaluations=COARSE_EVALUATIONS, weights=weights,
            criterion="minmax", ideal="table1",
        )  # fmt: skip
        f = fine.evaluate(result.x).objectives[0]
        print(
            f"| {_w(weights)} | {float(weighted_minmax(f, weights, TABLE1_IDEAL)):.4g} | "
            f"{float(lp_deviation(f, weights, TABLE1_IDEAL)):.4g} | {_v(f, 2)} | "
            f"{_v(result.x, 4)} |"
        )


def _ga_rows() -> list[Table1Row]:
    return [row for row in TABLE1 if row.source == "ga"]


def _printed_tolerance(row: Table1Row) -> float:
    """Half a unit of the last printed digit: of f (2 decimals) for single-objective rows, else
    of L_p."""
    if row.is_single_objective:
        return 0.005
    return 0.5 * 10.0 ** -len(f"{row.lp}".split(".")[1])


def _yes(flag: bool) -> str:
    return "yes" if flag else "NO"


def _w(weights: np.ndarray) -> str:
    return ", ".join(f"{w:g}" for w in weights)


def _v(values: np.ndarray, digits: int) -> str:
    return " ".join(f"{v:.{digits}f}" for v in values)


def main() -> None:
    print(
        "Table 1 of the second seed redone: for each weight vector the best of TLBO, DE (20° "
        f"grid, {COARSE_EVALUATIONS} evaluations), TLBO (1° grid, {FINE_EVALUATIONS}) and the "
        "NSGA-II front's pick, evaluated on the 1° grid. L_p uses Table 1's f0 "
        f"{TABLE1_IDEAL.tolist()}; single-objective rows show f_i - f0_i. 'GA design here' is "
        "the printed GA design evaluated on this model."
    )
    for variant in ("exact", "koski1990"):
        table(variant)
    true_minmax_table()


if __name__ == "__main__":
    main()
