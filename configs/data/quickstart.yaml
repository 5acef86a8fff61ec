# A minutes-long dataset for the quickstart: a few short kettle-only episodes.
dataset_id: dreamer/kitchen-quickstart-v0
tasks:
  - kettle
episodes: 5
seed: 0
max_steps: 120
author: Dreamer Policy
description: >-
  Quickstart subset: scripted-expert FrankaKitchen-v1 episodes of the kettle task only
  (src.kitchen.expert); each episode terminates when the kettle counts as moved.
