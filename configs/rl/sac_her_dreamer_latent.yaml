# The paper's Figure 1 in latent space: SAC + HER on latent goals, the dream shown as
# z(Î) and the reward −λ‖z(I_{t+1}) − z(Î_t)‖₂/√64, the latent form of eq. 4
# (goal_representation latent, reward_type pixel). HER relabels a transition's desired
# goal with an achieved z(I) of later in the episode, and DreamerKitchenEnv.compute_reward
# recomputes the reward from those latents as step() computed it (as RIG does, Nair et
# al. 2018).
#
# - vs sac_her_dreamer: the goals in z (64 numbers a goal instead of 4,096 pixels), so the
#   policy's input is 59 + 64 + 64 = 187 numbers wide instead of 8,251; the same algorithm,
#   subgoal model and relabelling.
# - vs sac_state: the dream and its goal reward, the same algorithm.
# - λ = 0.1 (pixel_reward_scale), fixed before the study by the measurement that sets
#   ppo_dreamer_latent_shaped's λ: the expert's 5-step moves then cost about what they
#   cost under the pixel reward (median 0.146 against 0.156 a step).
# - Replay: one transition stores observation and next observation, each 59 float64 + 2
#   × 64 float32 = 984 B, so about 2 kB with actions and flags: 1e6 transitions ≈ 2 GB,
#   a checkpoint's replay rows at 150k steps ≈ 0.3 GB (sac_her_dreamer: 17.4 kB, 2.6 GB).
# - first_layer_dtype float32: bfloat16 first layers paid for themselves on the 8,251-wide
#   input of sac_her_dreamer; on 187 numbers the first layer is a small part of an update,
#   and float32 is the same on every CPU kind.
# - The shared latent settings (the encoder, pinned): overlays/latent.yaml.
base: [sac_her_dreamer.yaml, overlays/latent.yaml]
variant: sac_her_dreamer_latent
env:
  kwargs:
    pixel_reward_scale: 0.1
policy:
  first_layer_dtype: float32
