"""Old home of ``OptimizerClient`` (kept for callers): it lives in ``balancing_ros.cli.client``."""

from balancing_ros.cli.client import OptimizerClient

__all__ = ["OptimizerClient"]
