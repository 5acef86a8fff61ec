"""FrankaKitchen facts: state ⇄ sim mapping, task success, renderer, scripted expert.

The lowest stage: it knows nothing of frame pairs, diffusion or RL.
"""

from src.kitchen.gl import configure_headless_gl

configure_headless_gl()
