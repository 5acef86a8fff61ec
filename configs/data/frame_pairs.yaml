# Frame pairs as the paper makes them: 120 px grayscale, k = 5, the first 5 episodes,
# each truncated at its last task completion.
# python -m src.cli pairs --config configs/data/frame_pairs.yaml --preview outputs/pairs.png
pairs:
  dataset_id: dreamer/kitchen-expert-v1
  k: 5
  num_episodes: 5
  image_size: 120
  render_preset: lite
  tasks: null   # null: the tasks of the dataset's desired_goal
cache_dir: .cache/frame_pairs
