# Does potential-based dream shaping make dreaming help on kettle (issue 26)? The
# pre-registered plan, hypotheses and criterion: results/shaping/PLAN.md.
#
#   python -m src.cli sweep --config configs/sweeps/shaping.yaml [--address HOST:6379]
#
# - The main comparison, 5 seeds each: ppo_state (the baseline), ppo_dreamer_input (the
#   dream as input, sparse reward: each of its Figure 4 seeds learned kettle,
#   results/figure4/README.md) and ppo_dreamer_shaped (the dream as input, sparse
#   reward + the shaping term).
# - ppo_state_shaped, 3 seeds: the shaping without the dream in the input, which isolates
#   the reward.
# - Every run comes from one commit: the controls are rerun here, not borrowed from
#   results/figure4/, and land in their own output_root (runs/shaping/), so no run of
#   another study is taken for a finished one.
# - Figure 4's protocol: kettle, 280-step episodes, the paper's PPO hyperparameters,
#   subgoals from subgoal_cpu (results/shaping/PLAN.md), the default model then, pinned
#   below for every variant that dreams (the env's default since 2026-12-24 is
#   subgoal_patch2_distill), evaluation on 10 episodes every 16,384
#   steps (all from the configs), 150k env steps (PPO runs finish their last
#   2,048-step rollout: 151,552).
# - Each PPO trial steps 2 envs in 2 worker processes, so on this 2-core machine one trial
#   runs at a time. Rerun the command to continue after an interruption: finished runs
#   are skipped, interrupted ones resume from their last checkpoint.
# - Results: results/shaping/; full runs and checkpoints stay in runs/shaping/, out of git.
study: shaping
total_timesteps: 150000
variants:
  # Stage 0 seed by seed (a seed of each of the three, then the next seed), so an
  # interrupted study holds whole seeds of the main comparison.
  - config: configs/rl/ppo_state.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer_input.yaml
    seeds: [0, 1, 2, 3, 4]
    # The model this study's runs dreamed with (its PLAN/README); the env's default
    # became subgoal_patch2_distill on 2026-12-24.
    overrides: &dreamed_with {env.kwargs.checkpoint: subgoal_cpu.safetensors}
  - config: configs/rl/ppo_dreamer_shaped.yaml
    seeds: [0, 1, 2, 3, 4]
    overrides: *dreamed_with
  - config: configs/rl/ppo_state_shaped.yaml
    seeds: [0, 1, 2]
    overrides: *dreamed_with
    stage: 1
cpus_per_trial: 2
output_root: runs/shaping
results_dir: results
threshold: 0.9
baseline: ppo_state
# results/shaping/PLAN.md's rule ("What counts as helps", fixed before the first run),
# which compare applies to P(AUC > ppo_state) on the evaluations' success: helps when
# the interval's lower bound is above 0.5 and the training rollouts point the same way
# (their P's point estimate above 0.5), hurts when its upper bound is below 0.5. H2
# reads the same rule against ppo_dreamer_input (compare --baseline ppo_dreamer_input
# with these as flags); H3's 3 seeds of ppo_state_shaped decide nothing on their own.
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  confirm_metric: rollout_success_rate
  exploratory: [ppo_state_shaped]
