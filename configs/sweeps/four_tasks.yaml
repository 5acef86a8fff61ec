# The paper's four-task kitchen (issue 26): does dreaming, as input or as potential-based
# shaping, make PPO complete more of microwave → kettle → bottom burner → light switch?
# The pre-registered plan, hypotheses and criterion: results/four_tasks/PLAN.md.
#
#   python -m src.cli sweep --config configs/sweeps/four_tasks.yaml [--address HOST:6379]
#
# - ppo_state (the baseline), ppo_dreamer_input and ppo_dreamer_shaped on the four tasks
#   (configs/rl/*_four_tasks.yaml, their kettle variants with
#   configs/rl/overlays/four_tasks.yaml: 600-step episodes, room beyond the scripted
#   expert's longest sequence, docs/rl.md; evaluation on 10 episodes every 32,768
#   steps). 3 seeds each first (stage 0), then seeds 3 and 4 where time allows (stage 1).
# - total_timesteps 294,912 (9 x 32,768): the budget rule's answer as amended on 2026-12-22
#   (results/four_tasks/PLAN.md, "Added 2026-12-22"): 2.5 h at the speed of the one long
#   dreaming run measured, evaluations and slowdown included, rounded down to the
#   evaluation grid (the speed: docs/sweeps.md, "The shaping and four-task studies").
#   The first budget, 491,520, came from one short timing on one machine, and no
#   dreaming run finished at it in a session. The state runs trained 491,520 steps;
#   compare cuts every run at the steps all runs reached.
# - Every run comes from one commit, into its own output_root (runs/four_tasks/).
# - Each PPO trial steps 2 envs in 2 worker processes, so on a 2-core machine one trial
#   runs at a time. Rerun the command to continue after an interruption.
# - Results: results/four_tasks/; full runs and checkpoints stay in runs/four_tasks/.
study: four_tasks
total_timesteps: 294912
variants:
  - config: configs/rl/ppo_state_four_tasks.yaml
    seeds: [0, 1, 2]
  - config: configs/rl/ppo_dreamer_input_four_tasks.yaml
    seeds: [0, 1, 2]
    # The model this study's runs dreamed with (its PLAN/README); the env's default
    # became subgoal_patch2_distill on 2026-12-24.
    overrides: &dreamed_with {env.kwargs.checkpoint: subgoal_cpu.safetensors}
  - config: configs/rl/ppo_dreamer_shaped_four_tasks.yaml
    seeds: [0, 1, 2]
    overrides: *dreamed_with
  - config: configs/rl/ppo_state_four_tasks.yaml
    seeds: [3, 4]
    stage: 1
  - config: configs/rl/ppo_dreamer_input_four_tasks.yaml
    seeds: [3, 4]
    overrides: *dreamed_with
    stage: 1
  - config: configs/rl/ppo_dreamer_shaped_four_tasks.yaml
    seeds: [3, 4]
    overrides: *dreamed_with
    stage: 1
cpus_per_trial: 2
output_root: runs/four_tasks
results_dir: results
# The headline: tasks completed per evaluation episode (0-4), steps to 4 = every
# evaluation episode doing all four; both success rates (all four done) beside it, in
# results/four_tasks/success_rate/ and rollout_success_rate/.
metric: sparse_return
threshold: 4
baseline: ppo_state_four_tasks
# results/four_tasks/PLAN.md's rule ("What counts as helps", fixed before the first
# run), which compare applies to P(AUC > ppo_state_four_tasks) on tasks completed: helps
# when the interval's lower bound is above 0.5, hurts when its upper bound is below 0.5.
# H3 reads the same rule against ppo_dreamer_input_four_tasks (compare --baseline
# ppo_dreamer_input_four_tasks with these as flags).
verdict:
  helps_above: 0.5
  hurts_below: 0.5
