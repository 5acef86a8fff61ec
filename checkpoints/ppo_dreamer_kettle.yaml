# ppo_dreamer policy exported by `python -m src.cli export_policy`
# from runs/ppo_dreamer/seed0/checkpoints/model_000151552.zip (step 151552),
# trained from commit(s) b34b44994f02e8c4faeff35b06590efa35da7e3a.
# 2026-12-24: env.kwargs.checkpoint and the sha256 lines below added by hand (the weights
# and everything else as exported): the env's default model became
# subgoal_patch2_distill.safetensors, and this policy was trained with the default of
# b34b449, subgoal_cpu.safetensors (these hashes are its files at that commit), so it
# keeps dreaming with that; evaluate and quickstart check the hashes before it plays.
# subgoal model (env.kwargs.checkpoint), checked by sha256 before playing:
# sha256 27d0f61cd409e9373d0bdff1add798e16952f2e72c68f261a26ed81a57ede42e subgoal_cpu.safetensors
# sha256 6f5758e81d2e65793f87db47c7d8f2fcf6f83dac6b6e9e51ce6c63430701f9ff subgoal_cpu.json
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
    checkpoint: subgoal_cpu.safetensors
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
