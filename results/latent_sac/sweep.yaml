study: latent_sac
variants:
- config: configs/rl/sac_state.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 0
- config: configs/rl/sac_her_dreamer_latent.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 0
total_timesteps: 150000
overrides:
  eval.sampled: true
cpus_per_trial: 2.0
resources_per_trial: {}
output_root: runs/latent_sac
results_dir: results
metric: success_rate
threshold: 0.9
baseline: sac_state
bootstrap_reps: 2000
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  confirm_metric: rollout_success_rate
  exploratory: []
comparisons: []
attempts: first_to_budget
