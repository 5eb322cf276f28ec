# The outcome of one optimisation run.
string STATUS_SUCCEEDED=succeeded
string STATUS_CANCELLED=cancelled
string STATUS_FAILED=failed

std_msgs/Header header
string run_id
string model
uint8 case_id
string algorithm
uint64 seed
# One of the STATUS_* constants.
string status
string message
float64 best_fitness
float64 best_violation
float64[] best_parameters
string[] parameter_names
float64[] best_objectives
string[] objective_names
# Objective evaluations used (exact count).
uint64 evaluations
uint32 generations
# Wall time of the optimisation in seconds.
float64 wall_time
# The Pareto front of a multi-objective run (algorithms pareto and nsga2; empty otherwise):
# front_size feasible non-dominated designs, row-major front_size x len(parameter_names) in
# front_parameters and front_size x len(objective_names) in front_objectives; its hypervolume
# (objectives divided by front_reference_point, against (1, ..., 1); NaN without a front).
uint32 front_size
float64[] front_parameters
float64[] front_objectives
float64 front_hypervolume
float64[] front_reference_point
