# Off-policy state baseline: SAC on FrankaKitchen-v1's 59-dim state, sparse task reward;
# against ppo_state only the algorithm (and what it needs: base/sac.yaml) differs.
#
# - Replay: 1e6 transitions x 2 x 59 float64 ≈ 0.9 GB.
# - torch_threads 2 (base/sac.yaml): updates faster than on one thread
#   (docs/performance.md, "SAC updates").
# - A checkpoint's replay rows: 992 B per transition (2 × 59 float64, 9 float32 actions,
#   reward, done, timeout), 149 MB at 150k steps.
base: base/sac.yaml
variant: sac_state
env:
  id: FrankaKitchen-v1
