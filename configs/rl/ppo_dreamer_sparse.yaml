# Ablation: both rewards. ppo_dreamer (state ++ imagined subgoal frame as input) trained
# on the pixel reward plus the kitchen's sparse task reward (env.kwargs.sparse_reward_scale
# weighs the sparse term, 1 by default: one per completed task).
#
# - vs ppo_dreamer: only the sparse term is added, so the gap is what the task signal
#   adds to the pixel reward (the pixel reward alone never says the task is done).
# - vs ppo_dreamer_input: only the pixel term is added to the sparse reward.
# - Beside the 2 × 2 of ppo_dreamer.yaml.
base: ppo_dreamer.yaml
variant: ppo_dreamer_sparse
env:
  kwargs:
    reward_type: pixel+sparse
