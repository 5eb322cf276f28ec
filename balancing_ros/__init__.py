"""balancing_ros: optimisation service for the balancing design of robot manipulators."""

from balancing_ros.blas_threads import use_one_thread

use_one_thread()

__version__ = "0.1.0"
