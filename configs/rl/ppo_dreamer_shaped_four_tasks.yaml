# ppo_dreamer_shaped on the paper's four-task kitchen (the dream as input, sparse reward
# plus potential-based dream shaping): tasks_to_complete = [microwave, kettle, bottom
# burner, light switch] in one episode, dreams conditioned on the first task not yet
# done (the env's default with the task-conditioned model). It isolates nothing new: it
# is ppo_dreamer_shaped.yaml with the task set, the episode limit and the evaluation
# grid of the four-task study (configs/sweeps/four_tasks.yaml, which compares ppo_state,
# ppo_dreamer_input and ppo_dreamer_shaped on it).
#
# - 600-step episodes: the scripted expert completes the sequence at step 360.5 on
#   average, 407 at most, in 29 of 30 seeds (bottom burner missed once): `python -m
#   src.cli bench expert --tasks microwave kettle "bottom burner" "light switch"
#   --sequence --seeds 30 --max_steps 1000` (AMD EPYC, AVX2, 2 cores shared; 103 s).
#   600 is 1.5x its longest episode.
# - Evaluation every 32,768 steps (10 episodes): a failing episode now runs 600 steps,
#   and 10 x 600 = 6,000 steps per 16,384 would be 37 % of the training steps; per
#   32,768 it is 18 %, within Figure 4's 20 %.
# - The sparse reward counts each task when it is done (0-4 per episode): the study's
#   metric is tasks completed per evaluation episode (eval/sparse_return).
base: ppo_dreamer_shaped.yaml
variant: ppo_dreamer_shaped_four_tasks
env:
  tasks: [microwave, kettle, bottom burner, light switch]
  max_episode_steps: 600
eval:
  freq: 32768
