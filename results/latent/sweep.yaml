study: latent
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
- config: configs/rl/ppo_dreamer_latent.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_image_latent.yaml
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  overrides: {}
  stage: 0
- config: configs/rl/ppo_dreamer_latent_shaped.yaml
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
- config: configs/rl/sac_state.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 1
- config: configs/rl/sac_her_dreamer_latent.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 1
- config: configs/rl/ppo_vision.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 2
- config: configs/rl/ppo_vision_dreamer.yaml
  seeds:
  - 0
  - 1
  - 2
  overrides: {}
  stage: 2
total_timesteps: 150000
overrides:
  eval.sampled: true
cpus_per_trial: 2.0
resources_per_trial: {}
output_root: runs/latent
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
  - ppo_vision
  - ppo_vision_dreamer
comparisons:
- baseline: ppo_image_latent
  variants:
  - ppo_dreamer_latent
- baseline: ppo_dreamer_latent
  variants:
  - ppo_dreamer_latent_shaped
- baseline: sac_state
  variants:
  - sac_her_dreamer_latent
budget:
- 16384
- 150000
attempts: first_to_budget
