# What every PPO variant shares: the paper's PPO hyperparameters (docs/design.md) with its
# [256, 256] pi/vf MLPs, 2 envs in 2 worker processes, VecNormalize (on the state only:
# a frame in a flat input enters in [-1, 1]). Not a variant: run one of
# configs/rl/ppo_*.yaml.
base: common.yaml
algo: ppo
env:
  # Both cores: the kitchen and its renderer step in 2 worker processes while this
  # process learns, faster for every variant than 1 env in 1 process (bench train:
  # docs/performance.md, "Training speed").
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
