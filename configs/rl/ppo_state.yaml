# The paper's baseline: PPO on FrankaKitchen-v1's 59-dim state, sparse task reward. Every
# other PPO variant is measured against it; base/ppo.yaml holds the PPO settings they all
# share.
#
# - FrankaKitchen's 280-step episodes. Measured here (seed 0, 1 core): with 280, eval
#   success 0/10 up to 60k steps, 8/10 at 100k, first ≥ 0.9 at 120k, 10/10 from
#   130k to 160k (≈700 s of training to 120k); with 50-step episodes (an early script's
#   10/10 from 20k, docs/design.md), 0/10 at every evaluation up to 100k on seeds 0 and
#   1: random actions move the kettle enough in only ≈0.5% of 50-step episodes. Every
#   kettle variant uses 280, so the curves compare.
# - Kettle success is loose (‖kettle qpos − goal‖ < 0.3 from ≈0.41 at reset): a ≈0.1 m
#   shift counts. Read success curves with that in mind.
base: base/ppo.yaml
variant: ppo_state
env:
  id: FrankaKitchen-v1
