"""The optimised design written back into the robot (no ROS): a balanced URDF with its springs'
YAML (``balanced_urdf``), the torques before and after and the worst configuration
(``torques``), a recorded run's design (``runs``), the model node's reply (``description``) and
what the optimiser shows of a design (``scene``). This package module stays light: the model
settings take the default density from it."""

STEEL_DENSITY = 7850.0
"""kg/m^3: the default density of the spheres that show the counterweights."""
