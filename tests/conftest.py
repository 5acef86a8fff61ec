"""Shared fixtures: CPU only, a private Minari store, a small kitchen dataset; the
analysis scripts' loader."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")  # tests run on the CPU, always

import src  # noqa: E402,F401  (selects headless GL before any test module imports MuJoCo)

ANALYSIS_SCRIPTS = Path(__file__).resolve().parents[1] / "scripts" / "analysis"
# A process that takes a run directory's lock as a training run does, until stdin closes.
HOLDER = """
import sys
from pathlib import Path
from src.rl.runs.lock import hold_run_directory
with hold_run_directory(Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.read()
"""


def load_analysis_script(name: str) -> ModuleType:
    """``scripts/analysis/<name>.py`` as a fresh module: the scripts are files to run, not
    a package to import. It is in ``sys.modules`` while it executes, since dataclasses
    look their module up there, and not after, so one test's copy reaches no other."""
    spec = importlib.util.spec_from_file_location(name, ANALYSIS_SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    previous = sys.modules.get(name)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    finally:
        if previous is None:
            del sys.modules[name]
        else:
            sys.modules[name] = previous
    return module


@pytest.fixture(autouse=True, scope="session")
def private_mesh_cache(tmp_path_factory):
    """Simplified render meshes go to a session temp dir, never the user's cache."""
    from src.kitchen.render import MESH_CACHE_ENV

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(MESH_CACHE_ENV, str(tmp_path_factory.mktemp("render_meshes")))
        yield


@pytest.fixture(autouse=True, scope="session")
def minari_store(tmp_path_factory):
    """A private ``MINARI_DATASETS_PATH`` for the whole session (never ~/.minari), for
    every test: one that looks a dataset up without asking for it reads no user's store,
    whichever tests ran before it on its worker."""
    path = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(path))
        yield path


def record_random_kitchen_dataset(dataset_id: str, episodes: int, steps: int, seed: int = 0):
    """A small FrankaKitchen dataset recorded through ``minari.DataCollector`` with
    random actions: real kitchen states, no downloads."""
    from minari import DataCollector

    from src.kitchen.env import make_franka_kitchen

    env = DataCollector(make_franka_kitchen(["kettle", "microwave"], steps))
    env.action_space.seed(seed)
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        for _ in range(steps):
            *_, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                break
    dataset = env.create_dataset(
        dataset_id=dataset_id,
        algorithm_name="random actions (tests)",
        author="dreamer-policy tests",
        author_email="tests@example.com",
        code_permalink="https://example.com/dreamer-policy",
        description="random-action FrankaKitchen episodes for tests",
        eval_env=env.env.spec,
    )
    env.close()
    return dataset


@pytest.fixture(scope="session")
def random_kitchen_dataset(minari_store):
    """4 random-action episodes of 12 steps (13 states each) under ``test/kitchen-random-v0``."""
    return record_random_kitchen_dataset("test/kitchen-random-v0", episodes=4, steps=12)


# A 0.2 M-parameter UNet of the paper's shape: two levels, attention at the lowest.
TINY_NET = dict(
    sample_size=32,
    block_out_channels=(16, 32),
    down_block_types=("DownBlock2D", "AttnDownBlock2D"),
    up_block_types=("AttnUpBlock2D", "UpBlock2D"),
    attention_head_dim=8,
    norm_num_groups=8,
    dropout=0.0,
    time_embedding_dim=64,
)


def record_episode(env, steps: int, seed: int, before_step=None):
    """One episode of seeded random actions, at most ``steps``: its observations
    (reset's first), rewards, infos and (terminated, truncated) flags. ``before_step(t)``,
    when given, runs before step t (a test that changes the sim mid-episode)."""
    observation, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards, infos, ends = [observation], [], [], []
    for t in range(steps):
        if before_step is not None:
            before_step(t)
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(observation)
        rewards.append(reward)
        infos.append(info)
        ends.append((terminated, truncated))
        if terminated or truncated:
            break
    return observations, rewards, infos, ends


def untrained_predictor(size: int = 32, steps: int = 2):
    """An untrained, small subgoal model: enough to exercise imagination end to end."""
    import torch

    from src.diffusion.predictor import SubgoalPredictor
    from src.diffusion.sampling import make_training_scheduler
    from src.diffusion.unet import ConditionalUNet

    torch.manual_seed(0)
    net = ConditionalUNet(**{**TINY_NET, "sample_size": size})
    return SubgoalPredictor(net, dict(make_training_scheduler().config), "cpu", steps=steps)


@pytest.fixture(scope="session")
def tiny_predictor():
    """A 32 px untrained model, 2 DDIM steps."""
    return untrained_predictor(32)


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """Weights-only exports of untrained models at 32 and 64 px (1 sampler step), by size."""
    directory = tmp_path_factory.mktemp("models")
    return {
        size: untrained_predictor(size, steps=1).save_weights(directory / f"tiny{size}.safetensors")
        for size in (32, 64)
    }


@pytest.fixture
def hold_elsewhere():
    """``hold(run_dir)``: another process holds ``run_dir``'s lock (src.rl.runs.lock) from
    when it returns that process until the test ends, or the test kills it."""
    processes = []

    def hold(run_dir: Path) -> subprocess.Popen:
        process = subprocess.Popen(
            [sys.executable, "-c", HOLDER, str(run_dir)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        processes.append(process)
        assert process.stdout.readline() == "held\n"
        return process

    yield hold
    for process in processes:
        process.kill()
        process.wait()


def untrained_encoder(size: int = 32, latent_dim: int = 8):
    """An untrained, small frame encoder (deterministic weights): enough to exercise the
    env's latent goals and rewards end to end."""
    import torch

    from src.encoder.encoder import FrameEncoderModel
    from src.encoder.nets import ConvEncoder

    torch.manual_seed(0)
    net = ConvEncoder(image_size=size, latent_dim=latent_dim, channels=(8, 16), norm_groups=4)
    return FrameEncoderModel(net, {"kind": "autoencoder", "objective": "autoencoder"})


@pytest.fixture(scope="session")
def tiny_encoder():
    """A 32 px untrained frame encoder, d = 8."""
    return untrained_encoder(32)


@pytest.fixture(scope="session")
def tiny_encoder_files(tmp_path_factory):
    """Exports of untrained frame encoders at 32 and 64 px (d = 8), by size."""
    directory = tmp_path_factory.mktemp("encoders")
    return {
        size: untrained_encoder(size).save(directory / f"encoder{size}.safetensors")
        for size in (32, 64)
    }
