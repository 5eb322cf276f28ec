"""A recorded run's design written into its robot's URDF (no ROS).

``run_export(run)`` rebuilds the run's model from the settings in its result
(``service.model_identity.model_from_settings``: the same model, or a refusal saying which
input changed) and takes its best design; ``write_balanced(bag, out)`` is the Python function
of ``balancing-report BAG --urdf OUT``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from balancing_ros.bag import BagError, Run, read_runs
from balancing_ros.export.balanced_urdf import (
    STEEL_DENSITY,
    BalancedDescription,
    ExportError,
    NoDescription,
    describe_design,
    design_vector,
    export_model,
    write_description,
)
from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.urdf import UrdfModel
from balancing_ros.service.model_identity import model_from_settings
from balancing_ros.service.refusals import ErrorCode
from balancing_ros.service.runs import STATUS_FAILED


@dataclass(frozen=True)
class RunExport:
    """A run's model (as the run had it), its URDF form, and the design to write (n_variables,)."""

    run_id: str
    model: BalancingModel
    urdf_model: UrdfModel
    design: np.ndarray

    def describe(self, density: float = STEEL_DENSITY) -> BalancedDescription:
        label = f"run {self.run_id}, design " + ", ".join(
            f"{name} = {value:.10g}"
            for name, value in zip(self.model.variable_names, self.design, strict=True)
        )
        label = label.replace("--", "- -")  # not allowed in an XML comment
        return describe_design(self.urdf_model, self.design, density, label)


def run_export(run: Run, design: Sequence[float] | None = None) -> RunExport:
    """The run's model and its best design (or ``design``); ExportError for a run without a
    result, a failed run, a model that cannot be rebuilt or has no URDF, a wrong design."""
    result = run.result
    if result is None:
        raise ExportError(f"run {run.run_id!r} has no result in the bag: it did not finish")
    if result.status == STATUS_FAILED:
        raise ExportError(
            f"run {run.run_id!r} failed ({result.message}): it has no design to write",
            ErrorCode.RUN_FAILED,
        )
    if not result.settings:
        raise NoDescription(
            f"run {run.run_id!r} records no settings: its model cannot be rebuilt to write a URDF"
        )
    try:
        model = model_from_settings(result.settings)
    except (ModelInputError, ValueError) as exc:  # ValueError: settings that are not JSON
        raise ExportError(f"run {run.run_id!r}: cannot rebuild its model: {exc}") from None
    urdf_model = export_model(model)
    chosen = result.best_parameters if design is None else design
    return RunExport(run.run_id, model, urdf_model, design_vector(model, chosen))


def bag_run(bag: Path | str, run_id: str | None = None) -> Run:
    """The run of a bag (the one named, or the bag's only run); ExportError otherwise."""
    try:
        runs = [r for r in read_runs(bag) if r.last is not None]
    except BagError as exc:
        raise ExportError(str(exc)) from None
    chosen = [r for r in runs if run_id is None or r.run_id == run_id]
    if len(chosen) != 1:
        ids = ", ".join(r.run_id for r in runs) or "none"
        which = f"no run {run_id!r}" if run_id is not None else f"{len(runs)} runs"
        raise ExportError(f"{bag}: {which} (runs: {ids}); name one run")
    return chosen[0]


def write_balanced(
    bag: Path | str,
    out: Path | str,
    design: Sequence[float] | None = None,
    density: float = STEEL_DENSITY,
    run_id: str | None = None,
) -> list[Path]:
    """Write a bag's run with its best design (or ``design``) built in: ``out`` (URDF) and,
    with springs, ``<out>.springs.yaml``. Returns the files written; raises ExportError and
    leaves nothing written when it cannot."""
    export = run_export(bag_run(bag, run_id), design)
    return write_description(export.describe(density), out)
