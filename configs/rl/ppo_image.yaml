# Ablation without imagination: PPO on the state ++ the *current* frame, sparse reward.
#
# The same MLP input shape as ppo_dreamer (state ++ one frame in [-1, 1]), but the frame
# is I_t itself, the current view at every step (observation_keys: achieved_goal; no
# model, goal_source current), so any gain of ppo_dreamer_input over this run comes from
# the imagined subgoal, not from seeing pixels. The reward is the kitchen's sparse task
# reward: a pixel reward towards the current frame would only reward standing still.
#
# - Hyperparameters: the paper's PPO (DESIGN.md); VecNormalize on the state only, the
#   frame enters the flat input in [-1, 1].
# - 280-step episodes, kettle: see ppo_state.yaml (every kettle variant uses 280).
# - Frames at 64 px, the default subgoal model's size, so inputs match ppo_dreamer.
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: ppo_image
algo: ppo
env:
  id: DreamerKitchen-v0
  tasks: [kettle]
  max_episode_steps: 280
  kwargs:
    goal_source: current
    reward_type: sparse
    image_size: 64
  observation: flat
  observation_keys: [observation, achieved_goal]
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
