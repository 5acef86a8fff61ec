study: figure4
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
- config: configs/rl/ppo_dreamer.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_image.yaml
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
  overrides: {}
  stage: 1
- config: configs/rl/ppo_dreamer_reward.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 1
- config: configs/rl/ppo_dreamer_sparse.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 1
- config: configs/rl/sac_state.yaml
  seeds:
  - 0
  - 1
  overrides: {}
  stage: 2
- config: configs/rl/sac_her_dreamer.yaml
  seeds:
  - 0
  - 1
  overrides: {}
  stage: 3
total_timesteps: 150000
overrides: {}
cpus_per_trial: 2.0
resources_per_trial: {}
output_root: runs
results_dir: results
metric: success_rate
threshold: 0.9
baseline: ppo_state
bootstrap_reps: 2000
attempts: first_to_budget
