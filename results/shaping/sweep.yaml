study: shaping
variants:
- config: configs/rl/ppo_state.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_dreamer_input.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_dreamer_shaped.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_state_shaped.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 1
total_timesteps: 150000
overrides: {}
cpus_per_trial: 2.0
resources_per_trial: {}
output_root: runs/shaping
results_dir: results
metric: success_rate
threshold: 0.9
baseline: ppo_state
bootstrap_reps: 2000
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  confirm_metric: rollout_success_rate
  exploratory:
  - ppo_state_shaped
attempts: first_to_budget
