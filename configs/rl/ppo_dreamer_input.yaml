# Ablation: the imagined subgoal as input only. PPO on the state ++ the imagined subgoal
# frame, as ppo_dreamer, but trained on the kitchen's sparse task reward.
#
# - vs ppo_dreamer: only the reward differs (sparse instead of pixel), so the gap is what
#   the pixel reward buys given the subgoal in the input.
# - vs ppo_image: only the frame differs (imagined Î_t instead of the current I_t, same
#   input shape, same sparse reward), so the gap is what imagination adds as an input.
# - vs ppo_state: the subgoal frame is added to the input, the reward is the same.
#
# The 2 × 2 of the method's two parts (the dreamer cells on DreamerKitchen-v0 with the
# same subgoals: shipped default model, a new one every 5 steps; ppo_state on
# FrankaKitchen-v1, the same 59-dim state), all evaluated on the kitchen's sparse success:
#
#                       sparse reward         pixel reward
#   state               ppo_state             ppo_dreamer_reward
#   state ++ subgoal    ppo_dreamer_input     ppo_dreamer
#
# with ppo_dreamer_sparse (state ++ subgoal, pixel + sparse) beside them and ppo_image
# (state ++ the current frame, sparse) as the control for seeing pixels at all.
# - Hyperparameters: the paper's PPO (DESIGN.md); VecNormalize on the state only, the
#   frame enters the flat input in [-1, 1].
# - 280-step episodes, kettle: see ppo_state.yaml (every kettle variant uses 280).
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: ppo_dreamer_input
algo: ppo
env:
  id: DreamerKitchen-v0
  tasks: [kettle]
  max_episode_steps: 280
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: sparse
  observation: flat
  observation_keys: [observation, desired_goal]
  # Both cores: 2 envs in 2 worker processes, each imagining its own subgoals with its
  # own copy of the model while the other steps (imagination in_env); this process
  # only learns. bench train --imagination batched in_env: in_env 1.19x the env
  # steps/s of one batched model in this process, which leaves the workers idle.
  n_envs: 2
  vec_env: subproc
  imagination: in_env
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
