study: four_tasks
variants:
- config: configs/rl/ppo_state_four_tasks.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 0
- config: configs/rl/ppo_dreamer_input_four_tasks.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 0
- config: configs/rl/ppo_dreamer_shaped_four_tasks.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 0
- config: configs/rl/ppo_state_four_tasks.yaml
  seeds:
  - 3
  - 4
  overrides: {}
  stage: 1
- config: configs/rl/ppo_dreamer_input_four_tasks.yaml
  seeds:
  - 3
  - 4
  overrides: {}
  stage: 1
- config: configs/rl/ppo_dreamer_shaped_four_tasks.yaml
  seeds:
  - 3
  - 4
  overrides: {}
  stage: 1
total_timesteps: 294912
overrides: {}
cpus_per_trial: 2.0
resources_per_trial: {}
output_root: runs/four_tasks
results_dir: results
metric: sparse_return
threshold: 4.0
baseline: ppo_state_four_tasks
bootstrap_reps: 2000
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  exploratory: []
attempts: first_to_budget
