# The paper's baseline: PPO on FrankaKitchen-v1's 59-dim state, sparse task reward. Every
# other PPO variant is measured against it; base/ppo.yaml holds the PPO settings they all
# share.
#
# - FrankaKitchen's 280-step episodes: in 50-step ones random actions almost never move
#   the kettle enough, and this variant did not learn it in 100k steps, where with 280
#   it did (the runs: docs/rl.md, "Kettle episodes of 280 steps"). Every kettle variant
#   uses 280, so the curves compare.
# - Kettle success is loose (‖kettle qpos − goal‖ < 0.3, from about 0.41 at reset:
#   docs/design.md, "Kettle success is loose"): a shift of about 0.1 m counts. Read
#   success curves with that in mind.
base: base/ppo.yaml
variant: ppo_state
env:
  id: FrankaKitchen-v1
