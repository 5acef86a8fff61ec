"""A run on disk: its checkpoints (weights, optimizer state, VecNormalize statistics,
replay buffer), the exact state of its envs and random generators, the model and state
rebuilt from them on resume (``resume``), and the lock that keeps one training process
to a run directory. All of it decides how a resumed run goes on, so it is learning code
(``src.rl.records.fingerprint`` hashes it)."""
