# The paper's method: PPO on the state ++ the imagined subgoal frame, rewarded by the
# pixel distance to it, -‖I_{t+1} - Î_t‖₂ / √(H·W). The ablations (ppo_dreamer_*.yaml)
# start from this file and change one thing each.
#
# - Subgoals from the env's default model (checkpoints/subgoal_patch2_distill.safetensors
#   since 2026-12-24, 64 px; before, subgoal_cpu.safetensors, which the runs of
#   results/figure4, shaping and four_tasks dreamed with: their PLAN.md and
#   fingerprints name it, and their sweeps pin it); another one with
#   --env.kwargs.checkpoint PATH. A new subgoal every 5 steps, the
#   horizon the model was trained to imagine (pairs k = 5), toward the task in progress,
#   imagined with the env's default sampler and steps (docs/env.md, bench sampler), in
#   float32 (below).
# - Trained on the pixel reward only, evaluated like every variant on the kitchen's
#   sparse success (eval/success_rate).
# - PPO settings: base/ppo.yaml; VecNormalize on the state only, the subgoal frame enters
#   the flat input in [-1, 1].
#
# The 2 × 2 of the method's two parts (the dreamer cells on DreamerKitchen-v0 with the
# same subgoals: shipped default model, a new one every 5 steps; ppo_state on
# FrankaKitchen-v1, the same 59-dim state), all evaluated on the kitchen's sparse success:
#
#                       sparse reward         pixel reward
#   state               ppo_state             ppo_dreamer_reward
#   state ++ subgoal    ppo_dreamer_input     ppo_dreamer
#
# with ppo_dreamer_sparse (state ++ subgoal, pixel + sparse) beside them and ppo_image
# (state ++ the current frame, sparse) as the control for seeing pixels at all.
base: base/ppo.yaml
variant: ppo_dreamer
env:
  id: DreamerKitchen-v0
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
    # float32 dreams on every CPU (the env's default since 2026-12-24; pinned here since
    # 2026-12-17, when the default was "auto", bfloat16 where the CPU has the units): a
    # study's runs then dream the same way on the machines without them and on those with
    # them (the two precisions' dreams gave the shipped agent different scores:
    # checkpoints/README.md).
    sampler_precision: 32
  observation: flat
  observation_keys: [observation, desired_goal]
  # Both cores: 2 envs in 2 worker processes, each imagining its own subgoals with its
  # own copy of the model while the other steps (imagination in_env); this process
  # only learns. Faster than one batched model in this process, which leaves the
  # workers idle while it dreams (bench train --imagination batched in_env:
  # docs/performance.md, "Training speed").
  imagination: in_env
