# Potential-based dream shaping without the dream in the input: PPO on the 59-dim state
# alone, trained on ppo_dreamer_shaped's reward (sparse + λ(γΦ(s_{t+1}) − Φ(s_t)),
# Φ = −d(I, Î) toward the imagined subgoal, which this policy never sees).
#
# - vs ppo_state: only the reward differs (the same 59-dim state, sparse reward plus
#   the shaping term), so the gap is what the dream-shaped reward buys on its own. This
#   is the variant that isolates the reward.
# - vs ppo_dreamer_shaped: only the input differs (no dream frame).
# - The potential is a function of the env's state (kitchen, dream shown, step within
#   the goal interval), so the shaping stays potential-based; to this policy the dream is
#   hidden, and its value function cannot see where Φ comes from.
base: ppo_dreamer_shaped.yaml
variant: ppo_state_shaped
env:
  observation_keys: [observation]
