"""Running a campaign through ``balancing-campaign --launch N`` from a benchmark script."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import yaml

BIN = Path(sys.executable).parent


def run_campaign(
    document: dict, nodes: int, folder: Path, timeout: float = 7200.0
) -> tuple[list[dict[str, str]], float]:
    """Write the campaign file, run it on ``nodes`` launched optimiser nodes; its rows (by run)
    and the seconds the runs took (from the first goal to the last row, start-up excluded)."""
    folder.mkdir(parents=True, exist_ok=True)
    spec = folder / "spec.yaml"
    spec.write_text(yaml.safe_dump(document, sort_keys=False))
    out = folder / "out"
    command = [str(BIN / "balancing-campaign"), str(spec), "--launch", str(nodes),
               "--output-dir", str(out)]  # fmt: skip
    proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    (folder / "campaign.log").write_text(proc.stdout + proc.stderr)
    timing = re.search(r"^(\d+) runs in ([0-9.]+) s on", proc.stdout, re.MULTILINE)
    if proc.returncode not in (0, 1) or timing is None:
        raise RuntimeError(
            f"balancing-campaign exited with {proc.returncode}:\n{proc.stdout}{proc.stderr}"
        )
    with (out / "campaign.csv").open(newline="") as stream:
        rows = sorted(csv.DictReader(stream), key=lambda r: r["run"])
    return rows, float(timing.group(2))


def bag_history(bag: str) -> tuple[list[int], list[float], list[float]]:
    """Evaluations, best fitness and best violation of every generation report in a run's bag."""
    from balancing_ros.bag import read_runs

    if not bag:
        return [], [], []
    (run,) = read_runs(bag)
    reports = sorted(run.generations, key=lambda r: r.generation)
    return (
        [int(r.evaluations) for r in reports],
        [float(r.best_fitness) for r in reports],
        [float(r.best_violation) for r in reports],
    )
