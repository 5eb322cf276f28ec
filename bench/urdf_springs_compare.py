"""Three arms balanced by counterweights only, springs only and both; the front of max torque
against added mass of each.

Arms (5-degree grid of two balanced joints, statics, the other joints at 0):

- UR5 (example-robot-data), shoulder_lift_joint and elbow_joint over [-180, 0] x [-180, 180]
  degrees, no payload; counterweights behind both joints (as bench/urdf_arms.py); springs
  (``balancing_dev.urdf_models.ur5_springs``) shoulder link to upper arm, upper arm to forearm;
- Panda (example-robot-data), panda_joint2 and panda_joint4 over the URDF's limits, no payload;
  counterweights as bench/urdf_arms.py; springs from above the shoulder (panda_link1) to the
  upper arm (panda_link2) and from the upper arm (panda_link3, behind the elbow) to the forearm
  (panda_link4);
- PUMA-560 two-link URDF (config/urdf_puma560.yaml's settings at statics: its counterweights
  and 2 kg payload); springs from above joint 1 (base_link) to link 1 and from link 1 (behind
  joint 2) to link 2.

Every spring has zero free length, its stiffness (0..k_max) and both ends (along lines of their
links) free. The front of max torque (the larger of the two joints') against added mass:
counterweights only exactly (``counterweight_lp.solve`` over a sweep of mass caps, as the
``exact`` method), springs and counterweights by ``pareto`` (10,000 evaluations), springs only
one point at 0 kg (TLBO on the max torque, 5000 evaluations, best of seeds 1..3);
``docs/urdf_springs_front.png``. Each variant's design in the table (the lightest of its front
within 10% of its least max torque; springs only: TLBO's) is weighed with ``urdf.objectives``
(per joint max torque, added inertia and effort fraction; added mass; max spring force).

Run: ``python bench/urdf_springs_compare.py [--no-write]``; writes the ``urdf_springs_compare``
section of docs/results.md.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from balancing_dev.results_md import ROOT, write_section
from balancing_dev.urdf_models import example_robot_urdf, puma_settings, ur5_springs
from balancing_dev.wrapped import TorqueAndMass
from balancing_ros.export.torques import unbalanced_design
from balancing_ros.models.base import BalancingModel, Evaluation
from balancing_ros.models.urdf import Counterweight, Spring, UrdfModel
from balancing_ros.optimizers import minimize
from balancing_ros.optimizers.counterweight_lp import Fitness, solve

PLOT = ROOT / "docs" / "urdf_springs_front.png"
TINY = 1e-6  # N m: an equal ideal under which the criteria order by the torques themselves
STEP_DEG = 5.0
SEEDS = (1, 2, 3)
BUDGET = 5000
FRONT_BUDGET = 10_000
CAPS = 40
KNEE = 1.1

PANDA_SPRINGS = [
    Spring("panda_link1", "panda_link2", (0.0, 5000.0), (0, 0, 0.05), (0, 0, 1), (0.0, 0.25),
           (0, 0, 0), (0, -1, 0), (0.05, 0.316), name="sh"),
    Spring("panda_link3", "panda_link4", (0.0, 5000.0), (0, 0, 0), (0, 0, -1), (0.05, 0.3),
           (0, 0, 0), (-0.0825, 0.384, 0.0), (0.05, 0.35), name="el"),
]  # fmt: skip
"""Above the shoulder to the upper arm; the upper arm behind the elbow to the forearm."""
PUMA_SPRINGS = [
    Spring("base_link", "link1", (0.0, 20000.0), (0, 0, 0.05), (0, 0, 1), (0.0, 0.3),
           (0, 0, 0), (1, 0, 0), (0.05, 0.43), name="sh"),
    Spring("link1", "link2", (0.0, 20000.0), (0.43, 0, 0), (-1, 0, 0), (0.05, 0.35),
           (0, 0, 0), (1, 0, 0), (0.05, 0.43), name="el"),
]  # fmt: skip
"""Above joint 1 to link 1; link 1 behind joint 2 to link 2."""


def arms() -> dict[str, dict[str, Any]]:
    """Per arm: the urdf settings with counterweights, and the springs."""
    puma = puma_settings(STEP_DEG)
    puma.update(max_speed=[0.0, 0.0], max_acceleration=[0.0, 0.0], reaction_forces=False)
    return {
        "UR5": {
            "settings": {
                "file": example_robot_urdf("ur5_robot.urdf"),
                "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
                "lower_deg": [-180.0, -180.0],
                "upper_deg": [0.0, 180.0],
                "counterweights": [
                    Counterweight("upper_arm_link", (0, 0, 0), (0, 0, -1), (0, 0.3), (0, 30), "ua"),
                    Counterweight("forearm_link", (0, 0, 0), (0, 0, -1), (0, 0.25), (0, 10), "fa"),
                ],
            },
            "springs": ur5_springs(),
        },
        "Panda": {
            "settings": {
                "file": example_robot_urdf("panda.urdf"),
                "balanced_joints": ["panda_joint2", "panda_joint4"],
                "counterweights": [
                    Counterweight("panda_link2", (0, 0, 0), (0, 1, 0), (0, 0.3), (0, 20), "ua"),
                    Counterweight(
                        "panda_link4", (0, 0, 0), (0.0825, -0.384, 0), (0, 0.25), (0, 10), "fa"
                    ),
                ],
            },
            "springs": PANDA_SPRINGS,
        },
        "PUMA-560 URDF": {
            "settings": puma,
            "springs": PUMA_SPRINGS,
        },
    }


def variant_settings(arm: dict[str, Any], variant: str) -> dict[str, Any]:
    settings = dict(arm["settings"], step_deg=STEP_DEG)
    if variant != "counterweights":
        settings["springs"] = arm["springs"]
    if variant == "springs":
        settings["counterweights"] = []
    return settings


class MaxTorqueAndMass(TorqueAndMass):
    """A urdf model with ``objectives: [torque, added_mass]``: the larger of its joints' max
    torques (N m) and the added mass (kg)."""

    name = "max_torque_and_mass"

    def _pair(self, evaluation: Evaluation, designs: np.ndarray) -> np.ndarray:
        f = evaluation.objectives
        return np.stack([f[:, :-1].max(axis=1), f[:, -1]], axis=1)


def best_design(model: BalancingModel) -> np.ndarray:
    """TLBO's best feasible design over SEEDS on the larger of the max torques."""
    runs = [
        minimize(model, "tlbo", seed=seed, max_evaluations=BUDGET, weights=[0.5, 0.5],
                 criterion="minmax", ideal=[TINY, TINY])
        for seed in SEEDS
    ]  # fmt: skip
    return min((r for r in runs if r.violation == 0), key=lambda r: r.fun).x


def weighed(model: UrdfModel, x: np.ndarray) -> dict[str, np.ndarray]:
    """What an engineer weighs of design x of a urdf model (its own settings, every criterion)."""
    chosen = ["torque", "added_mass", "added_inertia", "effort_fraction"]
    chosen += ["spring_force"] if model.springs else []
    settings = {"description": model.description, **model_settings(model), "objectives": chosen}
    values = UrdfModel(**settings).evaluate(x).objectives[0]
    before = model.evaluate(unbalanced_design(model, x)).objectives[0]
    return {
        "before": before,
        "torque": values[:2],
        "mass": values[2],
        "inertia": values[3:5],
        "effort": values[5:7],
        "spring": values[7] if len(values) > 7 else 0.0,
        "masses": {w["link"]: w["mass"] for w in model.counterweight_values(x)},
    }


def model_settings(model: UrdfModel) -> dict[str, Any]:
    return {
        "balanced_joints": list(model.balanced_joints),
        "counterweights": list(model.counterweights),
        "springs": list(model.springs),
        "payload_mass": model.payload_mass,
        "payload_frame": model.payload_frame,
        "lower_deg": list(model.lower_deg),
        "upper_deg": list(model.upper_deg),
        "step_deg": model.step_deg,
    }


def exact_front(model: UrdfModel, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least max torque with at most each added mass: (len(caps), 2) of (N m, kg), and the
    designs (len(caps), n_variables)."""
    basis = model.counterweight_basis()
    fitness = Fitness(criterion="minmax", weights=np.array([0.5, 0.5]), ideal=np.full(2, TINY))
    designs = np.array([solve(basis, fitness, max_added_mass=float(cap)).design for cap in caps])
    c = len(model.counterweights)
    torques = model.evaluate(designs).objectives.max(axis=1)
    return np.stack([torques, designs[:, c:].sum(axis=1)], axis=1), designs


def spring_front(model: UrdfModel) -> tuple[np.ndarray, np.ndarray]:
    """pareto's front of max torque (N m) against added mass (kg), (p, 2) by mass, and its
    designs (p, n_variables)."""
    settings = {"description": model.description, **model_settings(model)}
    pair = MaxTorqueAndMass(UrdfModel(**settings, objectives=["torque", "added_mass"]))
    result = minimize(pair, "pareto", seed=0, max_evaluations=FRONT_BUDGET, ideal=[TINY, TINY])
    order = np.argsort(result.front.objectives[:, 1])
    return result.front.objectives[order], result.front.x[order]


def knee(front: np.ndarray, designs: np.ndarray) -> np.ndarray:
    """The lightest design of a front within 10% of its least max torque."""
    near = np.flatnonzero(front[:, 0] <= KNEE * front[:, 0].min())
    return designs[near[np.argmin(front[near, 1])]]


def torque_at(front: np.ndarray, mass: float) -> float:
    """The least max torque of a front's members with at most ``mass`` kg."""
    inside = front[front[:, 1] <= mass + 1e-9]
    return float(inside[:, 0].min()) if len(inside) else float("nan")


def mass_for(front: np.ndarray, torque: float) -> float:
    """The least added mass of a front's members with max torque at most ``torque``."""
    inside = front[front[:, 0] <= torque]
    return float(inside[:, 1].min()) if len(inside) else float("nan")


def study(name: str, arm: dict[str, Any]) -> dict[str, Any]:
    start = time.perf_counter()
    variants = ("counterweights", "springs", "both")
    models = {v: UrdfModel(**variant_settings(arm, v)) for v in variants}
    cw = models["counterweights"]
    total = float(cw.upper_bounds[len(cw.counterweights) :].sum())
    exact, exact_designs = exact_front(cw, np.linspace(0.0, total, CAPS))
    both, both_designs = spring_front(models["both"])
    alone = best_design(models["springs"])
    chosen = {
        "counterweights": knee(exact, exact_designs),
        "springs": alone,
        "both": knee(both, both_designs),
    }
    weighs = {v: weighed(models[v], x) for v, x in chosen.items()}
    print(f"{name}: {time.perf_counter() - start:.1f} s", flush=True)
    return {"name": name, "models": models, "weighs": weighs, "exact": exact, "both": both,
            "alone": float(weighs["springs"]["torque"].max()),
            "unbalanced": float(weighs["counterweights"]["before"].max())}  # fmt: skip


def plot(studies: list[dict[str, Any]]) -> None:
    fig, axes = plt.subplots(1, len(studies), figsize=(5 * len(studies), 4), layout="constrained")
    for ax, s in zip(axes, studies, strict=True):
        ax.plot(s["exact"][:, 1], s["exact"][:, 0], "k-", label="counterweights (exact)")
        ax.plot(s["both"][:, 1], s["both"][:, 0], ".", color="C0", ms=3,
                label="springs and counterweights (pareto)")  # fmt: skip
        ax.plot([0.0], [s["alone"]], "s", color="C3", label="springs only")
        ax.axhline(s["unbalanced"], color="0.5", linestyle="--", label="unbalanced")
        ax.set_yscale("log")
        ax.set_xlabel("added mass (kg)")
        ax.set_ylabel("max |torque| of the balanced joints (N m)")
        ax.set_title(s["name"])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.savefig(PLOT, dpi=110)


def table(studies: list[dict[str, Any]]) -> list[str]:
    rows = [
        "| arm | variant | joint | max torque before, N m | after, N m | reduction | "
        "effort fraction | added inertia, kg m^2 | added mass, kg | max spring force, N |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in studies:
        for variant, w in s["weighs"].items():
            joints = s["models"][variant].balanced_joints
            for k, joint in enumerate(joints):
                reduction = 100 * (1 - w["torque"][k] / w["before"][k])
                rows.append(
                    f"| {s['name']} | {variant} | {joint} | {w['before'][k]:.2f} | "
                    f"{w['torque'][k]:.2f} | {reduction:.1f}% | {w['effort'][k]:.4f} | "
                    f"{w['inertia'][k]:.3f} | {w['mass']:.1f} | {w['spring']:.0f} |"
                )
    return rows


def statement(s: dict[str, Any]) -> str:
    """What springs buy against counterweights at equal added mass, in numbers."""
    exact, both, unbalanced = s["exact"], s["both"], s["unbalanced"]
    best = float(exact[:, 0].min())
    target = KNEE * best
    m_cw, m_both = mass_for(exact, target), mass_for(both, target)
    half = 0.5 * m_cw
    reduction = 100 * (1 - s["alone"] / unbalanced)
    masses = s["weighs"]["both"]["masses"]
    split = ", ".join(f"{m:.1f} kg on {link}" for link, m in masses.items())
    return (
        f"**{s['name']}**: springs alone (0 kg) take the max torque from {unbalanced:.2f} to "
        f"{s['alone']:.2f} N m ({reduction:.0f}% less). Counterweights alone reach at best "
        f"{best:.2f} N m; to come within 10% of that ({target:.2f} N m) they need "
        f"{m_cw:.1f} kg, springs and counterweights {m_both:.1f} kg. At equal added mass, "
        f"{half:.1f} kg, counterweights alone leave {torque_at(exact, half):.2f} N m, springs "
        f"and counterweights {torque_at(both, half):.2f} N m. With both, the least max torque "
        f"is {both[:, 0].min():.2f} N m ({both[np.argmin(both[:, 0]), 1]:.1f} kg); the table's "
        f"design has {split}."
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    studies = [study(name, arm) for name, arm in arms().items()]
    wall = time.perf_counter() - start
    plot(studies)
    rows = table(studies)
    statements = "\n\n".join(statement(s) for s in studies)
    text = f"""## Three arms: counterweights, springs, both

Written by `python bench/urdf_springs_compare.py` ({wall:.0f} s). Statics on a 5-degree grid of
two balanced joints: the UR5 (shoulder lift, elbow over [-180, 0] x [-180, 180] degrees), the
Panda (joints 2 and 4 over the URDF's limits), the PUMA-560 two-link URDF (its config's
counterweights and 2 kg payload). Springs: zero free length, stiffness (UR5, Panda 0..5000 N/m;
PUMA-560 0..20,000 N/m) and both ends free along lines of their links, one from the base side
above the shoulder to the upper arm, one from the upper arm behind the elbow to the forearm.
Table: per variant the lightest design of its front within 10% of its least max torque
(springs only: TLBO's best, 5000 evaluations, best of seeds 1..3); "before" is the arm without
the design's masses and stiffnesses. Front: counterweights alone
exactly (a sweep of {CAPS} caps on the added mass, each a linear programme), springs and
counterweights by `pareto` ({FRONT_BUDGET:,} evaluations), springs alone one point at 0 kg
(TLBO on the larger max torque).

{chr(10).join(rows)}

![max torque against added mass](urdf_springs_front.png)

{statements}

Why springs alone stop at the elbow's unbalanced torque (UR5, PUMA-560): the forearm's
gravity moment about the elbow, which is the elbow's torque, adds to the shoulder's torque at
every shoulder angle (the two axes are parallel). A spring from the base side to the upper arm
acts on the shoulder angle alone, and a spring between the upper arm and the forearm is
internal to what the shoulder carries and follows the elbow's relative angle, while the
forearm's gravity follows its absolute angle; neither cancels that moment over a grid of both
joints. A counterweight on the forearm does (it moves the forearm's centre of mass onto the
elbow's axis); what is left then depends on the shoulder angle alone, and the shoulder spring
cancels it without the large counterweight behind the shoulder. So springs beside a forearm
counterweight give the counterweights' torques with a fraction of their mass, and where the
counterweights' lines are short (the PUMA-560 URDF's 0.2 m) torques they cannot reach. With the
larger max torque minimised, springs only may leave the other joint above its unbalanced value
(the Panda's joint 4). The Panda stays at about 14 N m on joint 2 whatever is added: its elbow
offset (0.0825 m) puts a load on joint 2 that neither these counterweights nor these springs
follow.
"""
    if not args.no_write:
        write_section("urdf_springs_compare", text)
    print(text)


if __name__ == "__main__":
    main()
