# Exploratory, the paper's future work 1 (vision-only policies): PPO on z(I) alone, the
# frame encoder's code of the current frame, with no proprioception (include_state
# false), sparse reward. The vision-only control of ppo_vision_dreamer.
#
# - vs ppo_image_latent: only the state is taken away.
base: ppo_image_latent.yaml
variant: ppo_vision
env:
  kwargs:
    include_state: false
  observation_keys: [achieved_goal]
