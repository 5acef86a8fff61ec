# H4 of the latent study (issue 51), on another CPU kind: does SAC + HER on latent goals
# (the paper's Figure 1 in latent space) learn kettle faster than SAC on the state? The
# pre-registered plan, hypothesis and rule: results/latent_sac/PLAN.md.
#
#   bash scripts/pinned_sweep.sh latent_sac de6e3c5 configs/sweeps/latent_sac.yaml
#
# - Why a study of its own: results/latent's runs must all train on one CPU kind (AMD
#   EPYC, AVX2 only), which three sessions in a row have not had. This study runs the
#   same two variants, at the same commit and protocol, on the kind those sessions had
#   (AMD EPYC with AVX2, AVX-512F and AVX512-BF16), and on that kind only.
# - Every run from de6e3c5, the latent study's code, from a checkout pinned at it
#   (../latent_sac_code); this config is passed to it from main, so it holds only the keys
#   that commit's sweep reads.
# - The latent study's protocol for these variants: kettle, 280-step episodes, SB3's SAC
#   defaults, 150k env steps, evaluation on 10 episodes every 16,384 steps, each played
#   with the mean action (primary) and with sampled actions (eval.sampled).
# - sac_state first, then sac_her_dreamer_latent, seed by seed. One trial at a time.
# - Results: results/latent_sac/; run directories in runs/latent_sac/, out of git.
study: latent_sac
total_timesteps: 150000
variants:
  - config: configs/rl/sac_state.yaml
    seeds: [0, 1, 2]
  - config: configs/rl/sac_her_dreamer_latent.yaml
    seeds: [0, 1, 2]
overrides:
  eval.sampled: true
cpus_per_trial: 2
output_root: runs/latent_sac
results_dir: results
threshold: 0.9
baseline: sac_state
attempts: first_to_budget
# PLAN.md's rule (the latent study's), applied by compare to P(AUC > sac_state) on the
# mean-action evaluations' success: helps when the interval's lower bound is above 0.5
# and the training rollouts point the same way (their P's point estimate above 0.5),
# hurts when its upper bound is below 0.5, otherwise no evidence either way.
verdict:
  helps_above: 0.5
  hurts_below: 0.5
  confirm_metric: rollout_success_rate
