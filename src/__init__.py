"""Dreamer Policy: imagined visual subgoals for reinforcement learning on FrankaKitchen.

Stages, one package each, arrows in one direction:
``kitchen`` → ``data`` → ``diffusion`` → ``envs`` → ``rl``; ``cli`` is the entry point.
"""

__version__ = "0.1.0"
