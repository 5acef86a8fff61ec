# What the paper did not try: ppo_dreamer with SB3's CNN on the frames instead of the
# flattened MLP input.
#
# MultiInputPolicy on the Dict observation: NatureCNN on the current frame (achieved_goal)
# and on the imagined subgoal (desired_goal), an MLP on the 59-dim state, then the
# paper's pi/vf heads. NatureCNN needs frames of at least 36 px: the default model's
# 64 px is fine; a 32 px test model is not. VecNormalize normalises the state only;
# frames stay uint8 and SB3 scales them to [0, 1].
#
# - Env, reward and PPO hyperparameters: as ppo_dreamer.yaml.
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: ppo_dreamer_cnn
algo: ppo
env:
  id: DreamerKitchen-v0
  tasks: [kettle]
  max_episode_steps: 280
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
  observation: dict
  # Both cores: 2 envs in 2 worker processes, each imagining its own subgoals with its
  # own copy of the model while the other steps (imagination in_env); this process
  # only learns. bench train --imagination batched in_env: in_env 1.19x the env
  # steps/s of one batched model in this process, which leaves the workers idle.
  n_envs: 2
  vec_env: subproc
  imagination: in_env
  normalize: true
policy:
  name: MultiInputPolicy
  net_arch: {pi: [256, 256], vf: [256, 256]}
  features_extractor: default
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
