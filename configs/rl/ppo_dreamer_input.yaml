# Ablation: the imagined subgoal as input only. ppo_dreamer (state ++ imagined subgoal
# frame) trained on the kitchen's sparse task reward instead of the pixel reward.
#
# - vs ppo_dreamer: only the reward differs (sparse instead of pixel), so the gap is what
#   the pixel reward buys given the subgoal in the input.
# - vs ppo_image: only the frame differs (imagined Î_t instead of the current I_t, same
#   input shape, same sparse reward), so the gap is what imagination adds as an input.
# - vs ppo_state: the subgoal frame is added to the input, the reward is the same.
# - The 2 × 2 it is a cell of: ppo_dreamer.yaml.
base: ppo_dreamer.yaml
variant: ppo_dreamer_input
env:
  kwargs:
    reward_type: sparse
