# SAC + hindsight relabelling on the image goals: HerReplayBuffer replaces a transition's
# subgoal frame (desired_goal) by a frame the agent reached later in the episode
# (achieved_goal), and DreamerKitchenEnv.compute_reward scores it with the same pixel
# reward as step(), so missed imagined subgoals still teach reaching real frames.
#
# - vs sac_state: the dreamer's input and reward (imagined subgoal frame, pixel reward)
#   with HER's relabelling, the same algorithm; vs ppo_dreamer: the algorithm (off-policy
#   with relabelling), the same subgoals and reward.
# - Env: as ppo_dreamer.yaml (default model, subgoal every 5 steps, pixel reward), with
#   the Dict observation HER needs.
# - With --env.kwargs.reward_type pixel+sparse the buffer keeps each transition's infos
#   (copy_info_dict), so a relabelled transition keeps its sparse task term, at the cost
#   of one info dict per stored transition and a deepcopy per sampled batch.
# - Policy: MultiInputPolicy with every key flattened into one vector (the paper's MLP
#   input; HER needs the Dict observation). Frames stay uint8 in the replay buffer.
# - Replay sized for 24 GB: at the default model's 64 px one transition stores
#   observation and next observation, each 59 float64 + 2 frames of 64x64 uint8
#   = 8664 B, so 17.3 kB, and 1e6 transitions ≈ 17.3 GB. With a 120 px model a
#   transition is 58.5 kB: use --sac.buffer_size 400000 (≈ 23.4 GB).
# - A checkpoint's replay rows: 17.4 kB per transition (the 17.3 kB above, actions,
#   reward, done, timeout, HER's episode start and length), 2.6 GB at 150k steps; the
#   latest and previous checkpoints are kept, so a run holds up to twice that.
# - torch_threads 2 (base/sac.yaml): 196 → 114 ms per update, 0.58 of the time, on an
#   idle machine: scripts/time_sac_update.py --config configs/rl/sac_her_dreamer.yaml
#   --setting "--torch_threads 1 --policy.first_layer_dtype float32 --policy.optimizer_kwargs {}"
#   --setting "--torch_threads 2 --policy.first_layer_dtype float32 --policy.optimizer_kwargs {}".
# - first_layer_dtype auto (bfloat16 where the CPU or GPU has bfloat16 units, else
#   float32; rl.log says which) and fused Adam: the first layer of each of the five MLPs
#   (actor, two critics, two targets) reads the 8,251 flat inputs and does nearly all of
#   an update's multiply-adds; in bfloat16 it runs on the CPU's AMX units, its weights,
#   gradients and Adam state staying float32. On an Intel CPU with AMX, updates took 0.46
#   of the float32 time (75.0 against 164.6 ms, bfloat16 alone 0.55; 5 × 10 updates
#   each, alternating, beside a running trial: scripts/time_sac_update.py --repeats 5
#   --steps 10 --setting "--policy.first_layer_dtype float32 --policy.optimizer_kwargs {}"
#   --setting "--policy.first_layer_dtype bfloat16 --policy.optimizer_kwargs {}"
#   --setting "--policy.first_layer_dtype bfloat16"; this and the thread timing above
#   predate policy.lean_actor_update, README), so a seed fits in fewer sessions. On 256
#   real observations with the same weights, the Q-values differ from float32's by
#   0.29 % of their largest magnitude, the critic's
#   and actor's gradients by 0.58 % and 0.45 % of their norms, the mean actions by
#   ≤ 4.5e-4 (scripts/bfloat16_drift.py; tests/test_rl.py checks the Q-values and the
#   critic's gradient on a tiny model).
#   On a CPU without bfloat16 units (AMX or AVX512-BF16) torch emulates bfloat16: an
#   AMD EPYC with AVX2 took 7.3x as long for the first layer's product in bfloat16
#   (scripts/time_bfloat16.py), so "auto" chooses float32 there.
# - policy.lean_actor_update (true, the default of every SAC config): the actor's update
#   skips the critic's weight gradients and all but the actions' columns of its input
#   gradient; SB3's updates, 0.74 of the time in float32 on that EPYC (README).
base: base/sac.yaml
variant: sac_her_dreamer
env:
  id: DreamerKitchen-v0
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
  observation: dict
policy:
  name: MultiInputPolicy
  features_extractor: flatten
  first_layer_dtype: auto
  optimizer_kwargs: {fused: true}
sac:
  her: true
  n_sampled_goal: 4
  goal_selection_strategy: future
