# ppo_state on the paper's four-task kitchen (the state-only baseline, sparse reward):
# tasks_to_complete = [microwave, kettle, bottom burner, light switch] in one episode.
# It isolates nothing new: it is ppo_state.yaml with the task set, the episode limit and
# the evaluation grid of the four-task study (overlays/four_tasks.yaml says why each;
# configs/sweeps/four_tasks.yaml compares ppo_state, ppo_dreamer_input and
# ppo_dreamer_shaped on it), and its baseline.
base: [ppo_state.yaml, overlays/four_tasks.yaml]
variant: ppo_state_four_tasks
