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
# - torch_threads 2 (base/sac.yaml), first_layer_dtype auto (bfloat16 first layers where
#   the CPU or GPU has bfloat16 units, float32 where torch would only emulate them;
#   rl.log says which), fused Adam and policy.lean_actor_update (the default of every SAC
#   config): each makes an update cheaper; the figures, their commands
#   (`python -m src.cli bench sac_update`, `bench precision`) and machines are in
#   docs/performance.md, "SAC updates".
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
