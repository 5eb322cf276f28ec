"""Tools for load tests and benchmarks: load client processes and isolated ROS environments."""
