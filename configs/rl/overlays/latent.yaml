# What every latent variant shares (issue 51): the goals shown and measured in the frame
# encoder φ's z ∈ R^64 instead of 4,096 pixels. Not a variant: a base of the *_latent
# configs and of ppo_vision*.
#
# - The encoder is pinned by name, not left to the env's default, so a later default
#   does not change what these variants are: the time-contrastive (VIP) encoder chosen in
#   results/encoder/README.md (bench encoder on the held-out test episodes, and the order
#   stated in docs/encoder.md before measuring). Its bytes join the run's fingerprint.
# - VecNormalize normalises z like the state (PPO variants: base/ppo.yaml normalize
#   true): z is 64 dense features, not pixels, whose per-pixel statistics would magnify
#   one grey level of change (src/rl/factories.py).
env:
  kwargs:
    goal_representation: latent
    encoder: encoder_time_contrastive.safetensors
