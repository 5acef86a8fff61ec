# Scripted-expert kitchen dataset: the multitask set of the design notes, in the order
# of D4RL's kitchen-mixed. 11 episodes of about 320-400 steps give about 3,900 frame
# pairs at k = 5 after truncating each episode at its last task completion (the paper
# had about 3,800); collecting takes about 15 s on 2 cores.
dataset_id: dreamer/kitchen-expert-v0
tasks:
  - microwave
  - kettle
  - bottom burner
  - light switch
shuffle_tasks: false
episodes: 11
seed: 0
max_steps: 500
robot_noise_ratio: 0.01
object_noise_ratio: 0.0005
author: Dreamer Policy
