# The `urdf` model on config/puma560_two_link.urdf: the second seed's PUMA-560 counterweight
# problem given as a URDF. Its design variables are the puma560 model's x1, x2 (counterweight
# positions behind joints 1 and 2, m) and x3, x4 (their masses, kg), in that order, and its
# objectives f1..f4 equal the puma560 model's (variant exact) at the same step_deg. A relative
# file path is taken from the working directory. A list setting left out takes its
# default (an empty list in a params file has no type for ROS). The urdf settings are given to
# every node ("/**"): the model node serves the model, the optimiser's local evaluator builds it.
#   balancing-run --launch --params-file config/urdf_puma560.yaml
/**:
  ros__parameters:
    urdf:
      file: config/puma560_two_link.urdf
      balanced_joints: [joint1, joint2]     # revolute; limits from the URDF (-40..220 and
                                            # -140..140 degrees) unless lower_deg, upper_deg
      step_deg: 20.0                        # as puma560.step_deg (the paper's GA)
      max_speed: [2.0, 4.0]                 # rad/s per balanced joint (trapezoidal profile)
      max_acceleration: [10.0, 20.0]        # rad/s^2 per balanced joint
      profile: trapezoidal                  # or trapezoidal_phases
      reaction_forces: true                 # objectives f3, f4: max |joint force|
      payload_mass: 2.0                     # m3 at the end of link 2, kg
      payload_frame: tool0
      gravity: [0.0, 0.0, -9.81]            # m/s^2 in the URDF's root frame
      # held_joints, held_positions: other movable joints' positions (default 0); none here
      # one entry per counterweight; origins and directions 3 numbers each (link frame),
      # bounds 2 numbers each (min, max); variables: all positions, then all masses
      counterweight_names: [x1x3, x2x4]
      counterweight_links: [link1, link2]
      counterweight_origins: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      counterweight_directions: [-1.0, 0.0, 0.0, -1.0, 0.0, 0.0]   # behind the joint
      counterweight_position_bounds: [0.0, 0.2, 0.0, 0.2]          # m
      counterweight_mass_bounds: [0.0, 35.0, 0.0, 15.0]            # kg

balancing_optimizer:
  ros__parameters:
    model: urdf
    case_id: 0
    algorithm: tlbo
    population_size: 50
    generations: 100
    seed: 1
    weights: [0.25, 0.25, 0.25, 0.25]
    criterion: weighted_sum
