# SAC + hindsight relabelling on the image goals: HerReplayBuffer replaces a transition's
# subgoal frame (desired_goal) by a frame the agent reached later in the episode
# (achieved_goal), and DreamerKitchenEnv.compute_reward scores it with the same pixel
# reward as step(), so missed imagined subgoals still teach reaching real frames.
#
# - Env: as ppo_dreamer.yaml (default model, subgoal every 5 steps, pixel reward).
# - With --env.kwargs.reward_type pixel+sparse the buffer keeps each transition's infos
#   (copy_info_dict), so a relabelled transition keeps its sparse task term, at the cost
#   of one info dict per stored transition and a deepcopy per sampled batch.
# - Policy: MultiInputPolicy with every key flattened into one vector (the paper's MLP
#   input; HER needs the Dict observation). Frames stay uint8 in the replay buffer.
# - Replay sized for 24 GB: at the default model's 64 px one transition stores
#   observation and next observation, each 59 float64 + 2 frames of 64x64 uint8
#   = 8664 B, so 17.3 kB, and 1e6 transitions ≈ 17.3 GB. With a 120 px model a
#   transition is 58.5 kB: use --sac.buffer_size 400000 (≈ 23.4 GB).
# - No VecNormalize: see sac_state.yaml.
# - torch_threads 2: the single env steps in the training process, so of the 2 CPUs a
#   sweep trial holds the second would idle; torch uses it for the updates
#   (196 → 114 ms per update, 0.58 of the time, on an idle machine:
#   scripts/time_sac_update.py --config configs/rl/sac_her_dreamer.yaml
#   --setting "--torch_threads 1 --policy.first_layer_dtype float32 --policy.optimizer_kwargs {}"
#   --setting "--torch_threads 2 --policy.first_layer_dtype float32 --policy.optimizer_kwargs {}").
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
# - 280-step episodes, kettle: see ppo_state.yaml (every kettle variant uses 280).
# - Four-task set: --env.tasks '[microwave, kettle, bottom burner, light switch]'.
variant: sac_her_dreamer
algo: sac
env:
  id: DreamerKitchen-v0
  tasks: [kettle]
  max_episode_steps: 280
  kwargs:
    goal_source: diffusion
    goal_interval: 5
    reward_type: pixel
  observation: dict
  n_envs: 1
  vec_env: dummy
  normalize: false
policy:
  name: MultiInputPolicy
  net_arch: {pi: [256, 256], qf: [256, 256]}
  activation: relu
  features_extractor: flatten
  first_layer_dtype: auto
  optimizer_kwargs: {fused: true}
sac:
  learning_rate: 3.0e-4
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  her: true
  n_sampled_goal: 4
  goal_selection_strategy: future
# Evaluation: 10 episodes every 16,384 env steps (8 PPO rollouts of 2,048: evaluations fall
# on rollout boundaries, on one grid for every variant). Its cost in the worst case, where
# no episode ends early: 10 × 280 = 2,800 steps per 16,384 = 17.1 %; with the evaluation at
# the end and a GIF episode every 65,536 steps, 100k steps (100,352 in whole rollouts) pay
# 7 × 2,800 + 280 = 19.8 %, 150k (151,552) pay 10 × 2,800 + 2 × 280 = 18.8 %: ≤ 20 %.
eval:
  freq: 16384
  episodes: 10
  gif_freq: 65536
total_timesteps: 100000
# Every 8,192 steps, as the PPO configs. A checkpoint also holds the replay buffer's
# filled rows (npz, src/rl/replay_buffer.py), so a resumed run keeps learning from what
# it stored: 17.4 kB per transition (the 17.3 kB above, actions, reward, done, timeout,
# HER's episode start and length), 2.6 GB at 150k steps; the latest and previous
# checkpoints are kept, so a run holds up to twice that.
checkpoint_freq: 8192
torch_threads: 2
