# Exploratory, the paper's future work 1: PPO on z(I) ++ z(Î), the codes of the current
# frame and of the dream, with no proprioception (include_state false), sparse reward.
#
# - vs ppo_vision: the dream's z added;
# - vs ppo_dreamer_latent: the state replaced by z(I).
base: ppo_dreamer_latent.yaml
variant: ppo_vision_dreamer
env:
  kwargs:
    include_state: false
    include_achieved_goal: true
  observation_keys: [achieved_goal, desired_goal]
