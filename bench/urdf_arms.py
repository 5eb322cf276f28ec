"""The urdf model on real arms (UR5, Panda) and its speed against the built-in PUMA-560 model.

Measured side by side in one run (timings are medians of interleaved repeats; compare ratios):

1. UR5 and Panda from the example-robot-data wheel: shoulder and elbow balanced by one
   counterweight on each link, on the line behind the joint; max gravity torques (statics over
   the joint grid, the other joints at 0) without counterweights and after TLBO with the weighted
   min-max criterion (equal weights, ideal: each torque minimised alone), several seeds;
   convergence plot ``docs/urdf_arms_convergence.png``;
2. regressor set-up time and designs/s of the urdf model on config/urdf_puma560.yaml (the
   PUMA-560 two-link arm) at 20 and 1 degrees against ``get_model("puma560")``, and the largest
   relative difference of their objectives; target: >= 1e4 designs/s at 20 degrees;
3. memory: peak traced allocation while evaluating 2,000 and 50,000 designs at 1 degree (the
   evaluation is chunked, so the peak is the chunk's work space plus the output).

Prints the results and writes them as the ``urdf_arms`` section of docs/results.md.

    python bench/urdf_arms.py [--seeds 5] [--budget 5000] [--quick] [--no-write]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
from importlib import metadata
from pathlib import Path

import matplotlib
import numpy as np
import yaml

from balancing_dev.results_md import RESULTS, ROOT, write_section

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from balancing_ros.models import get_model
from balancing_ros.models.urdf import Counterweight, settings_from_parameters
from balancing_ros.optimizers import minimize

PLOT = ROOT / "docs" / "urdf_arms_convergence.png"
TARGET_RATE = 1e4


def example_robot_urdf(name: str) -> str:
    """Path of a URDF shipped by the example-robot-data wheel."""
    files = [f for f in metadata.files("example-robot-data") or () if f.name == name]
    if not files:
        raise SystemExit(f"example-robot-data ships no {name}; install tools/requirements-test.txt")
    return str(files[0].locate())


def arms(step_deg: float) -> dict[str, dict[str, object]]:
    """The urdf model settings of the two arms (gravity only, no payload)."""
    return {
        "UR5": {
            "file": example_robot_urdf("ur5_robot.urdf"),
            "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
            "lower_deg": [-180.0, -180.0],  # the upper arm above the base's horizontal plane
            "upper_deg": [0.0, 180.0],
            "counterweights": [
                Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0, 0.3), (0, 30), "upper"),
                Counterweight("forearm_link", (0, 0, 0), (0, 0, -1), (0, 0.25), (0, 10), "fore"),
            ],
            "step_deg": step_deg,
        },
        "Panda": {
            "file": example_robot_urdf("panda.urdf"),
            "balanced_joints": ["panda_joint2", "panda_joint4"],  # the URDF's limits
            "counterweights": [
                Counterweight("panda_link2", (0, 0, 0), (0, 1, 0), (0, 0.3), (0, 20), "upper"),
                Counterweight(
                    "panda_link4", (0, 0, 0), (0.0825, -0.384, 0), (0, 0.25), (0, 10), "fore"
                ),
            ],
            "step_deg": step_deg,
        },
    }


def puma_settings(step_deg: float) -> dict[str, object]:
    document = yaml.safe_load((ROOT / "config" / "urdf_puma560.yaml").read_text())
    flat = dict(document["/**"]["ros__parameters"]["urdf"])
    flat["file"] = str(ROOT / flat["file"])
    flat["step_deg"] = step_deg
    return settings_from_parameters(flat)


def timed(build):
    start = time.perf_counter()
    value = build()
    return value, time.perf_counter() - start


def balance_arm(name: str, settings: dict[str, object], seeds: int, budget: int):
    model, setup = timed(lambda: get_model("urdf", **settings))
    unbalanced = model.evaluate(np.zeros(model.n_variables)).objectives[0]
    runs, curves = [], []
    for seed in range(1, seeds + 1):
        trace: list[tuple[int, np.ndarray]] = []

        def record(info, trace=trace) -> bool:
            trace.append((info.nfev, info.objectives.copy()))
            return False

        result, wall = timed(
            lambda seed=seed, record=record: minimize(
                model,
                "tlbo",
                seed=seed,
                max_evaluations=budget,
                weights=[0.5, 0.5],
                criterion="minmax",
                callback=record,
            )
        )
        runs.append((seed, result, model.evaluate(result.x).objectives[0], wall))
        curves.append(trace)
    return model, setup, unbalanced, runs, curves


def arm_lines(name, model, setup, unbalanced, runs, budget) -> list[str]:
    joints = model.balanced_joints
    balanced = np.array([r[2] for r in runs])
    median = np.median(balanced, axis=0)
    best = runs[int(np.argmin(balanced.max(axis=1)))]
    design = ", ".join(
        f"{v} = {x:.4g} {u}"
        for v, x, u in zip(model.variable_names, best[1].x, model.units, strict=True)
    )
    lines = [
        f"### {name}",
        "",
        f"Balanced joints {', '.join(joints)}; grid {model.step_deg:g} deg "
        f"({model.n_points} points), regressor set-up {setup:.3f} s; TLBO, weighted min-max "
        f"(weights 0.5, 0.5, ideal: each torque minimised alone), {budget} evaluations per "
        f"run, {len(runs)} seeds (1..{len(runs)}), {np.median([r[3] for r in runs]):.2f} s per "
        "run (median; the first run also computes the ideal).",
        "",
        "| joint | max gravity torque, no counterweight (N m) | balanced, median (N m) | "
        "best seed (N m) | reduction (median) |",
        "|---|---|---|---|---|",
    ]
    for k, joint in enumerate(joints):
        lines.append(
            f"| {joint} | {unbalanced[k]:.2f} | {median[k]:.3f} | {best[2][k]:.3f} | "
            f"{1 - median[k] / unbalanced[k]:.1%} |"
        )
    lines += ["", f"Best seed {best[0]}: {design}; violation {best[1].violation:g}."]
    return lines


def convergence_plot(results: dict[str, tuple]) -> Path:
    fig, axes = plt.subplots(1, len(results), figsize=(10, 4.2), sharey=True)
    for ax, (name, (model, unbalanced, curves)) in zip(
        np.atleast_1d(axes), results.items(), strict=True
    ):
        for k, joint in enumerate(model.balanced_joints):
            for i, trace in enumerate(curves):
                nfev = [t[0] for t in trace]
                ratio = [t[1][k] / unbalanced[k] for t in trace]
                ax.plot(nfev, ratio, color=f"C{k}", alpha=0.6, label=joint if i == 0 else None)
        ax.set_yscale("log")
        ax.set_title(f"{name}: best design's max gravity torque")
        ax.set_xlabel("evaluations")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    np.atleast_1d(axes)[0].set_ylabel("relative to no counterweight")
    fig.tight_layout()
    fig.savefig(PLOT, dpi=110)
    plt.close(fig)
    return PLOT


def speed_lines(repeats: int, population: int) -> tuple[list[str], bool]:
    lines = [
        "### Speed on the PUMA-560 two-link URDF (config/urdf_puma560.yaml)",
        "",
        f"Population of {population} random designs; median of {repeats} interleaved repeats.",
        "",
        "| grid | urdf set-up (s) | puma560 set-up (s) | urdf designs/s | puma560 designs/s | "
        "urdf / puma560 | max relative difference |",
        "|---|---|---|---|---|---|---|",
    ]
    met = True
    for step in (20.0, 1.0):
        urdf, urdf_setup = timed(lambda step=step: get_model("urdf", **puma_settings(step)))
        builtin, builtin_setup = timed(lambda step=step: get_model("puma560", step_deg=step))
        rng = np.random.default_rng(0)
        x = rng.uniform(builtin.lower_bounds, builtin.upper_bounds, (population, 4))
        times: dict[str, list[float]] = {"urdf": [], "puma560": []}
        for _ in range(repeats):
            for key, model in (("urdf", urdf), ("puma560", builtin)):
                times[key].append(timed(lambda model=model, x=x: model.evaluate(x))[1])
        rate = {key: population / statistics.median(t) for key, t in times.items()}
        difference = np.abs(urdf.evaluate(x).objectives / builtin.evaluate(x).objectives - 1).max()
        if step == 20.0:
            met = rate["urdf"] >= TARGET_RATE
        lines.append(
            f"| {step:g} deg | {urdf_setup:.3f} | {builtin_setup:.3f} | {rate['urdf']:,.0f} | "
            f"{rate['puma560']:,.0f} | {rate['urdf'] / rate['puma560']:.2f} | {difference:.1e} |"
        )
    lines += [
        "",
        f"Target >= {TARGET_RATE:,.0f} designs/s at 20 degrees: **{'met' if met else 'missed'}**.",
    ]
    return lines, met


def memory_lines(sizes: tuple[int, ...]) -> list[str]:
    model = get_model("urdf", **puma_settings(1.0))
    rng = np.random.default_rng(1)
    rows = []
    for n in sizes:
        x = rng.uniform(model.lower_bounds, model.upper_bounds, (n, model.n_variables))
        tracemalloc.start()
        model.evaluate(x)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append(f"{n:,} designs: {peak / 1e6:.1f} MB")
    return [
        "### Memory",
        "",
        "Peak traced allocation while evaluating at 1 degree (chunked; the designs and the "
        f"objectives themselves are {model.n_variables + model.n_objectives} x 8 bytes per "
        f"design): {'; '.join(rows)}.",
    ]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--budget", type=int, default=5000, help="evaluations per TLBO run")
    parser.add_argument("--step", type=float, default=5.0, help="grid step of the arms, deg")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 1000 evaluations")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--no-write", action="store_true", help="print only")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    seeds, budget = (2, 1000) if args.quick else (args.seeds, args.budget)
    lines = ["## Any arm from its URDF", ""]
    plotted = {}
    for name, settings in arms(args.step).items():
        model, setup, unbalanced, runs, curves = balance_arm(name, settings, seeds, budget)
        lines += [*arm_lines(name, model, setup, unbalanced, runs, budget), ""]
        plotted[name] = (model, unbalanced, curves)
    plot = convergence_plot(plotted)
    lines += [f"Convergence: `{plot.relative_to(ROOT)}`.", ""]
    speed, met = speed_lines(3 if args.quick else args.repeats, 1000)
    lines += [*speed, "", *memory_lines((2_000, 50_000))]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("urdf_arms", text, args.results)
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
