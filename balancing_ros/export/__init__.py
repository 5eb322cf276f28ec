"""The optimised design written back into the robot (no ROS): a balanced URDF with its springs'
YAML (``balanced_urdf``), the torques before and after and the worst configuration
(``torques``)."""
