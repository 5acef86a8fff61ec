# The paper's four-task kitchen as a switch over any kettle variant: tasks_to_complete =
# [microwave, kettle, bottom burner, light switch] in one episode, with the episode limit
# and the evaluation grid that the longer episodes need. An overlay, not a variant (it
# names none, so it does not run alone): a variant lists it after its own base,
#
#   base: [ppo_state.yaml, overlays/four_tasks.yaml]
#
# and its values win over that base's (configs/rl/*_four_tasks.yaml, the variants of
# configs/sweeps/four_tasks.yaml).
#
# - 600-step episodes: the kettle's 280 would cut the scripted expert's sequence short;
#   600 leaves room beyond its longest episode (its steps per task and the command:
#   docs/rl.md, "The four-task episode length").
# - Evaluation every 32,768 steps (10 episodes): a failing episode now runs 600 steps,
#   and 10 x 600 = 6,000 steps per 16,384 would be 37 % of the training steps; per
#   32,768 it is 18 %, within Figure 4's 20 % (base/common.yaml).
# - The sparse reward counts each task when it is done (0-4 per episode): the study's
#   metric is tasks completed per evaluation episode (eval/sparse_return).
env:
  tasks: [microwave, kettle, bottom burner, light switch]
  max_episode_steps: 600
eval:
  freq: 32768
