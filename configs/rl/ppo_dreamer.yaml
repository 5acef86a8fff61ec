# The paper's method: PPO on the state ++ the imagined subgoal frame, rewarded by the
# pixel distance to it, -‖I_{t+1} - Î_t‖₂ / √(H·W).
#
# - Subgoals from the shipped default model (checkpoints/subgoal_cpu.safetensors, 64 px);
#   another one with --env.kwargs.checkpoint PATH. A new subgoal every 5 steps, the
#   horizon the model was trained to imagine (pairs k = 5).
# - Trained on the pixel reward only, evaluated like every variant on the kitchen's
#   sparse success (eval/success_rate).
# - Hyperparameters: the paper's PPO (DESIGN.md), VecNormalize on.
# - 280-step episodes, kettle: see ppo_state.yaml (every kettle variant uses 280).
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: ppo_dreamer
algo: ppo
env:
  id: DreamerKitchen-v0
  tasks: [kettle]
  max_episode_steps: 280
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
    sampler: ddim
    sampler_steps: 5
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
  gif_freq: 20000
total_timesteps: 100000
checkpoint_freq: 10000
