"""The balance part of ``balancing-report``: for a run whose model has a URDF, the torques per
balanced joint before and after, the added mass and inertia, the spring forces, and the torque
against joint angle (no ROS)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from balancing_ros.export.balanced_urdf import STEEL_DENSITY, model_springs, sphere_radius
from balancing_ros.export.runs import RunExport
from balancing_ros.export.torques import (
    BalancedArm,
    JointTorques,
    joint_torques,
    spring_tensions,
    unbalanced_design,
    worst_configuration,
)


@dataclass(frozen=True)
class Balance:
    """What the report shows of a run's balance: text lines and the torque figure."""

    lines: list[str]
    torques: list[JointTorques]


def _g(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.6g}"


def balance(export: RunExport, density: float = STEEL_DENSITY) -> Balance:
    """The balance of a run's design (per balanced joint, counterweights, springs)."""
    model, x = export.urdf_model, export.design
    torques = joint_torques(model, x)
    rows = [("joint", "max|tau| before", "after (N m)", "reduction", "of effort limit")]
    for t in torques:
        fraction = "-" if math.isnan(t.effort_fraction) else f"{100 * t.effort_fraction:.1f}%"
        reduction = "-" if math.isnan(t.reduction_percent) else f"{t.reduction_percent:.1f}%"
        rows.append((t.joint, _g(t.max_before), _g(t.max_after), reduction, fraction))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["balanced joints (over the grid and profile):"]
    lines += ["  " + "  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    weights = model.counterweight_values(x)
    total = sum(float(w["mass"]) for w in weights)
    lines.append(f"added mass       {_g(total)} kg")
    for w in weights:
        mass = float(w["mass"])
        radius = sphere_radius(mass, density)
        lines.append(
            f"  {w['name']}: {_g(mass)} kg on {w['link']} at {[round(v, 6) for v in w['xyz']]} m "
            f"(a sphere of r = {_g(radius)} m at {_g(density)} kg/m^3, own inertia "
            f"{_g(0.4 * mass * radius**2)} kg m^2, not in the model)"
        )
    worst = worst_configuration(model, x)
    balanced = export.describe(density)
    bare = RunExport(export.run_id, export.model, model, unbalanced_design(model, x)).describe()
    after = BalancedArm(balanced, model.gravity)
    before = BalancedArm(bare, model.gravity)
    joints, named = worst.angles(), tuple(model.balanced_joints)
    added = after.joint_inertias(joints, named) - before.joint_inertias(joints, named)
    where = ", ".join(
        f"{n} = {math.degrees(q):.4g} deg"
        for n, q in zip(named, worst.positions[: len(named)], strict=True)
    )
    lines.append(f"worst configuration  {where}")
    lines.append(
        "added inertia    "
        + ", ".join(f"{n} {_g(v)} kg m^2" for n, v in zip(named, added, strict=True))
        + " (joint-space, at the worst configuration)"
    )
    springs = model_springs(model, x)
    if springs:
        tensions = spring_tensions(after, springs, model)
        lines.append("spring forces    (tension over the grid)")
        lines += [
            f"  {s.name}: {_g(low)} .. {_g(high)} N"
            + (f" (max force {_g(s.max_force)} N)" if s.max_force is not None else "")
            for s, (low, high) in zip(springs, tensions, strict=True)
        ]
    return Balance(lines, torques)


def torque_figure(torques: list[JointTorques], title: str) -> Figure:
    """Per balanced joint its torque against its angle, before and after: the range over the
    other joints and the states at each angle, and the effort limit when it is in view."""
    fig = Figure(figsize=(5 * len(torques), 4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(torques), squeeze=False)).ravel()
    for ax, t in zip(axes, torques, strict=True):
        angles = np.unique(t.angles_deg)
        for values, label, color in ((t.before, "before", "0.55"), (t.after, "after", "C0")):
            low = np.array([values[t.angles_deg == a].min() for a in angles])
            high = np.array([values[t.angles_deg == a].max() for a in angles])
            ax.fill_between(angles, low, high, color=color, alpha=0.35, label=label)
            ax.plot(angles, low, color=color, linewidth=1)
            ax.plot(angles, high, color=color, linewidth=1)
        if t.effort_limit <= 1.5 * t.max_before:
            for sign in (1, -1):
                ax.axhline(sign * t.effort_limit, color="C3", linestyle="--", linewidth=1)
        ax.set_xlabel(f"{t.joint} (deg)")
        ax.set_ylabel(f"torque of {t.joint} (N m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    fig.suptitle(f"Torque against joint angle (its range over the rest), before and after: {title}")
    return fig
