"""balancing_ros: optimisation service for the balancing design of robot manipulators."""

__version__ = "0.1.0"
