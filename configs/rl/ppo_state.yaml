# The paper's baseline: PPO on FrankaKitchen-v1's 59-dim state, sparse task reward.
#
# - Hyperparameters: the paper's PPO (DESIGN.md), VecNormalize on.
# - 50-step episodes, not FrankaKitchen's 280: the kettle is reached within ~20 steps
#   from the start pose, and short episodes reset often, so the agent sees the start
#   state (where the kettle task is easy) 5.6x as often. Measured (DESIGN.md): 10/10
#   eval success from 20k steps with 50-step episodes; with 280 the curve first hits
#   10/10 at 65k and dips to 0/10 on the way. Every kettle variant uses 50, so the
#   curves compare.
# - Four-task set (the paper's multitask): --env.tasks '[microwave, kettle, bottom burner,
#   light switch]' --env.max_episode_steps 280 (four tasks need the longer episode).
# - Kettle success is loose (‖kettle qpos − goal‖ < 0.3 from ≈0.41 at reset): a ≈0.1 m
#   shift counts. Read success curves with that in mind.
variant: ppo_state
algo: ppo
env:
  id: FrankaKitchen-v1
  tasks: [kettle]
  max_episode_steps: 50
  n_envs: 1
  vec_env: dummy
  normalize: true
policy:
  name: MlpPolicy
  net_arch: {pi: [256, 256], vf: [256, 256]}
ppo:
  learning_rate: 3.0e-4
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
eval:
  freq: 5000
  episodes: 10
  gif_freq: 50000
total_timesteps: 100000
checkpoint_freq: 10000
