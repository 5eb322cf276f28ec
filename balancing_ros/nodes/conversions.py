"""Fast conversions between numpy arrays and the array fields of ROS messages; reports."""

from __future__ import annotations

import array
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from balancing_interfaces.msg import GenerationReport
from builtin_interfaces.msg import Time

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


def generation_report(
    run: AcceptedRun, model: BalancingModel, info: GenerationInfo, stamp: Time
) -> GenerationReport:
    """The GenerationReport of one generation of an accepted run."""
    msg = GenerationReport()
    msg.header.stamp = stamp
    msg.run_id = run.run_id
    msg.model = run.config.model
    msg.case_id = run.config.effective_case
    msg.algorithm = run.config.algorithm
    msg.seed = run.seed
    msg.settings_hash = run.settings_hash
    msg.generation = int(info.generation)
    msg.evaluations = int(info.nfev)
    msg.best_fitness = float(info.fun)
    msg.mean_fitness = float(info.mean_fitness)
    msg.best_violation = float(info.violation)
    msg.best_parameters = float_array(info.x)
    msg.parameter_names = list(model.variable_names)
    msg.best_objectives = float_array(info.objectives)
    msg.objective_names = list(model.objective_names)
    for name, value in bound_fields(run.bound, msg.best_fitness).items():
        setattr(msg, name, value)
    return msg
