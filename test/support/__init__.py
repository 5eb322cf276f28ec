"""Test support (not installed): ROS test environments, load clients, a shared toy model."""
