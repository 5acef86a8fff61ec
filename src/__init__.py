"""Dreamer Policy: imagined visual subgoals for reinforcement learning on FrankaKitchen.

Stages, one package each, arrows in one direction:
``kitchen`` → ``data`` → ``diffusion`` → ``envs`` → ``rl``; ``cli`` is the entry point.
"""

from src.kitchen.gl import configure_headless_gl
from src.kitchen.notices import silence_adroit_reward_notice

# MuJoCo fixes its GL backend when it is first imported, and several of our modules'
# dependencies (gymnasium_robotics, gymnasium's MuJoCo envs) import it; choosing the
# headless backend here, in the package's first import, means none can come first.
configure_headless_gl()
# gymnasium-robotics prints a notice about envs we do not use when first imported.
silence_adroit_reward_notice()

__version__ = "0.1.0"
