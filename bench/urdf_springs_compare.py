"""UR5: counterweights only, springs only and both, balanced by the same method and budget.

UR5, shoulder_lift_joint and elbow_joint over [-180, 0] x [-180, 180] degrees at 5 degrees,
statics, no payload. Counterweights: behind the shoulder and behind the elbow (as
bench/urdf_arms.py). Springs (``balancing_dev.urdf_models.ur5_springs``): shoulder link to upper
arm and upper arm to forearm, zero free length, stiffness and both ends free. Each variant is
minimised with TLBO (weighted min-max of the two max torques, 5000 evaluations, seeds 1..3);
the best seed's design is reported with what an engineer weighs (``urdf.objectives``).

Run: ``python bench/urdf_springs_compare.py [--no-write]``; writes the ``urdf_springs_compare``
section of docs/results.md.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from balancing_dev.results_md import write_section
from balancing_dev.urdf_models import ur5_model, ur5_springs
from balancing_ros.optimizers import minimize

VARIANTS = {
    "counterweights": {},
    "springs": {"counterweights": [], "springs": ur5_springs()},
    "both": {"springs": ur5_springs()},
}
COMMON = {"step_deg": 5.0, "payload_mass": 0.0}


def weighed(variant: dict, x: np.ndarray) -> dict[str, np.ndarray]:
    chosen = ["torque", "added_mass", "added_inertia", "effort_fraction"]
    chosen += ["spring_force"] if "springs" in variant else []
    model = ur5_model(**COMMON, **variant, objectives=chosen)
    values = model.evaluate(x).objectives[0]
    return {
        "torque": values[:2],
        "mass": values[2:3],
        "inertia": values[3:5],
        "effort": values[5:7],
        "spring": values[7:8] if len(values) > 7 else np.array([0.0]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    before = weighed({}, np.zeros(4))["torque"]
    rows, weighs = [], {}
    for name, variant in VARIANTS.items():
        model = ur5_model(**COMMON, **variant)
        runs = [
            minimize(model, "tlbo", seed=seed, max_evaluations=5000, weights=[0.5, 0.5],
                     criterion="minmax")
            for seed in (1, 2, 3)
        ]  # fmt: skip
        best = min((r for r in runs if r.violation == 0), key=lambda r: r.fun)
        w = weighs[name] = weighed(variant, best.x)
        reduction = 100 * (1 - w["torque"] / before)
        rows.append(
            f"| {name} | {w['torque'][0]:.2f} ({reduction[0]:.1f}%) | "
            f"{w['torque'][1]:.2f} ({reduction[1]:.1f}%) | {w['mass'][0]:.1f} | "
            f"{w['inertia'][0]:.2f} / {w['inertia'][1]:.3f} | {w['spring'][0]:.0f} | "
            f"{w['effort'][0]:.4f} / {w['effort'][1]:.4f} |"
        )
        print(rows[-1], flush=True)
    table = "\n".join(rows)
    header = (
        "| variant | shoulder max torque, N m (reduction) | elbow | added mass, kg | "
        "added inertia shoulder / elbow, kg m^2 | max spring force, N | "
        "effort fraction shoulder / elbow |"
    )
    cw, both = weighs["counterweights"], weighs["both"]
    text = f"""## UR5: counterweights, springs, both

Written by `python bench/urdf_springs_compare.py`. UR5, shoulder_lift_joint and elbow_joint over
[-180, 0] x [-180, 180] degrees at 5 degrees, statics, no payload; TLBO, weighted min-max of
the two max torques, 5000 evaluations, best of seeds 1..3. Unbalanced: {before[0]:.2f} N m
(shoulder), {before[1]:.2f} N m (elbow). Springs: shoulder link to upper arm, upper arm to
forearm, zero free length, stiffness (0..5000 N/m) and both ends free.

{header}
|---|---|---|---|---|---|---|
{table}

What the springs buy here: beside the counterweights (both), {both["mass"][0]:.1f} kg of
counterweight instead of {cw["mass"][0]:.1f} kg and an added shoulder inertia of
{both["inertia"][0]:.2f} instead of {cw["inertia"][0]:.2f} kg m^2 for nearly the same torques,
at a spring force of {both["spring"][0]:.0f} N. Alone they add no mass and no inertia, but they
balance only the shoulder: a spring from the upper arm to the forearm follows the elbow's
relative angle while the forearm's gravity torque follows its absolute angle, so it cannot
balance the elbow (springs only leave the elbow as it was, and the min-max criterion stops
the shoulder at the elbow's level). A spring balance of the elbow needs a parallelogram or a
spring from the base side across both joints.
"""
    if not args.no_write:
        write_section("urdf_springs_compare", text)
    print(text)


if __name__ == "__main__":
    main()
