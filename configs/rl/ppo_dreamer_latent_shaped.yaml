# ppo_dreamer_latent plus potential-based shaping in the latent: the sparse task reward
# plus λ(γΦ(s_{t+1}) − Φ(s_t)), Φ(s) = −‖z(I) − z(Î)‖₂/√64 (reward_type shaped,
# potential latent: src/envs/dreamer_kitchen.py). VIP trains φ so that this distance acts
# as a value (Ma et al. 2023); the shaping leaves the sparse task's optimal policy as it is.
#
# - vs ppo_dreamer_latent: only the shaping term is added;
# - vs ppo_dreamer_shaped (results/shaping/): the potential measured in z instead of
#   pixels, and the dream shown as z.
# - λ = 0.1, fixed before the study from one measurement, so that the shaping has the
#   pixel shaping's size (λ = 1 in pixel units): on the expert's 5-step frame pairs (8
#   episodes of dreamer/kitchen-expert-v1, 64 px, 1,210 pairs) the median latent distance
#   is 9.37 times the median pixel distance (1.463 against 0.156; docs/encoder.md, "In the
#   env"), and 1/9.37 ≈ 0.1.
# - The potential needs z(I) of every state: each env renders and encodes every step.
base: ppo_dreamer_latent.yaml
variant: ppo_dreamer_latent_shaped
env:
  kwargs:
    reward_type: shaped
    potential: latent
    shaping_scale: 0.1
