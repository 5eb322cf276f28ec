"""Exact optima of static counterweight problems against the heuristics; lower bounds of Table 1.

Measured side by side in one run:

1. per arm (UR5, Panda, the PUMA-560 two-link URDF in statics; two counterweights each, 5-degree
   grid): the global minimum of the max gravity torque over both balanced joints (the linear
   programme, ``optimizers.counterweight_lp``) and its solve time; the best design of ``tlbo``,
   ``hybrid`` and ``pareto`` at 10,000 and 100,000 evaluations (``pareto`` at 100,000 only with
   ``--pareto-100k``: its archive makes that take minutes) over the seeds, and their gaps; the
   heuristics minimise the weighted min-max with equal weights and an equal ideal (1e-6 N m), whose
   order is that of the max torque; the designs docs/results.md reports for the UR5 and the Panda;
   ``exact`` through ``minimize`` (the weighted min-max with the exact ideal);
2. the exact front (max torque against total added mass, a sweep of mass caps; 25 caps timed, 200
   for the hypervolume, the front being convex) and ``pareto``'s front at 10,000 evaluations on
   those two objectives, as a hypervolume ratio; ``docs/exact_front.png``;
3. PUMA-560 (``puma560`` model, 1-degree grid, dynamic): per Table 1 weight vector the convex
   relaxation's bound of the printed criterion (weighted sum, Table 1's ideal), ``hybrid`` at
   10,000 evaluations and the GA row's design in the model.

Prints the results and writes the ``exact`` section of docs/results.md.

    python bench/exact_optimum.py [--seeds 3] [--pareto-100k] [--quick] [--no-write]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import matplotlib
import numpy as np

from balancing_dev.results_md import ROOT, write_section
from balancing_dev.urdf_models import example_robot_urdf, puma_settings
from balancing_dev.wrapped import TorqueAndMass

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from balancing_ros.models import get_model, puma560_table1
from balancing_ros.models.base import Evaluation
from balancing_ros.models.urdf import Counterweight
from balancing_ros.optimizers import minimize, relaxation
from balancing_ros.optimizers.counterweight_lp import Fitness, solve
from balancing_ros.optimizers.minmax import ga_criterion

PLOT = ROOT / "docs" / "exact_front.png"
TINY = 1e-6  # N m: the equal ideal under which the weighted min-max orders as the max torque
HEURISTICS = ("tlbo", "hybrid", "pareto")
TODAY = {  # docs/results.md, "Any arm from its URDF": TLBO's best seed
    "UR5": (0.2772, 0.1823, 29.43, 8.762),
    "Panda": (0.298, 0.25, 19.01, 7.457),
}


def arms(step_deg: float) -> dict[str, dict[str, Any]]:
    """The urdf model settings of the three arms (gravity only, no payload)."""
    puma = puma_settings(step_deg)
    puma.update(max_speed=[0.0, 0.0], max_acceleration=[0.0, 0.0], reaction_forces=False)
    return {
        "UR5": {
            "file": example_robot_urdf("ur5_robot.urdf"),
            "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
            "lower_deg": [-180.0, -180.0],
            "upper_deg": [0.0, 180.0],
            "counterweights": [
                Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0, 0.3), (0, 30), "upper"),
                Counterweight("forearm_link", (0, 0, 0), (0, 0, -1), (0, 0.25), (0, 10), "fore"),
            ],
            "step_deg": step_deg,
        },
        "Panda": {
            "file": example_robot_urdf("panda.urdf"),
            "balanced_joints": ["panda_joint2", "panda_joint4"],
            "counterweights": [
                Counterweight("panda_link2", (0, 0, 0), (0, 1, 0), (0, 0.3), (0, 20), "upper"),
                Counterweight(
                    "panda_link4", (0, 0, 0), (0.0825, -0.384, 0), (0, 0.25), (0, 10), "fore"
                ),
            ],
            "step_deg": step_deg,
        },
        "PUMA-560 URDF, statics": puma,
    }


class CounterweightTorqueAndMass(TorqueAndMass):
    """A counterweight model's front: its largest max torque, and its masses' sum (the second
    half of its variables)."""

    def _pair(self, evaluation: Evaluation, designs: np.ndarray) -> np.ndarray:
        c = designs.shape[1] // 2
        return np.stack([evaluation.objectives.max(axis=1), designs[:, c:].sum(axis=1)], axis=1)


def max_torque(model: Any, designs: np.ndarray) -> np.ndarray:
    return model.evaluate(np.atleast_2d(designs)).objectives.max(axis=1)


def best_of(model: Any, method: str, budget: int, seeds: int) -> tuple[float, float, Any]:
    """Best max torque over the seeds (pareto: over its whole archive), mean wall time, the
    first seed's result."""
    values, walls, first = [], [], None
    for seed in range(seeds):
        start = time.perf_counter()
        result = minimize(
            model, method, seed=seed, max_evaluations=budget, weights=[0.5, 0.5],
            criterion="minmax", ideal=[TINY, TINY],
        )  # fmt: skip
        walls.append(time.perf_counter() - start)
        found = [float(np.max(result.objectives))]
        if result.get("front") is not None:
            found.append(float(result.front.objectives.max(axis=1).min()))
        values.append(min(found))
        first = first or result
    return min(values), float(np.mean(walls)), first


def exact_front(model: Any, caps: np.ndarray) -> np.ndarray:
    """(len(caps), 2): the least max torque with at most each added mass, and the mass used."""
    basis = model.counterweight_basis()
    fitness = Fitness(criterion="minmax", weights=np.array([0.5, 0.5]), ideal=np.full(2, TINY))
    rows = []
    for cap in caps:
        design = solve(basis, fitness, max_added_mass=float(cap)).design
        rows.append((float(max_torque(model, design)[0]), float(design[2:].sum())))
    return np.array(rows)


def front_hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Area dominated by points (n, 2) = (max torque, mass) inside the reference box, / box."""
    inside = points[np.all(points < reference, axis=1)]
    if not len(inside):
        return 0.0
    front = inside[np.argsort(inside[:, 1])]  # by mass; dominated points add no area
    area, torque = 0.0, reference[0]
    for (f, m), nxt in zip(front, np.append(front[1:, 1], reference[1]), strict=True):
        torque = min(torque, f)
        area += (reference[0] - torque) * (nxt - m)
    return area / float(np.prod(reference))


def curve_hypervolume(curve: np.ndarray, reference: np.ndarray) -> float:
    """Area above a convex front sampled at increasing masses (piecewise linear), / box."""
    masses = np.append(curve[:, 1], reference[1])
    torques = np.append(curve[:, 0], curve[-1, 0])
    return float(np.trapezoid(reference[0] - torques, masses)) / float(np.prod(reference))


def arm_study(name: str, settings: dict[str, Any], seeds: int, budgets: list[int], p100k: bool):
    model = get_model("urdf", **settings)
    start = time.perf_counter()
    basis = model.counterweight_basis()
    fitness = Fitness(criterion="minmax", weights=np.array([0.5, 0.5]), ideal=np.full(2, TINY))
    lp = solve(basis, fitness)
    lp_time = time.perf_counter() - start
    exact = float(max_torque(model, lp.design)[0])
    start = time.perf_counter()
    try:
        through = minimize(model, "exact", seed=0, weights=[0.5, 0.5], criterion="minmax")
        minimize_note = (
            f"weighted min-max with the exact ideal {through.fun:.3g} (bound "
            f"{through.bound.value:.3g}), {time.perf_counter() - start:.2f} s"
        )
    except ValueError as exc:
        minimize_note = f"refused: {exc}"
    rows = []
    for method in HEURISTICS:
        for budget in budgets:
            if method == "pareto" and budget > 10_000 and not p100k:
                continue
            value, wall, _ = best_of(model, method, budget, seeds)
            rows.append((method, budget, value, wall))
    total = float(basis.mass_bounds[:, 1].sum())
    start = time.perf_counter()
    exact_front(model, np.linspace(0.0, total, 25))
    sweep_time = time.perf_counter() - start
    curve = exact_front(model, np.linspace(0.0, total, 200))
    reference = np.array([float(max_torque(model, np.zeros(4))[0]) * 1.01, total])
    exact_hv = curve_hypervolume(curve, reference)
    ratios, archive = [], None
    both = CounterweightTorqueAndMass(model)
    for seed in range(seeds):
        result = minimize(
            both, "pareto", seed=seed, max_evaluations=10_000, ideal=[1.0, 1.0]
        )  # fmt: skip
        points = result.front.objectives
        archive = points if archive is None else archive
        ratios.append(front_hypervolume(points, reference) / exact_hv)
    return {
        "name": name, "model": model, "lp": lp, "exact": exact, "lp_time": lp_time,
        "minimize": minimize_note, "rows": rows, "sweep_time": sweep_time, "curve": curve,
        "archive": archive, "ratios": ratios, "unbalanced": reference[0] / 1.01,
    }  # fmt: skip


def table1_study(step_deg: float) -> list[tuple[Any, ...]]:
    """Per Table 1 weight vector: relaxation bound, hybrid at 10,000 evaluations, GA row."""
    model = get_model("puma560", step_deg=step_deg)
    basis = model.counterweight_basis()
    ideal = np.asarray(puma560_table1.TABLE1_IDEAL)
    ga = {row.weights: row.x for row in puma560_table1.TABLE1 if row.source == "ga"}
    out = []
    for w in puma560_table1.weight_vectors():
        start = time.perf_counter()
        bound = relaxation.solve(basis, Fitness(criterion="weighted_sum", weights=w, ideal=ideal))
        seconds = time.perf_counter() - start
        hybrid = minimize(model, "hybrid", seed=0, max_evaluations=10_000, weights=w)
        row = model.evaluate(np.array(ga[tuple(w)])).objectives
        out.append(
            (w, bound.bound, bound.converged, seconds, float(hybrid.fun),
             float(ga_criterion(row, w, ideal)[0]))
        )  # fmt: skip
    return out


def plot(studies: list[dict[str, Any]]) -> None:
    figure, axes = plt.subplots(1, len(studies), figsize=(5 * len(studies), 4))
    for ax, study in zip(np.atleast_1d(axes), studies, strict=True):
        curve = study["curve"]
        ax.plot(curve[:, 1], curve[:, 0], "k-", label="exact front (LP sweep)")
        a = study["archive"]
        ax.plot(a[:, 1], a[:, 0], ".", ms=3, alpha=0.5, label="pareto, 10,000 evaluations")
        ax.set_yscale("log")
        ax.set_xlabel("added mass (kg)")
        ax.set_ylabel("max gravity torque (N m)")
        ax.set_title(study["name"])
        ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(PLOT, dpi=110)


def lines(studies, table1, seeds: int, step: float, t1_step: float, wall: float) -> list[str]:
    out = [
        "## Exact optima of static counterweight balancing (`bench/exact_optimum.py`)",
        "",
        f"Written by `python bench/exact_optimum.py --seeds {seeds}` ({wall:.0f} s, one process). "
        f"Two counterweights per arm, {step:g}-degree grid, statics, no payload. *max torque*: "
        "the larger of the balanced joints' max |gravity torque| over the grid (N m). *exact*: "
        "the linear programme's global minimum (HiGHS, cutting planes; time: basis and solve "
        "in-process). The heuristics minimise the weighted min-max with weights (0.5, 0.5) and "
        f"the ideal ({TINY:g}, {TINY:g}) N m, which orders designs as the max torque; best over "
        f"seeds 0-{seeds - 1}; gap = (best - exact) / best.",
        "",
        "| arm | points | exact max torque (N m) | LP time (s) | method | evaluations | best "
        "(N m) | gap | s/run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in studies:
        for method, budget, value, run_wall in s["rows"]:
            gap = (value - s["exact"]) / value if value > 0 else 0.0
            out.append(
                f"| {s['name']} | {s['model'].n_points} | {s['exact']:.6g} | "
                f"{s['lp_time']:.3f} | {method} | {budget} | {value:.6g} | {gap:.3g} | "
                f"{run_wall:.2f} |"
            )
    out += ["", "Exact designs (positions m, masses kg) and what today's designs give:", ""]
    for s in studies:
        x = s["lp"].design
        out.append(
            f"- {s['name']}: ({', '.join(f'{v:.4g}' for v in x)}), {x[2:].sum():.4g} kg; LP "
            f"{s['lp'].rounds} rounds, {s['lp'].points} points, {s['lp'].status.split('(')[-1]}"
            f'; through `minimize(model, "exact")`: {s["minimize"]}.'
        )
        if s["name"] in TODAY:
            today = np.array(TODAY[s["name"]])
            torques = s["model"].evaluate(today).objectives[0]
            worse = (torques.max() - s["exact"]) / s["exact"]
            out.append(
                f"  The design of docs/results.md ({', '.join(f'{v:g}' for v in today)}) gives "
                f"{', '.join(f'{t:.4g}' for t in torques)} N m: max {torques.max():.4g}, "
                f"{worse:.1%} above the exact optimum ({today[2:].sum():.4g} kg)."
            )
    out += [
        "",
        "### The exact front: max torque against added mass",
        "",
        "A sweep of caps on the total added mass, each a linear programme; the front is convex "
        "(an LP's value in its right-hand side), so its hypervolume is integrated over 200 caps. "
        "`pareto` at 10,000 evaluations on the two objectives (max torque, added mass): its "
        "archive (every non-dominated design it evaluated); reference point: (1.01 x "
        "unbalanced max torque, total mass bound).",
        "",
        "| arm | 25-cap sweep (s) | unbalanced (N m) | pareto HV / exact HV per seed |",
        "|---|---|---|---|",
    ]
    for s in studies:
        out.append(
            f"| {s['name']} | {s['sweep_time']:.2f} | {s['unbalanced']:.4g} | "
            f"{', '.join(f'{r:.4f}' for r in s['ratios'])} |"
        )
    out += [
        "",
        "![exact fronts](exact_front.png)",
        "",
        f"### Table 1 (PUMA-560, dynamic): the convex relaxation's bound, {t1_step:g}-degree grid",
        "",
        "Criterion: Table 1's (weighted sum of |f0_i - f_i| / f0_i, its printed ideal). The "
        "bound relaxes w = m s^2 to the cone v^2 <= u w and |f0 - f| to (f - f0)^+; a design "
        "can do no better than it. *hybrid*: 10,000 evaluations, seed 0. *GA row*: Table 1's "
        "GA design evaluated in the model. gap = (value - bound) / value.",
        "",
        "| w | bound | converged | s | hybrid | gap | GA row | gap |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for w, bound, converged, seconds, hybrid, ga in table1:
        out.append(
            f"| {', '.join(f'{v:g}' for v in w)} | {bound:.5g} | {'yes' if converged else 'no'} | "
            f"{seconds:.2f} | {hybrid:.5g} | {(hybrid - bound) / hybrid:.2g} | {ga:.5g} | "
            f"{(ga - bound) / ga:.2g} |"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--pareto-100k", action="store_true")
    parser.add_argument("--quick", action="store_true", help="10,000 evaluations only, 1 seed")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    seeds = 1 if args.quick else args.seeds
    budgets = [10_000] if args.quick else [10_000, 100_000]
    start = time.perf_counter()
    step, t1_step = 5.0, (20.0 if args.quick else 1.0)
    studies = [
        arm_study(name, settings, seeds, budgets, args.pareto_100k)
        for name, settings in arms(step).items()
    ]
    table1 = table1_study(t1_step)
    text = "\n".join(lines(studies, table1, seeds, step, t1_step, time.perf_counter() - start))
    print(text)
    if not args.no_write:
        plot(studies)
        write_section("exact", text)


if __name__ == "__main__":
    main()
