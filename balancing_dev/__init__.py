"""Development support shared by test/ and bench/ (not installed): ROS test environments,
processes, waits, run and bag helpers, load clients, the shared toy model, URDF fixtures."""
