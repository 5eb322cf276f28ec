"""An optimiser node lost to the network (left the graph or stopped answering, its process not
known to have exited): when it counts as back, and when it may take runs again.

Its run was re-sent to another node; the goal it had (the abandoned goal) may still be running
there. When the node is back (its goal heard from again, or the node back on the graph after
leaving it) the campaign cancels that goal, and gives the node runs again once the goal has
ended: its result came, or the node's reply to the cancel says the goal is over or unknown, or
``REJOIN_WAIT`` seconds have passed since it came back. No ROS here: the goal is any object
with ``heard``, ``handle``, ``result``, ``rejected`` and ``cancel_code`` (ros_client.GoalRun).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: action_msgs/srv/CancelGoal return codes saying the goal is no longer running there
CANCEL_UNKNOWN_GOAL, CANCEL_GOAL_TERMINATED = 2, 3
#: Seconds after a node's return before it takes runs even without word of its abandoned goal
REJOIN_WAIT = 30.0


@dataclass
class Absence:
    """A lost node since ``since`` (monotonic s), with the goal it had (None: it was idle)."""

    since: float
    goal: Any | None
    left_graph: bool = False
    back_at: float | None = None

    def back(self, now: float, in_graph: bool | None) -> bool:
        """True once the node is back (checked each loop; ``in_graph``: None when not looked)."""
        if self.back_at is not None:
            return True
        goal = self.goal
        heard = goal is not None and (goal.result is not None or goal.heard > self.since)
        if in_graph is False:
            self.left_graph = True
        if heard or (in_graph is True and self.left_graph):
            self.back_at = now
            return True
        return False

    def running(self) -> bool:
        """True while the abandoned goal may still run on the node (it is to be cancelled)."""
        goal = self.goal
        return (
            goal is not None
            and goal.handle is not None
            and goal.result is None
            and not goal.rejected
            and goal.cancel_code not in (CANCEL_UNKNOWN_GOAL, CANCEL_GOAL_TERMINATED)
        )

    def free(self, now: float) -> bool:
        """True when the node, back, may take runs again."""
        if self.back_at is None:
            return False
        return not self.running() or now - self.back_at >= REJOIN_WAIT
