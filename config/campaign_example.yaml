# A small campaign: 10 short runs on both models. Run with
#   balancing-campaign config/campaign_example.yaml --launch 2 --output-dir campaign
sweeps:
  # APR 20: two methods on the three cases, 2,000 evaluations each
  - models: {apr20: {cases: [1, 2, 3]}}
    algorithms: [tlbo, de]
    seeds: [1]
    budget: {max_evaluations: 2000}
  # PUMA-560: two weight vectors of Table 1, the paper's GA and hybrid, on the 20-degree grid
  - models: {puma560: {weights: [[0.25, 0.25, 0.25, 0.25], [0.4, 0.3, 0.2, 0.1]]}}
    algorithms:
      - {name: minmax_ga, options: {ideal: table1}}
      - {name: hybrid, options: {ideal: table1}}
    seeds: [1]
    budget: {max_evaluations: 1000}
    parameters: {puma560.step_deg: 20.0}
