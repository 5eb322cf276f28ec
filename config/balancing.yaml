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
    # urdf: any arm from its URDF (docs/urdf_model.md; examples: config/urdf_puma560.yaml,
    # config/urdf_pendulum_spring.yaml). Not configured until file, description or
    # description_topic is set. Springs, one entry per spring (a list left out: its default;
    # an empty list in a params file has no type for ROS, so leave it out):
    # urdf:
    #   spring_names: [s1]                       # default s1, s2, ...
    #   spring_links_a: [base_link]              # end A's link (the root link: the fixed base)
    #   spring_links_b: [upper_arm]              # end B's link
    #   spring_origins_a: [0.0, 0.0, 0.0]        # 3 per spring, m, link A's frame (default 0)
    #   spring_directions_a: [1.0, 0.0, 0.0]     # 3 per spring (default: the x axis)
    #   spring_position_bounds_a: [0.0, 0.0]     # min, max along the line, m (default 0, 0)
    #   spring_origins_b: [0.0, 0.0, 0.0]        # the same for end B
    #   spring_directions_b: [1.0, 0.0, 0.0]
    #   spring_position_bounds_b: [0.0, 0.0]
    #   spring_stiffness_bounds: [0.0, 1000.0]   # k, N/m (required); equal bounds: fixed
    #   spring_free_length_bounds: [0.0, 0.0]    # l0, m (default 0: zero free length)
    #   spring_initial_tension_bounds: [0.0, 0.0]  # F0, N (default 0)
    #   spring_length_limits: [0.0, 1.0]         # L_min, L_max over the grid, m (default none)
    #   spring_max_force: [0.0]                  # F_max, N (0 or left out: none)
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
