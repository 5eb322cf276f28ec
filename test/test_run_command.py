"""``balancing-run --in-process``: the params file's run and model settings, no ROS."""

from __future__ import annotations

import subprocess

import pytest
from conftest import entry_point

from balancing_ros.models import get_model
from balancing_ros.optimizers import minimize

PARAMS = """\
balancing_model:
  ros__parameters:
    apr20:
      grid: 9                 # the model node's: not the optimiser's
balancing_optimizer:
  ros__parameters:
    model: apr20
    case_id: 2
    algorithm: tlbo
    population_size: 10
    generations: 3
    seed: 5
    apr20:
      grid: 4
      params:
        m8: 6.0
"""


def run_in_process(tmp_path, *args: str) -> dict[str, str]:
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS)
    done = subprocess.run(
        [entry_point("balancing-run"), "--in-process", "--params-file", str(params), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return dict(line.split(None, 1) for line in done.stdout.splitlines() if " " in line.strip())


def test_in_process_runs_take_the_optimisers_model_settings(tmp_path) -> None:
    lines = run_in_process(tmp_path)
    assert lines["status"].startswith("succeeded")
    assert lines["model"].startswith("apr20 case 2, tlbo, seed 5")
    best = float(lines["best"].split()[0])
    model = get_model("apr20", case=2, grid=4, params=get_model("apr20").params.for_case(2, m8=6.0))
    expected = minimize(model, "tlbo", seed=5, population_size=10, generations=3)
    assert best == pytest.approx(expected.fun, rel=1e-5)
    default = minimize(
        get_model("apr20", case=2), "tlbo", seed=5, population_size=10, generations=3
    )
    assert best != pytest.approx(default.fun, rel=1e-5)


def test_in_process_command_line_options_override_the_file(tmp_path) -> None:
    lines = run_in_process(tmp_path, "--seed", "6", "--generations", "2")
    assert lines["model"].startswith("apr20 case 2, tlbo, seed 6")
    assert lines["budget"].startswith("50 evaluations, 2 generations")


def test_in_process_refuses_a_bad_model_setting(tmp_path) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text(PARAMS.replace("grid: 4", "grid: fine"))
    done = subprocess.run(
        [entry_point("balancing-run"), "--in-process", "--params-file", str(params)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "apr20.grid must be an integer" in done.stderr
