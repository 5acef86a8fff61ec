"""``DreamerKitchen-v0``: registered on import (``import src.envs``).

Gymnasium 1.x no longer loads third-party plugins from entry points, so the id exists
once this package is imported — or with no import at all through Gymnasium's module
syntax, ``gymnasium.make("src.envs:DreamerKitchen-v0")``, which imports it.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "DreamerKitchen-v0"


def register_envs() -> None:
    """Register the project's envs with Gymnasium (idempotent)."""
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="src.envs.dreamer_kitchen:DreamerKitchenEnv",
            # FrankaKitchen-v1's episode length; experiment configs may shorten it with
            # gymnasium.make(..., max_episode_steps=n).
            max_episode_steps=280,
        )


def make_dreamer_kitchen(**kwargs):
    """``gymnasium.make("DreamerKitchen-v0", **kwargs)`` as a module-level function, so it
    pickles by reference into SB3's subprocess workers (which then import this package)."""
    import gymnasium

    return gymnasium.make(ENV_ID, **kwargs)


register_envs()
