"""Silence gymnasium-robotics' import-time notice about the Adroit envs' rewards.

gymnasium-robotics prints the notices that ``farama_notifications`` holds for its
version to stderr when it is first imported (a ``print``, not a warning, so a warnings
filter cannot catch it). Its 1.2.1–1.4.2 notice is about the Adroit hand envs' reward
change in v1.2.1; this project uses FrankaKitchen only, so that notice would be noise
on every command. Only that notice is dropped: any other stays and prints.
"""

from __future__ import annotations

import sys

# Words of the notice that say what it is about; a future notice with other news keeps
# printing.
ADROIT_NOTICE_MARKERS = ("AdroitHand", "reward functions were updated in v1.2.1")


def is_adroit_reward_notice(text: str) -> bool:
    return all(marker in text for marker in ADROIT_NOTICE_MARKERS)


def silence_adroit_reward_notice() -> None:
    """Remove the Adroit reward notice from ``farama_notifications`` before
    gymnasium-robotics reads it. Must run before gymnasium-robotics is first imported
    (``src/__init__.py`` runs it); afterwards the notice has already been printed."""
    if "gymnasium_robotics" in sys.modules:
        return
    try:
        from farama_notifications import notifications
    except ImportError:  # gymnasium-robotics then prints nothing either
        return
    by_version = notifications.get("gymnasium_robotics", {})
    for version in [v for v, text in by_version.items() if is_adroit_reward_notice(str(text))]:
        del by_version[version]
