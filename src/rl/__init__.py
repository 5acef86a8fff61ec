"""RL stage: training an SB3 agent from a YAML config and using the agent it gives.

- ``config``, ``train`` (a run's lifecycle), ``factories`` (its envs and model),
  ``policies``, ``callbacks``, ``evaluations``, ``playback``, ``hparams``: training;
- ``evaluate``, ``export_policy``: a saved policy scored, or shipped on its own;
- ``runs/``: what a run keeps on disk to resume exactly (checkpoints, replay buffer,
  run state, the directory's lock);
- ``records/``: what a run records of itself for studies (fingerprint, commits, the
  clock), never read by its learning.

Entry point: ``python -m src.cli rl``. The studies over runs are in ``src/study``.
"""
