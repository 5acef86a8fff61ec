# Off-policy state baseline: SAC on FrankaKitchen-v1's 59-dim state, sparse task reward.
#
# - SB3's SAC defaults (rl-zoo's usual MuJoCo settings): lr 3e-4, batch 256, tau 0.005,
#   one gradient step per env step, learned entropy temperature, [256, 256] ReLU nets.
#   No VecNormalize (the replay buffer would hold observations normalised by
#   statistics that keep moving).
# - Replay: 1e6 transitions x 2 x 59 float64 ≈ 0.9 GB.
# - torch_threads 2: the single env steps in the training process, so of the 2 CPUs a
#   sweep trial holds the second would idle; torch uses it for the updates
#   (12.5 → 9.3 ms per update, 0.75 of the time, on an idle machine:
#   scripts/time_sac_update.py --config configs/rl/sac_state.yaml).
# - 280-step episodes, kettle: see ppo_state.yaml (every kettle variant uses 280).
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: sac_state
algo: sac
env:
  id: FrankaKitchen-v1
  tasks: [kettle]
  max_episode_steps: 280
  n_envs: 1
  vec_env: dummy
  normalize: false
policy:
  name: MlpPolicy
  net_arch: {pi: [256, 256], qf: [256, 256]}
  activation: relu
sac:
  learning_rate: 3.0e-4
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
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
# Every 8,192 steps, as the PPO configs. A checkpoint also holds the replay buffer's
# filled rows (npz, src/rl/replay_buffer.py), so a resumed run keeps learning from what
# it stored: 992 B per transition (2 × 59 float64, 9 float32 actions, reward, done,
# timeout), 149 MB at 150k steps.
checkpoint_freq: 8192
torch_threads: 2
