# Ablation without imagination: PPO on the state ++ the *current* frame, sparse reward.
#
# The same MLP input shape as ppo_dreamer (state ++ one frame in [-1, 1]), but the frame
# is I_t itself (goal_source current), so any gain of ppo_dreamer over this run comes
# from the imagined subgoal, not from seeing pixels. The reward is the kitchen's sparse
# task reward: a pixel reward towards the current frame would only reward standing still.
#
# - Hyperparameters: the paper's PPO (DESIGN.md), VecNormalize on.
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
