# PUMA-560 counterweight balancing with the second paper's GA and weighted min-max criterion.
balancing_optimizer:
  ros__parameters:
    model: puma560
    algorithm: minmax_ga
    population_size: 100
    generations: 50
    seed: 1
    weights: [0.25, 0.25, 0.25, 0.25]
    criterion: weighted_sum
