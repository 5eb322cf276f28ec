# Parameters of the balancing nodes: the papers' settings. Pass with
#   --ros-args --params-file config/balancing.yaml   (balancing-launch does this by default)
balancing_model:
  ros__parameters:
    apr20:
      grid: 0                 # 0: the paper's 4 workspace corners; n >= 2: an n x n grid
      constraints: deflection # spring deflection limits 0 <= delta_i <= tm_i; or none
    puma560:
      step_deg: 20.0          # joint-angle grid step (the paper's GA)
      variant: exact          # or koski1990 (literature reproduction)
      engine: auto            # objective kernel: numba when installed, else numpy; or numpy, numba
    max_designs: 100000
    max_load_values: 20000000

balancing_optimizer:
  ros__parameters:
    model: apr20
    case_id: 1
    algorithm: tlbo
    population_size: 50
    generations: 100          # 50 x 100 x 2 = 10,000 evaluations, as in the paper
    max_evaluations: 10000    # the paper's budget (the initial population counts too)
    seed: 1
    weights: [0.25, 0.25, 0.25, 0.25]
    criterion: weighted_sum
    evaluator: local          # or remote: evaluate on the model_nodes
    model_nodes: ["/balancing_model"]
    remote_timeout: 10.0
    publish_every: 1

balancing_recorder:
  ros__parameters:
    output_dir: bags
    storage: mcap
