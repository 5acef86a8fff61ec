# A two-trial sweep that finishes in about a minute: ppo_state on two seeds for 32 env
# steps of 8-step episodes, evaluated twice. It checks the machinery (Ray, skip/resume,
# compare, results/smoke/), not the agent; the tests run it.
#
#   python -m src.cli sweep --config configs/sweeps/smoke.yaml
study: smoke
total_timesteps: 32
variants:
  - config: configs/rl/ppo_state.yaml
    seeds: [0, 1]
overrides:
  # One env in the trial's own process: the shipped configs' 2 workers would only slow
  # a 32-step smoke run down.
  env.n_envs: 1
  env.vec_env: dummy
  env.max_episode_steps: 8
  eval.freq: 16
  eval.episodes: 1
  eval.gif_freq: 0
  checkpoint_freq: 16
  ppo.n_steps: 16
  ppo.batch_size: 16
  ppo.n_epochs: 1
cpus_per_trial: 1
bootstrap_reps: 200
