"""Frame pairs (I_t, I_{t+k}) rendered from kitchen states, cached on disk.

The cache is one uncompressed ``.npz`` (loads with ``allow_pickle=False``: no code runs
on load) holding each frame once plus index arrays for the pairs, and a JSON header
with everything that changes its content. A cache whose header does not match the
request, whose frames do not match their recorded hash, or that does not open, is
rebuilt with a warning — never used.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from src.data.episodes import (
    KitchenEpisode,
    episode_tasks,
    iter_kitchen_episodes,
    load_minari_dataset,
    pair_offsets,
)
from src.kitchen.render import (
    DEFAULT_RENDER_PRESET,
    KitchenRenderer,
    get_preset,
    render_fingerprint,
)
from src.kitchen.tasks import NO_TASK, TASKS, tasks_in_progress, validate_tasks
from src.utils.io import atomic_path, check_output_dir

DEFAULT_DATASET_ID = "dreamer/kitchen-expert-v1"
# Bump when the cache layout or the way frames are made changes: old caches then
# mismatch their key and are rebuilt.
CACHE_FORMAT_VERSION = 2


ARRAY_NAMES = ("frames", "frame_episode", "current", "future", "task")


def _to_vocabulary(labels: np.ndarray, tasks: list[str]) -> np.ndarray:
    """Indices into ``tasks`` → indices into the kitchen's :data:`TASKS` (NO_TASK kept)."""
    lookup = np.array([TASKS.index(t) for t in tasks] + [NO_TASK], np.int64)
    return lookup[labels]  # NO_TASK = -1 picks the last entry


class CacheError(Exception):
    """A cache file that cannot be used (corrupt, stale or from another request)."""


@dataclass(frozen=True)
class FramePairSpec:
    """Everything a user chooses that changes which pairs are made."""

    dataset_id: str = DEFAULT_DATASET_ID
    k: int = 5
    num_episodes: int | None = 5
    image_size: int = 120
    render_preset: str = DEFAULT_RENDER_PRESET
    tasks: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.k < 1:
            raise ValueError(f"k must be ≥ 1, got {self.k}")
        if self.num_episodes is not None and self.num_episodes < 1:
            raise ValueError(f"num_episodes must be ≥ 1 or null (all), got {self.num_episodes}")
        get_preset(self.render_preset)
        if self.tasks is not None:
            object.__setattr__(self, "tasks", tuple(validate_tasks(self.tasks)))


@dataclass
class FramePairs:
    """Frames of the kept episode steps and the pairs built on them."""

    frames: np.ndarray  # (F, H, W) uint8
    frame_episode: np.ndarray  # (F,) int64: Minari episode id of each frame
    current: np.ndarray  # (P,) int64: frame index of I_t
    future: np.ndarray  # (P,) int64: frame index of I_{t+k}
    # (P,) int64: the task in progress at I_t, an index into TASKS_VOCABULARY (the
    # kitchen's task list), or NO_TASK; read from the states (tasks_in_progress).
    task: np.ndarray
    header: dict

    @property
    def pair_episode(self) -> np.ndarray:
        """(P,) episode id of each pair (both frames come from the same episode)."""
        return self.frame_episode[self.current]

    @property
    def episode_ids(self) -> np.ndarray:
        return np.unique(self.frame_episode)

    def __len__(self) -> int:
        return len(self.current)


def _frames_sha256(frames: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(frames).tobytes()).hexdigest()


def _states_sha256(episodes: list[KitchenEpisode]) -> str:
    digest = hashlib.sha256()
    for episode in episodes:
        digest.update(np.int64(episode.episode_id).tobytes())
        digest.update(np.ascontiguousarray(episode.observations).tobytes())
    return digest.hexdigest()


def cache_key(spec: FramePairSpec, total_episodes: int, total_steps: int, tasks: list[str]) -> dict:
    """The fields a cache must match to be used for ``spec`` (the task labels are part
    of the content: their vocabulary is in the key, their values follow the states).
    A ``num_episodes`` of the dataset's size or more takes every episode, as null does,
    so it is null in the key: one cache for the one content."""
    fields = dataclasses.asdict(spec)
    if fields["num_episodes"] is not None and fields["num_episodes"] >= total_episodes:
        fields["num_episodes"] = None
    return {
        "format_version": CACHE_FORMAT_VERSION,
        **fields,
        "tasks": list(tasks),
        "task_vocabulary": list(TASKS),
        "render": render_fingerprint(spec.render_preset),
        "dataset_total_episodes": int(total_episodes),
        "dataset_total_steps": int(total_steps),
    }


def cache_path(cache_dir: str | Path, key: dict) -> Path:
    """A readable, collision-free file name for ``key``."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    name = key["dataset_id"].replace("/", "__")
    return Path(cache_dir) / f"{name}_k{key['k']}_{key['image_size']}px_{digest}.npz"


def render_frame_pairs(
    episodes: list[KitchenEpisode], spec: FramePairSpec, header: dict, progress: bool = True
) -> FramePairs:
    """Render every kept state once and index the (t, t + k) pairs inside each episode,
    each labelled with the task in progress at t (among the episode's ``tasks``)."""
    frames, frame_episode, current, future, task = [], [], [], [], []
    tasks = header["tasks"]
    offset = 0
    total = sum(len(e.observations) for e in episodes)
    with (
        KitchenRenderer(spec.image_size, spec.render_preset) as renderer,
        tqdm(
            total=total, desc=f"rendering {spec.dataset_id}", unit="frame", disable=not progress
        ) as bar,
    ):
        for episode in episodes:
            episode_frames = np.empty(
                (len(episode.observations), spec.image_size, spec.image_size), np.uint8
            )
            for i, observation in enumerate(episode.observations):
                episode_frames[i] = renderer.render_observation(observation)
                bar.update()
            starts = pair_offsets(len(episode_frames), spec.k)
            labels = tasks_in_progress(episode.observations, tasks)[starts]
            task.append(_to_vocabulary(labels, tasks))
            frames.append(episode_frames)
            frame_episode.append(np.full(len(episode_frames), episode.episode_id, np.int64))
            current.append(offset + starts)
            future.append(offset + starts + spec.k)
            offset += len(episode_frames)
    empty = np.zeros(0, np.int64)
    pairs = FramePairs(
        frames=np.concatenate(frames)
        if frames
        else np.zeros((0, spec.image_size, spec.image_size), np.uint8),
        frame_episode=np.concatenate(frame_episode) if frame_episode else empty,
        current=np.concatenate(current) if current else empty,
        future=np.concatenate(future) if future else empty,
        task=np.concatenate(task) if task else empty,
        header=header,
    )
    pairs.header["frames_sha256"] = _frames_sha256(pairs.frames)
    pairs.header["num_pairs"] = len(pairs)
    return pairs


def save_frame_pairs(path: str | Path, pairs: FramePairs) -> None:
    """Write atomically: a reader sees the old file or the whole new one."""
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(
            tmp,
            frames=pairs.frames,
            frame_episode=pairs.frame_episode,
            current=pairs.current,
            future=pairs.future,
            task=pairs.task,
            header=np.array(json.dumps(pairs.header, sort_keys=True)),
        )


def load_frame_pairs(path: str | Path, expected: dict | None = None) -> FramePairs:
    """Read a cache; raise :class:`CacheError` unless it is whole and matches ``expected``
    (a subset of header fields)."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in ARRAY_NAMES}
            header = json.loads(str(archive["header"]))
    except (
        OSError,
        ValueError,
        KeyError,
        EOFError,
        zipfile.BadZipFile,
        json.JSONDecodeError,
    ) as error:
        raise CacheError(f"cannot read frame-pair cache {path}: {error}") from error
    if expected is not None:
        mismatched = {k: (header.get(k), v) for k, v in expected.items() if header.get(k) != v}
        if mismatched:
            raise CacheError(f"frame-pair cache {path} is stale: (cached, wanted) = {mismatched}")
    frames = arrays["frames"]
    if (
        frames.dtype != np.uint8
        or frames.ndim != 3
        or _frames_sha256(frames) != header.get("frames_sha256")
    ):
        raise CacheError(f"frame-pair cache {path} is corrupt: its frames do not match their hash")
    n = len(frames)
    task = arrays["task"]
    if task.shape != (header.get("num_pairs"),) or (
        task.size and (task.min() < NO_TASK or task.max() >= len(TASKS))
    ):
        raise CacheError(f"frame-pair cache {path} is corrupt: bad task labels")
    for name in ("current", "future"):
        index = arrays[name]
        if index.shape != (header.get("num_pairs"),) or (
            index.size and (index.min() < 0 or index.max() >= n)
        ):
            raise CacheError(f"frame-pair cache {path} is corrupt: bad {name} index")
    return FramePairs(header=header, **arrays)


def load_or_build_frame_pairs(
    spec: FramePairSpec, cache_dir: str | Path = ".cache/frame_pairs", progress: bool = True
) -> tuple[FramePairs, Path]:
    """The pairs for ``spec``: from the cache when it is valid, else rendered and cached.

    The dataset's states are always read (cheap) so that a dataset re-made under the same
    id and size is noticed through the states' hash; frames are rendered only on a miss.
    """
    dataset = load_minari_dataset(spec.dataset_id)
    tasks = list(spec.tasks) if spec.tasks is not None else episode_tasks(dataset)
    key = cache_key(spec, dataset.total_episodes, dataset.total_steps, tasks)
    episodes = list(iter_kitchen_episodes(dataset, spec.num_episodes, tasks))
    expected = {**key, "states_sha256": _states_sha256(episodes)}
    path = cache_path(cache_dir, key)
    if path.exists():
        try:
            return _said_unlabelled(load_frame_pairs(path, expected), spec), path
        except CacheError as error:
            warnings.warn(f"{error}; rebuilding it", stacklevel=2)
    # A miss: before the frames are rendered (minutes for a large dataset), that the cache
    # can take them. A read-only cache passes its commands' checks for its hits.
    try:
        check_output_dir(path.parent)
    except ValueError as error:
        raise ValueError(
            f"{path.parent} holds no frame pairs for these settings ({path.name}) and they "
            f"cannot be cached there: {error}"
        ) from None
    header = {
        **expected,
        "episodes": [
            {
                "episode_id": e.episode_id,
                "original_length": e.original_length,
                "kept_length": len(e.observations),
                "last_completion": e.last_completion,
            }
            for e in episodes
        ],
    }
    pairs = render_frame_pairs(episodes, spec, header, progress=progress)
    if len(pairs) == 0:
        raise ValueError(
            f"no frame pairs: the {len(episodes)} episode(s) of {spec.dataset_id!r} are all "
            f"shorter than k + 1 = {spec.k + 1} states after truncation; lower k"
            " or use more episodes"
        )
    save_frame_pairs(path, pairs)
    return _said_unlabelled(pairs, spec), path


def _said_unlabelled(pairs: FramePairs, spec: FramePairSpec) -> FramePairs:
    """``pairs``, with a warning for each task ``spec`` asks for that labels none of them:
    the dataset's episodes never do it, so a task-conditioned model would never see it."""
    seen = {TASKS[index] for index in np.unique(pairs.task) if index != NO_TASK}
    unseen = [task for task in spec.tasks or () if task not in seen]
    if unseen:
        warnings.warn(
            f"no frame pair of {spec.dataset_id!r} is labelled {', '.join(unseen)}: its "
            f"episodes never do {'that task' if len(unseen) == 1 else 'those tasks'} "
            "(pairs.tasks picks among the tasks its episodes do)",
            stacklevel=3,
        )
    return pairs
