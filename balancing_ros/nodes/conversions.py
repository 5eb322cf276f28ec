"""Fast conversions between numpy arrays and the array fields of ROS messages; reports."""

from __future__ import annotations

import array
import copy
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from balancing_interfaces.msg import GenerationReport
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from balancing_ros.service.bounds import bound_fields

if TYPE_CHECKING:  # annotations only: the model node imports this module without the optimisers
    from balancing_ros.models import BalancingModel
    from balancing_ros.nodes.accepted_run import AcceptedRun
    from balancing_ros.optimizers import GenerationInfo


def float_array(values: np.ndarray | Iterable[float]) -> array.array:
    """A float64[] message field from an array of any shape (row-major), without a Python loop."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def uint_array(values: Iterable[int]) -> array.array:
    """A uint32[] message field."""
    return array.array("I", [int(v) for v in values])


def to_numpy(field: object) -> np.ndarray:
    """A float64[] message field as a numpy array (a copy, safe to keep)."""
    if isinstance(field, array.array) and field.typecode == "d":
        return np.frombuffer(field, dtype=np.float64).copy()
    return np.asarray(field, dtype=np.float64)


class ReportMaker:
    """The GenerationReports of one accepted run: the fields that stay for the whole run are set
    once, on a template that each report starts as a copy of (a report is made per generation;
    building every field anew cost the run about as much as serializing it)."""

    def __init__(self, run: AcceptedRun, model: BalancingModel) -> None:
        self._run = run
        self._template = GenerationReport(
            run_id=run.run_id,
            model=run.config.model,
            case_id=run.config.effective_case,
            algorithm=run.config.algorithm,
            seed=run.seed,
            settings_hash=run.settings_hash,
            parameter_names=list(model.variable_names),
            objective_names=list(model.objective_names),
            **bound_fields(None, math.nan),
        )

    def __call__(self, info: GenerationInfo, stamp: Time) -> GenerationReport:
        msg = copy.copy(self._template)
        msg.header = Header(stamp=stamp)
        msg.generation = int(info.generation)
        msg.evaluations = int(info.nfev)
        msg.best_fitness = float(info.fun)
        msg.mean_fitness = float(info.mean_fitness)
        msg.best_violation = float(info.violation)
        msg.best_parameters = float_array(info.x)
        msg.best_objectives = float_array(info.objectives)
        if self._run.bound is not None:
            for name, value in bound_fields(self._run.bound, msg.best_fitness).items():
                setattr(msg, name, value)
        return msg


def generation_report(
    run: AcceptedRun, model: BalancingModel, info: GenerationInfo, stamp: Time
) -> GenerationReport:
    """The GenerationReport of one generation of an accepted run (``ReportMaker`` for many)."""
    return ReportMaker(run, model)(info, stamp)
