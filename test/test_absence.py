"""A campaign's optimiser node lost to the network: when it is back, when it takes runs again
(balancing_ros/cli/campaign/absence.py; no ROS)."""

from __future__ import annotations

from types import SimpleNamespace

from balancing_ros.cli.campaign.absence import (
    CANCEL_GOAL_TERMINATED,
    REJOIN_WAIT,
    Absence,
)


def goal(heard: float = 0.0, **fields: object) -> SimpleNamespace:
    values = {"handle": object(), "result": None, "rejected": False, "cancel_code": None}
    return SimpleNamespace(heard=heard, **{**values, **fields})


def test_a_node_that_left_the_graph_is_back_when_it_is_on_the_graph_again() -> None:
    absence = Absence(10.0, goal(heard=5.0), left_graph=True)
    assert not absence.back(11.0, None) and not absence.back(11.5, False)
    assert absence.back(12.0, True) and absence.back_at == 12.0
    assert absence.back(20.0, False)  # once back, back (the next loss is a new absence)


def test_a_silent_node_still_on_the_graph_is_back_when_it_is_heard_or_has_left_and_returned() -> (
    None
):
    silent = goal(heard=5.0)
    absence = Absence(10.0, silent)
    assert not absence.back(11.0, True)  # never left the graph: its being there says nothing
    silent.heard = 12.0  # feedback again
    assert absence.back(12.5, True)
    other = Absence(10.0, goal(heard=5.0))
    assert not other.back(11.0, False) and other.back(30.0, True)
    idle = Absence(10.0, None)
    assert not idle.back(11.0, True) and not idle.back(12.0, False) and idle.back(13.0, True)


def test_a_node_back_takes_runs_once_its_abandoned_goal_has_ended() -> None:
    running = goal(heard=12.0)
    absence = Absence(10.0, running)
    assert not absence.free(12.0)  # not back yet
    assert absence.back(12.0, True) and absence.running() and not absence.free(13.0)
    running.result = SimpleNamespace(status="cancelled")
    assert not absence.running() and absence.free(13.0)
    told = goal(heard=12.0)
    absence = Absence(10.0, told)
    absence.back(12.0, True)
    told.cancel_code = CANCEL_GOAL_TERMINATED  # ended while the node was out of reach
    assert absence.free(12.5)
    mute = Absence(10.0, goal(heard=12.0))
    mute.back(12.0, True)
    assert not mute.free(12.0 + REJOIN_WAIT - 0.1) and mute.free(12.0 + REJOIN_WAIT)
    assert Absence(1.0, goal(handle=None, result=SimpleNamespace())).back(2.0, None)
