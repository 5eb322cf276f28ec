"""UR5 with springs: design-point evaluations per second beside the counterweight-only model on
the same grid, in one run (interleaved repeats, medians).

UR5, shoulder_lift_joint and elbow_joint balanced over [-180, 0] x [-180, 180] degrees at 5
degrees; the trapezoidal profile (1 rad/s, 2 rad/s^2 per joint: 16 states, 43,216 points) and
statics (2,701 points). Models: two counterweights (4 variables); two springs with free ends
and stiffness (6 variables); both (10 variables). A design-point evaluation is one design at
one point (grid point and state) of the model. Target: >= 2e7 for the springs at 43,216 points.

Run: ``python bench/urdf_springs_speed.py [--population 1000] [--repeats 5] [--no-write]``;
writes the ``urdf_springs_speed`` section of docs/results.md. One BLAS thread.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from balancing_dev.results_md import write_section
from balancing_dev.urdf_models import ur5_model, ur5_springs

TARGET = 2e7


def models(profile: bool) -> dict[str, object]:
    motion = {"max_speed": [1.0, 1.0], "max_acceleration": [2.0, 2.0]} if profile else {}
    common = {"step_deg": 5.0, "payload_mass": 0.0, **motion}
    return {
        "counterweights": ur5_model(**common),
        "springs": ur5_model(counterweights=[], springs=ur5_springs(), **common),
        "both": ur5_model(springs=ur5_springs(), **common),
    }


def timed_rates(built: dict, population: int, repeats: int) -> dict[str, float]:
    """Median design-point evaluations per second of each model (interleaved repeats)."""
    rng = np.random.default_rng(0)
    designs = {
        name: rng.uniform(m.lower_bounds, m.upper_bounds, (population, m.n_variables))
        for name, m in built.items()
    }
    times: dict[str, list[float]] = {name: [] for name in built}
    for _ in range(repeats):
        for name, model in built.items():
            start = time.perf_counter()
            model.evaluate(designs[name])
            times[name].append(time.perf_counter() - start)
    return {
        name: population * built[name].n_points / float(np.median(t)) for name, t in times.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    rows, met = [], False
    for profile in (True, False):
        started = time.perf_counter()
        built = models(profile)
        setup = time.perf_counter() - started
        rates = timed_rates(built, args.population, args.repeats)
        for name, rate in rates.items():
            model = built[name]
            rows.append(
                f"| {'trapezoidal' if profile else 'statics'} | {model.n_points:,} | {name} | "
                f"{model.n_variables} | {rate:,.3g} | {rate / model.n_points:,.0f} | "
                f"{rate / rates['counterweights']:.2f} |"
            )
            print(rows[-1], flush=True)
            if profile and name == "springs":
                met = rate >= TARGET
        print(f"set-up of the three models: {setup:.2f} s", flush=True)
    table = "\n".join(rows)
    text = f"""## UR5 with springs: evaluation speed

Written by `python bench/urdf_springs_speed.py` (numpy {np.__version__}, one BLAS thread,
{args.population} random designs, median of {args.repeats} interleaved repeats, on a machine
shared with other work). UR5, shoulder_lift_joint and elbow_joint over [-180, 0] x [-180, 180]
degrees at 5 degrees (2,701 grid points); the trapezoidal profile at 1 rad/s and 2 rad/s^2 per
joint has 16 states (43,216 points). Springs: shoulder to upper arm and upper arm to forearm,
stiffness and both ends free. A design-point evaluation is one design at one point of the model.

| profile | points | model | variables | design-point evaluations/s | designs/s | / counterweights |
|---|---|---|---|---|---|---|
{table}

Target >= {TARGET:.0e} design-point evaluations/s for the springs at 43,216 points:
**{"met" if met else "missed"}**.
"""
    if not args.no_write:
        write_section("urdf_springs_speed", text)
    print(text)


if __name__ == "__main__":
    main()
