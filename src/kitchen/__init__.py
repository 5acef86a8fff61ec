"""FrankaKitchen facts: state ⇄ sim mapping, task success, renderer, scripted expert.

The lowest stage: it knows nothing of frame pairs, diffusion or RL. (Headless GL is
selected by ``src/__init__.py``, before any of this package's MuJoCo imports.)
"""
