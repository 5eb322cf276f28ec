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
# GenerationReports this run published on ~/generation (a recorder checks its bag against it).
uint32 reports_published
