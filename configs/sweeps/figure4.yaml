# The paper's Figure 4, done with enough seeds to say something (issue 11): does
# dreaming make PPO learn the kettle faster than PPO on the state alone?
#
#   python -m src.cli sweep --config configs/sweeps/figure4.yaml [--address HOST:6379]
#
# - The paper's three PPO curves, 5 seeds each: ppo_state, ppo_image, ppo_dreamer
#   (docs/design.md: seeds differ by 2-5x, so a claim needs ≥ 5 seeds and intervals).
# - The ablations that take ppo_dreamer apart, 3 seeds each: ppo_dreamer_input (subgoal
#   as input, sparse reward), ppo_dreamer_reward (pixel reward, no subgoal in the input),
#   ppo_dreamer_sparse (pixel + sparse reward); each config's header says what it isolates.
# - The off-policy pair, 2 seeds each as in the paper: sac_state, sac_her_dreamer.
# - Kettle, 280-step episodes, the paper's PPO hyperparameters, subgoals from
#   subgoal_cpu, the env's default model then, pinned below for every variant that dreams
#   (the default is subgoal_patch2_distill since 2026-12-24); the rest as in the configs.
#   150k env steps each
#   (PPO runs finish their last 2,048-step rollout: 151,552), evaluated every 16,384 steps
#   on 10 episodes, ≤ 20 % of the training steps (see the configs).
# - Each PPO trial steps 2 envs in 2 worker processes (the configs' env.n_envs), so a
#   trial holds 2 CPUs: on this 2-core machine one trial runs at a time, on a cluster as
#   many as its CPUs allow. Rerun the command to continue after an interruption: finished
#   runs are skipped, interrupted ones resume from their last checkpoint (every 8,192 steps).
# - Results: results/figure4/ (learning_curves.png, summary.md/.csv, per_run.md,
#   runs/<variant>/seed<k>.csv, sweep.yaml, commit.txt); full runs and checkpoints stay
#   in runs/, out of git.
study: figure4
total_timesteps: 150000
variants:
  # Trials run stage by stage, and seed by seed within a stage, in this order. Stage 0 is
  # the main question (the paper's three PPO curves), so it gets its 5 seeds first; the
  # ablations (stage 1) and the off-policy pair (stages 2, 3) follow. A sac_her_dreamer
  # seed costs hours more than a round of stage 0, a seed of each of the three (its
  # cost: docs/performance.md, "What a seed costs"; each run's wall-clock:
  # results/figure4/README.md).
  - config: configs/rl/ppo_state.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer.yaml
    seeds: [0, 1, 2, 3, 4]
    # The model this study's runs dreamed with (its PLAN/README); the env's default
    # became subgoal_patch2_distill on 2026-12-24.
    overrides: &dreamed_with {env.kwargs.checkpoint: subgoal_cpu.safetensors}
  - config: configs/rl/ppo_image.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer_input.yaml
    seeds: [0, 1, 2]
    overrides: *dreamed_with
    stage: 1
  - config: configs/rl/ppo_dreamer_reward.yaml
    seeds: [0, 1, 2]
    overrides: *dreamed_with
    stage: 1
  - config: configs/rl/ppo_dreamer_sparse.yaml
    seeds: [0, 1, 2]
    overrides: *dreamed_with
    stage: 1
  - config: configs/rl/sac_state.yaml
    seeds: [0, 1]
    stage: 2
  - config: configs/rl/sac_her_dreamer.yaml
    seeds: [0, 1]
    overrides: *dreamed_with
    # Its own stage, after sac_state's seeds: a sac_her_dreamer seed outlasts a 3 h
    # session, and a session's machine may come without runs/ (its checkpoints), so the
    # far shorter sac_state seeds (results/figure4/README.md) are not queued behind one.
    stage: 3
cpus_per_trial: 2
output_root: runs
results_dir: results
threshold: 0.9
baseline: ppo_state
# No verdict rule: the study pre-registered none (results/figure4/README.md), so compare
# prints no verdict word for it.
