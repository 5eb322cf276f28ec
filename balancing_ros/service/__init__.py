"""ROS-free adapters the nodes call: model requests -> model calls, run configurations -> runs."""
