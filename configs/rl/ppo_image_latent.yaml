# The control for the latent dream: PPO on the state ++ z(I), the encoder's code of the
# *current* frame, sparse reward. As ppo_image is to ppo_dreamer_input in pixels, this
# is to ppo_dreamer_latent in z: the same input width (59 + 64), the same encoder, but a
# latent of the present, so any gain of ppo_dreamer_latent over it comes from what the
# dream adds, not from seeing a compact code of the view (P(ppo_dreamer_latent >
# ppo_image_latent) in results/latent/).
#
# - goal_source current (no subgoal model), the frame encoded every step; the shared
#   latent settings: overlays/latent.yaml.
base: [ppo_image.yaml, overlays/latent.yaml]
variant: ppo_image_latent
