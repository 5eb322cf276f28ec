"""The shared options (balancing_ros.cli.args) mean the same in every command; no ROS."""

from __future__ import annotations

import json
import os

import pytest

from balancing_ros.cli import launch, replay, run
from balancing_ros.cli.args import join_graph
from balancing_ros.cli.campaign import cli as campaign

PARSERS = {
    "balancing-run": run.parse_args,
    "balancing-campaign": lambda argv: campaign.parse_args(["spec.yaml", *argv]),
    "balancing-launch": launch.parse_args,
    "balancing-replay": lambda argv: replay._parser().parse_args(["bag", *argv]),
}
LAUNCHING = ("balancing-run", "balancing-campaign")


@pytest.mark.parametrize("command", LAUNCHING)
def test_launch_takes_an_optional_count_of_optimiser_nodes(command: str) -> None:
    parse = PARSERS[command]
    assert parse([]).launch is None
    assert parse(["--launch"]).launch == 1
    assert parse(["--launch", "3"]).launch == 3


@pytest.mark.parametrize("command", LAUNCHING)
def test_launch_refuses_a_count_below_one(command: str, capsys) -> None:
    with pytest.raises(SystemExit) as raised:
        PARSERS[command](["--launch", "0"])
    assert raised.value.code == 2
    assert "at least 1 node" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["balancing-run", "balancing-campaign", "balancing-launch"])
def test_output_dir_is_the_folder_the_command_writes(command: str) -> None:
    assert str(PARSERS[command](["--output-dir", "out"]).output_dir) == "out"


@pytest.mark.parametrize("command", list(PARSERS))
def test_domain_and_network_mean_the_graph_of_the_command(command: str, monkeypatch) -> None:
    parsed = PARSERS[command](["--domain", "7", "--network"])
    assert (parsed.domain, parsed.network) == (7, True)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    join_graph(parsed)
    assert os.environ["ROS_DOMAIN_ID"] == "7"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    default = PARSERS[command]([])
    assert (default.domain, default.network) == (None, False)


def test_a_domain_out_of_range_is_refused(monkeypatch) -> None:
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    with pytest.raises(ValueError, match="outside 0-232"):
        join_graph(run.parse_args(["--domain", "300"]))
    assert "ROS_DOMAIN_ID" not in os.environ


def test_a_run_goal_is_the_nodes_run_parameters_with_the_command_lines_over_them() -> None:
    node = {"model": "apr20", "case_id": 2, "algorithm": "tlbo", "population_size": 50,
            "generations": 100, "max_evaluations": 0, "seed": 1, "weights": [0.5, 0.5],
            "wall_time_limit": 0.0, "criterion": "weighted_sum"}  # fmt: skip
    goal = run.goal_from(node, {"seed": 7, "algorithm": "de", "min_subscribers": 2})
    assert (goal.model, goal.case_id, goal.algorithm, goal.seed) == ("apr20", 2, "de", 7)
    assert (goal.population_size, goal.generations, goal.max_evaluations) == (50, 100, 0)
    assert list(goal.weights) == [0.5, 0.5] and goal.criterion == "weighted_sum"
    assert json.loads(goal.parameters) == {"min_subscribers": 2}  # for this goal only
    assert run.goal_from(node, {}).parameters == ""
    assert run.goal_from(node, {"model": "puma560"}).case_id == 0  # the node picks its case
    assert run.goal_from(node, {"model": "puma560", "case_id": 1}).case_id == 1
