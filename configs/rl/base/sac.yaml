# What every SAC variant shares: SB3's SAC defaults (rl-zoo's usual MuJoCo settings):
# lr 3e-4, batch 256, tau 0.005, one gradient step per env step, learned entropy
# temperature, [256, 256] ReLU nets, a replay buffer of 1e6 transitions. Not a variant:
# run one of configs/rl/sac_*.yaml.
#
# - No VecNormalize: the replay buffer would hold observations normalised by statistics
#   that keep moving.
# - Checkpoints (every 8,192 steps, as the PPO configs: common.yaml) also hold the replay
#   buffer's filled rows (npz, src/rl/runs/replay_buffer.py), so a resumed run keeps learning
#   from what it stored; each variant says what that costs.
# - torch_threads 2: the single env steps in the training process, so of the 2 CPUs a
#   sweep trial holds the second would idle; torch uses it for the updates (each variant
#   says how much that saves).
base: common.yaml
algo: sac
env:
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
torch_threads: 2
