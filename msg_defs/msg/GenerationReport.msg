# The state of an optimisation run after one generation.
std_msgs/Header header
string run_id
# Model name: "apr20" or "puma560".
string model
# APR 20 case 1-3; 0 for models without cases.
uint8 case_id
string algorithm
# Seed of the run's random number generator.
uint64 seed
# Generation number, starting at 1.
uint32 generation
# Objective evaluations used so far (exact count).
uint64 evaluations
# Scalar fitness of the best design so far (APR 20: fav in N).
float64 best_fitness
# Mean scalar fitness of the current population.
float64 mean_fitness
# Total constraint violation of the best design (0 when feasible).
float64 best_violation
float64[] best_parameters
string[] parameter_names
# All objective values of the best design (PUMA-560: f1..f4).
float64[] best_objectives
string[] objective_names
# Hash of the run's whole configuration, fixed when the run was accepted (in every report).
string settings_hash
# That configuration as JSON (run options, evaluator, model settings); in the first report only.
string settings
