"""What a run will need in memory, estimated before it starts, and what the machine has.

The estimate is deliberately an upper bound of the large arrays only: the population and its
copies, the evaluation work of one chunk of designs, and the arrays of a method that grow with
the square of the population (DE's duplicate lookup, NSGA-II's domination matrix).
"""

from __future__ import annotations

import resource
from dataclasses import dataclass
from pathlib import Path

FLOAT = 8
POPULATION_COPIES = 12
"""Arrays of population size a generation holds at once (designs, trials, fitness, copies)."""
CHUNK_POINT_EVALUATIONS = 2_000_000
"""Designs x points evaluated in one chunk (see ``interruptible.InterruptibleModel``)."""
MIN_CHUNK = 64
"""Fewest designs in a chunk."""
WORK_ARRAYS = 24
"""Float arrays of (chunk designs x points) a model's evaluation holds at once."""


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a run needs (``need``) and what it is made of (name -> bytes)."""

    need: int
    parts: dict[str, int]


def estimate_run_memory(
    method: str, population_size: int, n_variables: int, n_objectives: int, n_points: int
) -> MemoryEstimate:
    """Upper bound of the memory a run of ``method`` needs, in bytes."""
    p, m, k = int(population_size), int(n_variables), int(n_objectives)
    per_design = (m + k + 2) * FLOAT
    chunk_designs = min(p, max(MIN_CHUNK, CHUNK_POINT_EVALUATIONS // max(1, n_points)))
    parts = {
        "population": p * per_design * POPULATION_COPIES,
        "evaluation": chunk_designs * max(1, n_points) * WORK_ARRAYS * FLOAT,
    }
    if method == "de":
        parts["duplicate lookup"] = p * 2 * p * m  # booleans: population x store x variables
    if method == "nsga2":
        parts["domination matrix"] = (2 * p) ** 2 * (2 * k + 1) * FLOAT
    if method == "hybrid":
        parts["polish loads"] = (m + 1) * max(1, n_points) * 6 * FLOAT * 4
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
    method: str, population_size: int, n_variables: int, n_objectives: int, n_points: int
) -> MemoryEstimate:
    """The estimate; ValueError (with the estimate) when it exceeds the memory available."""
    estimate = estimate_run_memory(method, population_size, n_variables, n_objectives, n_points)
    available = available_memory()
    if available is not None and estimate.need > available:
        largest = max(estimate.parts, key=lambda part: estimate.parts[part])
        raise ValueError(
            f"the run would need about {gib(estimate.need)} of memory ({method}, population "
            f"{population_size}, {n_variables} variables, {n_points} points; {largest}: "
            f"{gib(estimate.parts[largest])}), more than the {gib(available)} available; "
            "use a smaller population_size"
        )
    return estimate
