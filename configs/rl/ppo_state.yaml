# The paper's baseline: PPO on FrankaKitchen-v1's 59-dim state, sparse task reward.
#
# - Hyperparameters: the paper's PPO (DESIGN.md), VecNormalize on.
# - FrankaKitchen's 280-step episodes. Measured here (seed 0, 1 core): with 280, eval
#   success 0/10 up to 60k steps, 8/10 at 100k, first ≥ 0.9 at 120k, 10/10 from
#   130k to 160k (≈700 s of training to 120k); with 50-step
#   episodes (DESIGN.md's 10/10 from 20k), 0/10 at every evaluation up to 100k on
#   seeds 0 and 1: random actions move the kettle enough in only ≈0.5% of 50-step
#   episodes. Every kettle variant uses 280, so the curves compare.
# - Four-task set (the paper's multitask): --env.tasks '[microwave, kettle, bottom burner,
#   light switch]'.
# - Kettle success is loose (‖kettle qpos − goal‖ < 0.3 from ≈0.41 at reset): a ≈0.1 m
#   shift counts. Read success curves with that in mind.
variant: ppo_state
algo: ppo
env:
  id: FrankaKitchen-v1
  tasks: [kettle]
  max_episode_steps: 280
  # Both cores: the kitchen and its renderer step in 2 worker processes while this one
  # imagines (one batch for both) and learns; bench train measured 1.12x (ppo_state),
  # 1.45x (ppo_image) and 1.43x (ppo_dreamer) the env steps/s of 1 env in 1 process.
  n_envs: 2
  vec_env: subproc
  normalize: true
policy:
  name: MlpPolicy
  net_arch: {pi: [256, 256], vf: [256, 256]}
ppo:
  learning_rate: 3.0e-4
  n_steps: 1024  # per env: 2 × 1024 = the paper's 2,048-step rollout per update
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
# Evaluation: 10 episodes every 16,384 env steps (8 PPO rollouts of 2,048: evaluations fall
# on rollout boundaries, on one grid for every variant). Its cost in the worst case, where
# no episode ends early: 10 × 280 = 2,800 steps per 16,384 = 17.1 %; with the evaluation at
# the end and a GIF episode every 65,536 steps, 100k steps (100,352 in whole rollouts) pay
# 7 × 2,800 + 280 = 19.8 %, 150k (151,552) pay 10 × 2,800 + 2 × 280 = 18.8 %: ≤ 20 %.
eval:
  freq: 16384
  episodes: 10
  gif_freq: 65536
total_timesteps: 100000
# Every 4 PPO rollouts of 2,048 (and so on the 16,384-step evaluation grid): a resumed
# run restarts at a rollout boundary and keeps evaluating on the same steps as the others.
checkpoint_freq: 8192
