# The dream the policy can read: PPO on the state ++ z(Î), the frame encoder's 64 numbers
# for the imagined subgoal, sparse reward (issue 51). ppo_dreamer_input with the dream's
# 4,096 pixels replaced by its z, nothing else changed: the same subgoals (the env's
# default subgoal model, a new dream every 5 steps, float32), the same sparse reward.
#
# - vs ppo_dreamer_input: only how the dream is shown (z instead of pixels);
# - vs ppo_image_latent: a latent of the dream instead of a latent of the present;
# - vs ppo_state: the dream's z added to the input.
# - include_achieved_goal false: the policy reads no current frame, so each env renders
#   and encodes only when it dreams (every 5 steps), not at every step.
# - The shared latent settings (the encoder, pinned): overlays/latent.yaml.
base: [ppo_dreamer_input.yaml, overlays/latent.yaml]
variant: ppo_dreamer_latent
env:
  kwargs:
    include_achieved_goal: false
  observation_keys: [observation, desired_goal]
