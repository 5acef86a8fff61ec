# Ablation: the pixel reward only. PPO on the 59-dim state alone, trained on ppo_dreamer's
# pixel reward towards the imagined subgoal, -‖I_{t+1} - Î_t‖₂ / √(H·W), which the
# policy never sees.
#
# - vs ppo_state: only the reward differs (pixel instead of sparse); both see the same
#   state, so the gap is what the dense reward buys on its own.
# - vs ppo_dreamer: only the input differs (no subgoal frame), so the gap is what
#   seeing the subgoal adds to its reward.
# - Why not the current frame in the input: that would change the input against
#   ppo_state too (and make this ppo_image with another reward), two changes at once.
# - The 2 × 2 it is a cell of: ppo_dreamer.yaml.
base: ppo_dreamer.yaml
variant: ppo_dreamer_reward
env:
  observation_keys: [observation]
