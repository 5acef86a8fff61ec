# ppo_dreamer policy exported by `python -m src.cli export_policy`
# from runs/ppo_dreamer/seed0/checkpoints/model_000151552.zip (step 151552),
# trained from commit(s) b34b44994f02e8c4faeff35b06590efa35da7e3a.
variant: ppo_dreamer
algo: ppo
env:
  id: DreamerKitchen-v0
  tasks:
  - kettle
  max_episode_steps: 280
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
  observation: flat
  observation_keys:
  - observation
  - desired_goal
  n_envs: 2
  vec_env: subproc
  imagination: in_env
  normalize: true
policy:
  name: MlpPolicy
  net_arch:
    pi:
    - 256
    - 256
    vf:
    - 256
    - 256
  activation: tanh
  features_extractor: default
ppo:
  learning_rate: 0.0003
  n_steps: 1024
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  her: false
  n_sampled_goal: 4
  goal_selection_strategy: future
eval:
  freq: 16384
  episodes: 10
  deterministic: false
  gif_freq: 65536
seed: 0
total_timesteps: 150000
checkpoint_freq: 10000
resume: false
progress_bar: false
torch_threads: 1
device: cpu
