"""The one place that maps FrankaKitchen's 59-dim observation to and from sim state.

Layout (FrankaKitchen-v1 ``observation``): robot qpos (9), robot qvel (9), object qpos
(21), object qvel (20). The sim has nq = 30 (9 robot + 21 object) and nv = 29
(9 robot + 20 object: the kettle's free joint has 7 qpos but 6 qvel).
"""

from __future__ import annotations

import numpy as np

OBS_DIM = 59
NQ = 30
NV = 29
ROBOT_QPOS = slice(0, 9)
ROBOT_QVEL = slice(9, 18)
OBJECT_QPOS = slice(18, 39)
OBJECT_QVEL = slice(39, 59)


def _check_observation(observation: np.ndarray) -> np.ndarray:
    observation = np.asarray(observation, dtype=np.float64)
    if observation.shape[-1] != OBS_DIM:
        raise ValueError(
            f"expected FrankaKitchen observations with {OBS_DIM} values in the last axis "
            f"(robot qpos 9, robot qvel 9, object qpos 21, object qvel 20), got shape "
            f"{observation.shape}; is this a kitchen dataset's `observation` array?"
        )
    return observation


def observation_to_qpos(observation: np.ndarray) -> np.ndarray:
    """Sim qpos (…, 30) from observations (…, 59)."""
    observation = _check_observation(observation)
    return np.concatenate([observation[..., ROBOT_QPOS], observation[..., OBJECT_QPOS]], axis=-1)


def observation_to_qvel(observation: np.ndarray) -> np.ndarray:
    """Sim qvel (…, 29) from observations (…, 59)."""
    observation = _check_observation(observation)
    return np.concatenate([observation[..., ROBOT_QVEL], observation[..., OBJECT_QVEL]], axis=-1)


def qpos_qvel_to_observation(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The noise-free 59-dim observation of a sim state (inverse of the two above)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    qvel = np.asarray(qvel, dtype=np.float64)
    if qpos.shape[-1] != NQ or qvel.shape[-1] != NV:
        raise ValueError(
            f"expected qpos (…, {NQ}) and qvel (…, {NV}), got {qpos.shape}, {qvel.shape}"
        )
    return np.concatenate([qpos[..., :9], qvel[..., :9], qpos[..., 9:], qvel[..., 9:]], axis=-1)
