# What every RL variant shares, below base/ppo.yaml and base/sac.yaml: the task, the
# episode length, the evaluation and checkpoint grid, and the study's budget. Not a
# variant: run one of configs/rl/<variant>.yaml.
#
# - Kettle in FrankaKitchen's 280-step episodes: why 280, see ppo_state.yaml.
# - Four-task set (the paper's multitask): --env.tasks '[microwave, kettle, bottom burner,
#   light switch]'.
env:
  tasks: [kettle]
  max_episode_steps: 280
# Evaluation: 10 episodes every 16,384 env steps (8 PPO rollouts of 2,048: evaluations fall
# on rollout boundaries, on one grid for every variant). Its cost in the worst case, where
# no episode ends early: 10 × 280 = 2,800 steps per 16,384 = 17.1 %; with the evaluation at
# the end and a GIF episode every 65,536 steps, 150k steps (151,552 in whole PPO rollouts)
# pay 10 × 2,800 + 2 × 280 = 18.8 %: ≤ 20 %.
eval:
  freq: 16384
  episodes: 10
  gif_freq: 65536
# The study's budget (configs/sweeps/figure4.yaml); PPO runs finish their last rollout.
total_timesteps: 150000
# Every 4 PPO rollouts of 2,048 (and so on the 16,384-step evaluation grid): a resumed
# run restarts at a rollout boundary and keeps evaluating on the same steps as the others.
checkpoint_freq: 8192
