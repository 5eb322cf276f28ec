# The `urdf` model on config/pendulum_spring.urdf: a pendulum (m = 2 kg at r = 0.3 m) balanced
# by one zero-free-length spring from the base (end A on the base's z axis, at height a above
# the joint) to the link (end B on the link's z axis, at b along it). Balanced at every angle
# when k a b = m g r = 5.886 N m (e.g. a = 0.2 m, b = 0.15 m, k = 196.2 N/m). Design
# variables: s1_stiffness (N/m), s1_end_a (m), s1_end_b (m).
#   balancing-run --launch --params-file config/urdf_pendulum_spring.yaml
/**:
  ros__parameters:
    urdf:
      file: config/pendulum_spring.urdf
      balanced_joints: [joint]
      lower_deg: [-180.0]                   # the full turn (the range spans less than 360
      upper_deg: [175.0]                    # degrees; -180 is 180)
      step_deg: 5.0
      gravity: [0.0, 0.0, -9.81]
      # one entry per spring; origins and directions 3 numbers each (link frame), bounds and
      # limits 2 each (min, max); a quantity with equal bounds is fixed
      spring_names: [s1]
      spring_links_a: [base_link]           # the root link: the fixed base
      spring_links_b: [pendulum]
      spring_origins_a: [0.0, 0.0, 0.0]
      spring_directions_a: [0.0, 0.0, 1.0]  # up from the joint
      spring_position_bounds_a: [0.05, 0.3] # a, m
      spring_origins_b: [0.0, 0.0, 0.0]
      spring_directions_b: [0.0, 0.0, 1.0]  # along the link
      spring_position_bounds_b: [0.05, 0.4] # b, m
      spring_stiffness_bounds: [50.0, 500.0]        # k, N/m
      spring_free_length_bounds: [0.0, 0.0]         # zero free length
      spring_initial_tension_bounds: [0.0, 0.0]     # N
      spring_length_limits: [0.02, 0.6]             # L over the whole turn, m
      spring_max_force: [150.0]                     # N

balancing_optimizer:
  ros__parameters:
    model: urdf
    case_id: 0
    algorithm: cg                 # gradient steps on the smooth balance: < 1e-6 N m in 2000
    population_size: 20
    generations: 100
    max_evaluations: 2000
    seed: 1
    weights: [1.0]
    criterion: weighted_sum
