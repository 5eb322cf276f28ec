"""Old home of ``OptimizerClient`` (kept for callers): it lives in ``balancing_ros.cli.client``."""

from balancing_ros.cli.client import GONE_AFTER, OptimizerClient, OptimizerGone

__all__ = ["GONE_AFTER", "OptimizerClient", "OptimizerGone"]
