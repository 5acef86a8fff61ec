# Ablation without imagination: PPO on the state ++ the *current* frame, sparse reward.
#
# The same MLP input shape as ppo_dreamer (state ++ one frame in [-1, 1]), but the frame
# is I_t itself, the current view at every step (observation_keys: achieved_goal; no
# model, goal_source current), so any gain of ppo_dreamer_input over this run comes from
# the imagined subgoal, not from seeing pixels. The reward is the kitchen's sparse task
# reward: a pixel reward towards the current frame would only reward standing still.
#
# - PPO settings: base/ppo.yaml; VecNormalize on the state only, the frame enters the
#   flat input in [-1, 1]. Nothing is imagined, so the 2 workers only step and render.
# - Frames at 64 px, the default subgoal model's size, so inputs match ppo_dreamer.
base: base/ppo.yaml
variant: ppo_image
env:
  id: DreamerKitchen-v0
  kwargs:
    goal_source: current
    reward_type: sparse
    image_size: 64
  observation: flat
  observation_keys: [observation, achieved_goal]
