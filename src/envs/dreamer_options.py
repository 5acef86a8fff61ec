"""The options of ``DreamerKitchen-v0`` that take one of a few values, as types (the rl
config parser refuses any other by the signature of
:class:`~src.envs.dreamer_kitchen.DreamerKitchenEnv`), and the checks the env runs on
them and their combinations before it builds anything (gymnasium.make checks no types)."""

from __future__ import annotations

from typing import Literal, get_args

from src.envs.frame_models import resolve_condition

RENDER_MODES = ("rgb_array",)
# The values of goal_source and reward_type, as types: the rl config parser refuses any
# other by the signature of DreamerKitchenEnv, and the env itself by the tuples.
GoalSource = Literal["diffusion", "current", "none"]
RewardType = Literal["sparse", "pixel", "pixel+sparse", "shaped"]
# How the observation shows the goal (and so what the goal reward measures): the frames,
# or a frame encoder's z of them. Where the shaped reward's potential is measured.
GoalRepresentation = Literal["pixels", "latent"]
Potential = Literal["pixel", "latent"]
GOAL_SOURCES: tuple[str, ...] = get_args(GoalSource)
REWARD_TYPES: tuple[str, ...] = get_args(RewardType)
GOAL_REPRESENTATIONS: tuple[str, ...] = get_args(GoalRepresentation)
POTENTIALS: tuple[str, ...] = get_args(Potential)


def check_options(
    goal_source: str,
    reward_type: str,
    goal_interval: int,
    shaping_gamma: float | None,
    subgoal_condition: str,
    render_mode: str | None,
) -> None:
    """Raise a ``ValueError`` naming the kwarg for a value or a combination the env does
    not take. gymnasium.make checks no types, so the Literal values are checked here too."""
    if goal_source not in GOAL_SOURCES:
        raise ValueError(f"goal_source must be one of {GOAL_SOURCES}, got {goal_source!r}")
    if reward_type not in REWARD_TYPES:
        raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
    if goal_source == "none" and reward_type != "sparse":
        raise ValueError(
            f"goal_source='none' has no subgoal frame to reward; use reward_type='sparse' "
            f"(got {reward_type!r})"
        )
    if reward_type == "shaped":
        if goal_source != "diffusion":
            raise ValueError(
                "reward_type='shaped' shapes by the dream and needs goal_source='diffusion' "
                f"(got {goal_source!r}; with 'current' the potential −d(I, I) is 0 everywhere)"
            )
        if shaping_gamma is None or not 0 < shaping_gamma <= 1:
            raise ValueError(
                "reward_type='shaped' needs shaping_gamma, the agent's discount in (0, 1] "
                f"(got {shaping_gamma!r}); `python -m src.cli rl` passes ppo.gamma / sac.gamma"
            )
    if not isinstance(goal_interval, int) or goal_interval < 1:
        raise ValueError(f"goal_interval must be an int ≥ 1, got {goal_interval!r}")
    if render_mode not in (None, *RENDER_MODES):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    resolve_condition(subgoal_condition, None)  # refuses an unknown subgoal_condition


def check_latent_options(
    goal_source: str, reward_type: str, goal_representation: str, potential: str
) -> None:
    """Raise a ``ValueError`` naming the kwarg for a latent option the env does not take."""
    if goal_representation not in GOAL_REPRESENTATIONS:
        raise ValueError(
            f"goal_representation must be one of {GOAL_REPRESENTATIONS}, got "
            f"{goal_representation!r}"
        )
    if potential not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS}, got {potential!r}")
    if potential == "latent" and reward_type != "shaped":
        raise ValueError(
            f"potential='latent' is the shaped reward's potential; with reward_type="
            f"{reward_type!r} it would change nothing: pass reward_type='shaped', or "
            "goal_representation='latent' for the latent form of the goal reward"
        )
    if goal_representation == "latent" and goal_source == "none":
        raise ValueError(
            "goal_representation='latent' shows a goal the env does not have with "
            "goal_source='none'; pass goal_source='diffusion' or 'current'"
        )
