"""RL stage: SB3 agents trained from YAML configs (``train``), their callbacks, and the
comparison of runs (``compare``). Entry points: ``python -m src.cli rl`` and ``compare``."""
