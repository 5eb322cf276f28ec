# The outcome of one optimisation run, published once at its end (transient-local).
string STATUS_SUCCEEDED=succeeded
string STATUS_CANCELLED=cancelled
string STATUS_FAILED=failed
# Why the run was refused or failed (0 when it succeeded or was cancelled); clients decide on
# this, not on message. balancing_ros.service.refusals.ErrorCode holds the same values.
uint8 ERROR_NONE=0
# The goal or the node's run parameters are malformed or outside the accepted ranges.
uint8 ERROR_INVALID_REQUEST=1
# A run is going on this node: active_run_id names it.
uint8 ERROR_BUSY=2
# Above a size limit (the memory estimate of the method, a grid, a batch).
uint8 ERROR_TOO_LARGE=3
# The model cannot be built yet (not configured, waiting for its input) or no model node answers.
uint8 ERROR_MODEL_UNAVAILABLE=4
# A model node evaluates another model than the run's settings name (its fingerprint differs).
uint8 ERROR_MODEL_MISMATCH=5
# The run was accepted and then failed (an evaluation error, memory, a lost model node).
uint8 ERROR_RUN_FAILED=6

std_msgs/Header header
string run_id
# Model name, one of the registered models (balancing_ros.models.MODELS).
string model
# The model's case (a model with one case reports 0).
uint8 case_id
string algorithm
# Seed of the run (the drawn one when a negative seed was asked for): same seed, same result.
uint64 seed
# One of the STATUS_* constants.
string status
# Why the run ended: the optimiser's stop reason, "cancelled on request", or what failed or
# was refused (for people: clients decide on status and error_code).
string message
# One of the ERROR_* constants.
uint8 error_code
# With ERROR_BUSY: the run that holds the node (empty otherwise).
string active_run_id
# The best design found and its values. A run that failed before any result has NaN
# best_fitness and best_violation and empty best_parameters and best_objectives.
float64 best_fitness
float64 best_violation
float64[] best_parameters
string[] parameter_names
float64[] best_objectives
string[] objective_names
# Objective evaluations used, the initial population included (exact count).
uint64 evaluations
# Generations run after the initial population: the number of the last GenerationReport.
uint32 generations
# Wall time of the optimisation in seconds.
float64 wall_time
# Hash of the run's whole configuration, fixed when the run was accepted.
string settings_hash
# That configuration as JSON: run options, evaluator, publish_every and the model's settings.
string settings
# GenerationReports this run published on ~/generation (a recorder checks its bag against it).
uint32 reports_published
# The Pareto front of a multi-objective run (algorithms pareto and nsga2; empty otherwise):
# front_size feasible non-dominated designs, row-major front_size x len(parameter_names) in
# front_parameters and front_size x len(objective_names) in front_objectives; its hypervolume
# (objectives divided by front_reference_point, against (1, ..., 1); NaN without a front).
uint32 front_size
float64[] front_parameters
float64[] front_objectives
float64 front_hypervolume
float64[] front_reference_point
# Distance to the limit: a proven lower bound of the scalar fitness over the whole design space
# (bounds and constraints included), NaN where none is known; gap = (best_fitness - lower_bound)
# / max(|best_fitness|, 1e-12), 0 at a proven optimum, NaN without a bound. lower_bound_source
# says what proved it ("lp": the exact optimum of a linear programme; "relaxation": a convex
# relaxation; "zero": the fitness cannot be negative), empty without a bound.
float64 lower_bound
float64 gap
string lower_bound_source
