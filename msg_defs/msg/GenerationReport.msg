# The state of an optimisation run after one generation. Generation 0 is the initial population,
# so a run of N generations publishes N + 1 reports (with publish_every = k: the generations
# that are multiples of k, and always the last).
std_msgs/Header header
# The run's id, as in the Trigger reply of ~/start and in its RunResult.
string run_id
# Model name, one of the registered models (balancing_ros.models.MODELS).
string model
# The model's case (a model with one case reports 0).
uint8 case_id
string algorithm
# Seed of the run's random number generator (the drawn one when a negative seed was asked for).
uint64 seed
# Generation number: 0 for the initial population, then 1, 2, ...
uint32 generation
# Objective evaluations used so far, the initial population included (exact count).
uint64 evaluations
# Scalar fitness of the best design so far: its objective for a model with one objective, the
# fitness of the run's criterion and weights for a model with several.
float64 best_fitness
# Mean scalar fitness of the current population's finite values (NaN for methods without one).
float64 mean_fitness
# Total constraint violation of the best design, bounds included (0 when feasible).
float64 best_violation
# The best design so far, one value per name in parameter_names (units: DescribeModel).
float64[] best_parameters
string[] parameter_names
# All objective values of the best design, one per name in objective_names (units:
# DescribeModel).
float64[] best_objectives
string[] objective_names
# Hash of the run's whole configuration, fixed when the run was accepted (in every report).
string settings_hash
# That configuration as JSON (run options, evaluator, model settings); in the first report only.
string settings
# Distance to the limit as in RunResult (lower_bound, gap, lower_bound_source); NaN, NaN and
# empty while no bound is known (a run's bound is known from its first report or not at all).
float64 lower_bound
float64 gap
string lower_bound_source
