# Potential-based dream shaping with the dream as input: ppo_dreamer_input (state ++
# imagined subgoal frame) trained on the sparse task reward plus
# λ(γΦ(s_{t+1}) − Φ(s_t)), Φ(s) = −d(I, Î), the pixel distance between the frame and the
# dream the observation shows (reward_type shaped, src/envs/dreamer_kitchen.py). Shaping
# of this form leaves the sparse task's optimal policy unchanged (Ng, Harada & Russell
# 1999); the pixel reward of ppo_dreamer does not.
#
# - vs ppo_dreamer_input: only the reward differs (shaped instead of sparse), so the gap
#   is what the shaping term adds given the dream in the input.
# - vs ppo_state: the dream is added to the input and the shaping to the reward; with
#   ppo_dreamer_input and ppo_state_shaped the two parts are separated.
# - vs ppo_dreamer: the dense term is the potential difference instead of −d(I_{t+1}, Î_t),
#   and the sparse task reward is paid.
# - γ is ppo.gamma (the training code passes it to the env); λ is the env's default
#   shaping_scale (its measurement: src/envs/dreamer_kitchen.py).
base: ppo_dreamer.yaml
variant: ppo_dreamer_shaped
env:
  kwargs:
    reward_type: shaped
