"""``python -m src.cli collect``: record scripted-expert episodes into a local Minari dataset.

The episodes are FrankaKitchen-v1's own (``observation`` 59-dim plus the
``achieved_goal``/``desired_goal`` dicts of the configured tasks, like the D4RL kitchen
datasets), recorded through ``minari.DataCollector`` so the env spec travels with the
data and ``dataset.recover_environment()`` rebuilds the env. An episode terminates at
the step its last task is done (the env's own rule), so no idle frames are stored.

The dataset is written under a hidden staging root inside the datasets folder and
moved into place at the end: an interrupted run leaves nothing under the dataset id. The
staging root's name carries its owner (host and process id); a run killed before it could
clean up leaves one behind, which the next run removes once its owner is gone.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import socket
import tempfile
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentParser
from minari.data_collector.callbacks import EpisodeMetadataCallback
from minari.namespace import NAMESPACE_METADATA_FILENAME
from minari.storage.datasets_root_dir import get_dataset_path
from tqdm import tqdm

from src.kitchen.dataset_id import check_dataset_id
from src.kitchen.env import make_franka_kitchen
from src.kitchen.expert import (
    SOLVABLE_TASKS,
    EpisodeResult,
    KitchenExpert,
    run_episode,
    validate_solvable,
)
from src.kitchen.tasks import TASKS, tasks_in_progress
from src.utils.errors import exit_status
from src.utils.io import replace_directory

DEFAULT_DESCRIPTION = (
    "Scripted-expert episodes of FrankaKitchen-v1 (src.kitchen.expert): Cartesian "
    "waypoints relative to each task's site, damped least-squares IK, joint-velocity "
    "actions through env.step only. Per-episode randomness in approach, speed, pauses "
    "and how far each object is moved, and in which tasks are done in which order. Each "
    "episode ends at the step its last task is completed. Episode metadata "
    "task_in_progress labels every state with the index into task_vocabulary of the task "
    "completed next (-1: none left), read from the states with the kitchen's own test."
)


@dataclass
class CollectConfig:
    """What to record.

    Args:
        dataset_id: Minari dataset id, ``namespace/name-vN``.
        tasks: the kitchen tasks episodes draw from (the env's ``tasks_to_complete``).
        shuffle_tasks: draw a new task order per episode (else the order of ``tasks``).
        tasks_per_episode: ``[min, max]``: each episode does a subset of ``tasks`` of a
            size drawn uniformly from this range; null: every task in every episode.
        episodes: number of episodes.
        seed: episode ``i`` resets the env and seeds the expert with ``seed + i``.
        max_steps: step limit per episode (the env truncates there).
        robot_noise_ratio: FrankaKitchen-v1's robot observation noise.
        object_noise_ratio: FrankaKitchen-v1's object observation noise.
        author: dataset author.
        author_email: contact for the dataset, if any.
        description: dataset description.
        code_permalink: link to the code that made it, if any.
        overwrite: replace an existing dataset with the same id.
        progress: show a progress bar.
    """

    dataset_id: str = "dreamer/kitchen-expert-v1"
    tasks: list[str] = field(default_factory=lambda: list(SOLVABLE_TASKS))
    shuffle_tasks: bool = False
    # The default dataset's plan (subsets of 1-4 tasks, shuffled) is in
    # configs/data/kitchen_expert.yaml; these defaults record every task, in order.
    tasks_per_episode: tuple[int, int] | None = None
    episodes: int = 60
    seed: int = 0
    max_steps: int = 500
    robot_noise_ratio: float = 0.01
    object_noise_ratio: float = 0.0005
    author: str = "Dreamer Policy"
    author_email: str | None = None
    description: str = DEFAULT_DESCRIPTION
    code_permalink: str | None = None
    overwrite: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        check_dataset_id(self.dataset_id)  # before the episodes, not when they are saved
        self.tasks = validate_solvable(self.tasks)
        if len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must be distinct, got {self.tasks}")
        for name in ("episodes", "max_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        for name in ("robot_noise_ratio", "object_noise_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value}")
        if self.tasks_per_episode is not None:
            low, high = self.tasks_per_episode = tuple(self.tasks_per_episode)
            if not 1 <= low <= high <= len(self.tasks):
                raise ValueError(
                    f"tasks_per_episode must be [min, max] with 1 ≤ min ≤ max ≤ "
                    f"{len(self.tasks)} (the number of tasks), got {list(self.tasks_per_episode)}"
                )

    def episode_order(self, rng: np.random.Generator) -> list[str]:
        """The tasks of one episode, in the order the expert does them: a subset of
        ``tasks`` of a size drawn from ``tasks_per_episode`` (all of them when unset),
        shuffled when ``shuffle_tasks``."""
        count = len(self.tasks)
        if self.tasks_per_episode is not None:
            low, high = self.tasks_per_episode
            count = int(rng.integers(low, high + 1))
        if self.shuffle_tasks:
            return [str(task) for task in rng.permutation(self.tasks)[:count]]
        chosen = set(rng.choice(len(self.tasks), size=count, replace=False).tolist())
        return [task for i, task in enumerate(self.tasks) if i in chosen]


STAGING_PREFIX = ".collect-"
# .collect-<host>-<pid>-<mkdtemp's random suffix, which has no "-">
STAGING_NAME = re.compile(rf"{re.escape(STAGING_PREFIX)}(?P<host>.+)-(?P<pid>\d+)-[^-]+")


class DatasetExistsError(FileExistsError):
    """The dataset id is taken and overwriting was not asked for."""


@contextlib.contextmanager
def _datasets_root(path: Path) -> Iterator[None]:
    """Point Minari (which reads ``MINARI_DATASETS_PATH`` on each call) at ``path``."""
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if previous is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def make_env(config: CollectConfig) -> gym.Env:
    return make_franka_kitchen(
        config.tasks,
        config.max_steps,
        robot_noise_ratio=config.robot_noise_ratio,
        object_noise_ratio=config.object_noise_ratio,
    )


def _install(staged: Path, staging_root: Path, root: Path, dataset_id: str) -> None:
    """Move the staged dataset directory to ``root/dataset_id`` (replacing what is
    there), bringing along the namespace metadata Minari wrote for new namespaces."""
    namespaces = dataset_id.split("/")[:-1]
    for depth in range(1, len(namespaces) + 1):
        source = staging_root.joinpath(*namespaces[:depth], NAMESPACE_METADATA_FILENAME)
        target = root.joinpath(*namespaces[:depth], NAMESPACE_METADATA_FILENAME)
        if source.exists() and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    final = root / dataset_id
    final.parent.mkdir(parents=True, exist_ok=True)
    replace_directory(staged, final)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by another user
        return True
    return True


def remove_stale_staging(root: Path) -> list[Path]:
    """Remove the staging roots under ``root`` of collect runs on this host that are no
    longer alive (killed before they could clean up); returns what was removed. Staging
    roots of live runs, and of other hosts sharing the folder, are left alone."""
    host = socket.gethostname()
    removed = []
    for path in Path(root).glob(f"{STAGING_PREFIX}*"):
        owner = STAGING_NAME.fullmatch(path.name)
        if owner is None or owner["host"] != host or _process_alive(int(owner["pid"])):
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def collect_dataset(
    config: CollectConfig,
) -> tuple[minari.MinariDataset, dict[str, dict[str, int]]]:
    """Record ``config.episodes`` expert episodes; return the new local dataset and its
    :func:`task_coverage`."""
    root = Path(get_dataset_path())
    for stale in remove_stale_staging(root):
        warnings.warn(
            f"removed {stale}, left behind by a collect run that was killed", stacklevel=2
        )
    final = root / config.dataset_id
    if final.exists() and not config.overwrite:
        raise DatasetExistsError(
            f"Minari dataset {config.dataset_id!r} already exists at {final}; "
            "pass --overwrite to replace it"
        )
    owner = f"{STAGING_PREFIX}{socket.gethostname()}-{os.getpid()}-"
    staging = Path(tempfile.mkdtemp(prefix=owner, dir=root))
    try:
        with _datasets_root(staging), warnings.catch_warnings():
            # Minari warns about each optional metadata field left empty (eval_env,
            # author_email, ...); every other warning still shows.
            warnings.filterwarnings("ignore", message=r"`\w+` is set to None", category=UserWarning)
            env = minari.DataCollector(
                make_env(config), episode_metadata_callback=TaskInProgressMetadata
            )
            try:
                results = _record(env, config)
                env.create_dataset(
                    dataset_id=config.dataset_id,
                    algorithm_name="scripted expert (src.kitchen.expert.KitchenExpert)",
                    author=config.author,
                    author_email=config.author_email,
                    code_permalink=config.code_permalink,
                    description=config.description,
                    requirements=["gymnasium-robotics==1.4.2", "mujoco>=3.2,<3.12"],
                )
            finally:
                env.close()
        _install(staging / config.dataset_id, staging, root, config.dataset_id)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return minari.load_dataset(config.dataset_id), task_coverage(results)


class TaskInProgressMetadata(EpisodeMetadataCallback):
    """Per-episode metadata that Minari stores with each episode: Minari's reward
    statistics, plus ``task_in_progress`` (one int per stored state: the index into
    ``task_vocabulary`` of the task completed next, −1 after the last one;
    :func:`~src.kitchen.tasks.tasks_in_progress`) and ``task_vocabulary``.

    Read back with ``dataset.storage.get_episode_metadata([i])``."""

    def __call__(self, episode: dict) -> dict:
        observations = episode["observations"]["observation"]
        return {
            **super().__call__(episode),
            "task_in_progress": tasks_in_progress(observations, TASKS),
            "task_vocabulary": list(TASKS),
        }


def _record(env: minari.DataCollector, config: CollectConfig) -> list[EpisodeResult]:
    rng = np.random.default_rng(config.seed)
    expert = KitchenExpert(env, config.tasks, rng)
    results, solved = [], 0
    bar = tqdm(total=config.episodes, desc="collect", unit="episode", disable=not config.progress)
    with bar:
        for episode in range(config.episodes):
            # Ends at the step the episode's last task is completed: the env's own
            # termination when the episode does all of its tasks, no idle frames else.
            result = run_episode(
                env,
                expert,
                config.seed + episode,
                stop_when_done=False,
                order=config.episode_order(rng),
                stop_when_completed=True,
            )
            results.append(result)
            solved += set(result.order) <= set(result.completions)
            bar.update()
            bar.set_postfix(steps=result.steps, all_tasks=f"{solved}/{episode + 1}")
    return results


def task_coverage(results: list[EpisodeResult]) -> dict[str, dict[str, int]]:
    """Per task: in how many episodes it was completed first (from the reset state) and
    in how many after other tasks were done."""
    coverage = {}
    for result in results:
        done = sorted(result.completions, key=result.completions.get)
        for position, task in enumerate(done):
            counts = coverage.setdefault(task, {"from_reset": 0, "after_others": 0})
            counts["from_reset" if position == 0 else "after_others"] += 1
    return coverage


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m src.cli collect",
        description="Record scripted-expert FrankaKitchen-v1 episodes into a Minari dataset.",
    )
    parser.add_argument("--config", action=ActionConfigFile, help="a YAML config (configs/data/)")
    # Flags, not "--overwrite true": the command-line habit for switches.
    flags = {"overwrite", "progress"}
    parser.add_class_arguments(CollectConfig, as_group=False, skip=flags)
    parser.add_argument(
        "--overwrite", action=ActionYesNo, default=False, help="replace an existing dataset"
    )
    parser.add_argument("--progress", action=ActionYesNo, default=True, help="show a progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    """``python -m src.cli collect``, with the project's one error mapping, also when
    called as a function."""
    return exit_status(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    namespace = parser.parse_args(argv)
    values = namespace.as_dict()
    values.pop("config", None)
    # A bad value or a taken id is the project's one error line (exit_status), not the
    # usage block before it: the values came from a config as often as from flags.
    config = CollectConfig(**values)
    start = time.perf_counter()
    dataset, coverage = collect_dataset(config)
    print(
        f"wrote {config.dataset_id}: {dataset.total_episodes} episodes, "
        f"{dataset.total_steps} steps in {time.perf_counter() - start:.0f} s "
        f"(tasks: {', '.join(config.tasks)})"
    )
    print("episodes completing each task first (from the reset state) / after other tasks:")
    for task in config.tasks:
        counts = coverage.get(task, {"from_reset": 0, "after_others": 0})
        print(f"  {task:<14} {counts['from_reset']:>3} / {counts['after_others']:>3}")
    return 0
