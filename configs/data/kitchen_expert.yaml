# Scripted-expert kitchen dataset that starts every task from many states: each of the 60
# episodes does a random subset of 1-4 of the expert's 5 tasks in a random order, so
# every task is demonstrated from the reset state and after other tasks are done
# (`collect` prints the count of each). Every state carries the task in progress (Minari
# episode metadata `task_in_progress`), which the task-conditioned subgoal model learns
# from. v1: v0 ran microwave → kettle → bottom burner → light switch in every episode.
dataset_id: dreamer/kitchen-expert-v1
tasks:
  - kettle
  - microwave
  - light switch
  - slide cabinet
  - bottom burner
shuffle_tasks: true
tasks_per_episode: [1, 4]
episodes: 60
seed: 0
max_steps: 500
robot_noise_ratio: 0.01
object_noise_ratio: 0.0005
author: Dreamer Policy
