# Does dreaming help once the policy can read the dream (issue 51)? The pre-registered
# plan, hypotheses and rule: results/latent/PLAN.md.
#
#   python -m src.cli sweep --config configs/sweeps/latent.yaml [--address HOST:6379]
#
# - The main comparison, 5 seeds each (stage 0, seed by seed): ppo_state (the baseline),
#   ppo_dreamer (the paper's variant, rerun at this study's code: a one-commit Figure 4
#   row), ppo_image_latent (z of the present: the control), ppo_dreamer_latent (z of the
#   dream) and ppo_dreamer_latent_shaped (z of the dream plus latent-potential shaping).
# - The paper's Figure 1 in latent space, 3 seeds each (stage 1): sac_state and
#   sac_her_dreamer_latent.
# - Exploratory, the paper's future work 1, 3 seeds each if time allows (stage 2):
#   ppo_vision and ppo_vision_dreamer.
# - Figure 4's protocol: kettle, 280-step episodes, evaluation on 10 episodes every
#   16,384 steps (all from the configs), 150k env steps (PPO runs finish their last
#   2,048-step rollout: 151,552). Every evaluation also plays its 10 episodes with
#   sampled actions (eval.sampled, below): the mean-action evaluation is the primary one.
# - Dreams from the env's default subgoal model (subgoal_patch2_distill, float32, ONNX
#   Runtime); the latent variants' encoder is pinned in configs/rl/overlays/latent.yaml.
# - Every run from one commit, de6e3c5 (the one that committed results/latent/PLAN.md
#   before the first run), run from a
#   checkout pinned at it (docs/sweeps.md), on one CPU kind (sweep refuses another).
# - One trial at a time (2 CPUs each). Rerun the command to continue after an
#   interruption: finished runs are skipped, interrupted ones resume from their last
#   checkpoint.
# - Results: results/latent/; full runs and checkpoints stay in runs/latent/, out of git.
study: latent
total_timesteps: 150000
variants:
  - config: configs/rl/ppo_state.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer_latent.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_image_latent.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer_latent_shaped.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/ppo_dreamer.yaml
    seeds: [0, 1, 2, 3, 4]
  - config: configs/rl/sac_state.yaml
    seeds: [0, 1, 2]
    stage: 1
  - config: configs/rl/sac_her_dreamer_latent.yaml
    seeds: [0, 1, 2]
    stage: 1
  - config: configs/rl/ppo_vision.yaml
    seeds: [0, 1, 2]
    stage: 2
  - config: configs/rl/ppo_vision_dreamer.yaml
    seeds: [0, 1, 2]
    stage: 2
overrides:
  eval.sampled: true
cpus_per_trial: 2
output_root: runs/latent
results_dir: results
threshold: 0.9
baseline: ppo_state
attempts: first_to_budget
# results/latent/PLAN.md's rule ("What counts as helps", fixed before the first run),
# which compare applies to P(AUC > ppo_state) on the mean-action evaluations' success:
# helps when the interval's lower bound is above 0.5 and the training rollouts point the
# same way (their P's point estimate above 0.5), hurts when its upper bound is below 0.5.
# H2 reads the same rule against ppo_image_latent, H4 against sac_state, and H3 beside
# its headline against ppo_dreamer_latent: the comparisons below, which the sweep writes
# in results/latent/vs_<baseline>/ (added on main 2026-12-24 after the first runs: it
# changes what is written, not what runs; the pinned checkout's sweep, whose config
# lacks it, writes the headline only, and one sweep from main after the last run writes
# the rest). The vision pair decides nothing.
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  confirm_metric: rollout_success_rate
  exploratory: [ppo_vision, ppo_vision_dreamer]
# The steps every table is read over, 16,384 to 150,000 (PLAN.md, "Added 2026-12-24
# (third session)": SAC's last evaluation ends the study's budget; each PPO run's success
# there is interpolated between its evaluations at 147,456 and 151,552). Without it the
# tables would end at 151,552 while stage 1's runs wait outside them (added on main
# 2026-12-25, before any figure was read; the pinned checkout's config lacks it).
budget: [16384, 150000]
comparisons:
  - baseline: ppo_image_latent
    variants: [ppo_dreamer_latent]
  - baseline: ppo_dreamer_latent
    variants: [ppo_dreamer_latent_shaped]
  - baseline: sac_state
    variants: [sac_her_dreamer_latent]
