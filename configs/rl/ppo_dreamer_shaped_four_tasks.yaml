# ppo_dreamer_shaped on the paper's four-task kitchen (the dream as input, sparse reward
# plus potential-based dream shaping): tasks_to_complete = [microwave, kettle, bottom
# burner, light switch] in one episode, dreams conditioned on the first task not yet
# done (the env's default with the task-conditioned model). It isolates nothing new: it
# is ppo_dreamer_shaped.yaml with the task set, the episode limit and the evaluation
# grid of the four-task study (overlays/four_tasks.yaml says why each;
# configs/sweeps/four_tasks.yaml compares ppo_state, ppo_dreamer_input and
# ppo_dreamer_shaped on it).
base: [ppo_dreamer_shaped.yaml, overlays/four_tasks.yaml]
variant: ppo_dreamer_shaped_four_tasks
