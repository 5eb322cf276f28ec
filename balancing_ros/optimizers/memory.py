"""What a run will need in memory, estimated before it starts, and what the machine has.

The estimate is an upper bound of the large arrays: the population and its copies, the
evaluation work of one chunk of designs (with its loads), and what each method allocates on top
(``MethodSpec.memory``, declared in the method's module: pymoo's individuals and pairwise
duplicate distances, DE's duplicate lookup, the Pareto archive and its front, a polish's
Jacobian). A run above the memory available is refused (``RunTooLarge``) before it allocates
anything; a test checks the estimate against what small runs of every method allocate.
"""

from __future__ import annotations

import resource
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from balancing_ros.optimizers.registry import REGISTRY
from balancing_ros.optimizers.settings import RunShape
from balancing_ros.service.refusals import ErrorCode, Refused

if TYPE_CHECKING:
    from balancing_ros.models.base import BalancingModel
    from balancing_ros.optimizers.settings import RunSettings

FLOAT = 8
POPULATION_COPIES = 12
"""Arrays of population size a generation holds at once (designs, trials, fitness, copies)."""
CHUNK_POINT_EVALUATIONS = 2_000_000
"""Designs x points evaluated in one chunk (see ``interruptible.InterruptibleModel``)."""
MIN_CHUNK = 64
"""Fewest designs in a chunk."""
WORK_ARRAYS = 24
"""Float arrays of (chunk designs x points) a model's evaluation holds at once."""


class RunTooLarge(Refused, ValueError):
    """A run refused before it starts: its memory estimate exceeds what is available
    (code ``TOO_LARGE``; a ValueError, as every refused run configuration)."""

    def __init__(self, message: str) -> None:
        super().__init__(ErrorCode.TOO_LARGE, message)


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a run needs (``need``) and what it is made of (name -> bytes)."""

    need: int
    parts: dict[str, int]


def estimate_run_memory(
    method: str,
    population_size: int,
    n_variables: int,
    n_objectives: int,
    n_points: int,
    *,
    n_loads: int = 1,
    generations: int | None = None,
    max_evaluations: int | None = None,
    options: Mapping[str, Any] | None = None,
) -> MemoryEstimate:
    """Upper bound of the memory a run of ``method`` needs, in bytes.

    n_loads: load components per point; generations and max_evaluations: the budget (neither:
    the method's default generations); options: the method's options (None: its defaults).
    """
    spec = REGISTRY[method]
    if generations is None and max_evaluations is None:
        generations = spec.default_generations
    shape = RunShape(
        population=int(population_size),
        variables=int(n_variables),
        objectives=int(n_objectives),
        points=max(1, int(n_points)),
        loads=max(1, int(n_loads)),
        generations=generations,
        max_evaluations=max_evaluations,
        options={**spec.options, **(options or {})},
    )
    p, m, k = shape.population, shape.variables, shape.objectives
    chunk_designs = min(p, max(MIN_CHUNK, CHUNK_POINT_EVALUATIONS // shape.points))
    parts = {
        "population": p * (m + k + 2) * FLOAT * POPULATION_COPIES,
        "evaluation": chunk_designs * shape.points * (WORK_ARRAYS + shape.loads) * FLOAT,
    }
    if spec.memory is not None:
        parts |= spec.memory(shape)
    return MemoryEstimate(sum(parts.values()), parts)


def available_memory() -> int | None:
    """Bytes this process can still allocate: the machine's available memory, capped by the
    process's address-space limit; None when neither is known."""
    limits = []
    meminfo = _meminfo()
    if "MemAvailable" in meminfo:
        limits.append(meminfo["MemAvailable"])
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        used = _status().get("VmSize", 0)
        limits.append(max(0, soft - used))
    return min(limits) if limits else None


def _kib_fields(path: Path) -> dict[str, int]:
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return {}
    values = {}
    for line in lines:
        name, _, rest = line.partition(":")
        words = rest.split()
        if len(words) == 2 and words[1] == "kB" and words[0].isdigit():
            values[name] = int(words[0]) * 1024
    return values


def _meminfo() -> dict[str, int]:
    return _kib_fields(Path("/proc/meminfo"))


def _status() -> dict[str, int]:
    return _kib_fields(Path("/proc/self/status"))


def gib(n_bytes: float) -> str:
    return f"{n_bytes / 2**30:.3g} GiB"


def check_memory(
    method: str,
    population_size: int,
    n_variables: int,
    n_objectives: int,
    n_points: int,
    **budget: Any,
) -> MemoryEstimate:
    """The estimate (``estimate_run_memory``, with its keyword arguments ``budget``); raises
    ``RunTooLarge`` with the estimate when it exceeds the memory available."""
    estimate = estimate_run_memory(
        method, population_size, n_variables, n_objectives, n_points, **budget
    )
    available = available_memory()
    if available is not None and estimate.need > available:
        largest = max(estimate.parts, key=lambda part: estimate.parts[part])
        raise RunTooLarge(
            f"the run would need about {gib(estimate.need)} of memory ({method}, population "
            f"{population_size}, {n_variables} variables, {n_points} points; {largest}: "
            f"{gib(estimate.parts[largest])}), more than the {gib(available)} available; "
            "use a smaller population_size"
        )
    return estimate


def _arguments(
    settings: RunSettings, model: BalancingModel
) -> tuple[tuple[Any, ...], dict[str, Any]]:
    return (
        settings.method,
        settings.population_size,
        model.n_variables,
        model.n_objectives,
        model.n_points,
    ), {
        "n_loads": len(model.load_names),
        "generations": settings.generations,
        "max_evaluations": settings.max_evaluations,
        "options": settings.options,
    }


def estimate_for(settings: RunSettings, model: BalancingModel) -> MemoryEstimate:
    """``estimate_run_memory`` of validated run settings on a model."""
    args, kwargs = _arguments(settings, model)
    return estimate_run_memory(*args, **kwargs)


def check_run_memory(settings: RunSettings, model: BalancingModel) -> MemoryEstimate:
    """``check_memory`` of validated run settings on a model."""
    args, kwargs = _arguments(settings, model)
    return check_memory(*args, **kwargs)
