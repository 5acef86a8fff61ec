"""Which of a run's computations give other bits on another CPU kind. Run it once on each
kind, and it names the computations whose bits differ between them
(results/cpu_kinds/README.md):

    python scripts/analysis/kernel_hashes.py [--config configs/rl/ppo_dreamer_latent.yaml]
        [--steps 60] [--seed 0] [--out results/cpu_kinds/kernel_hashes]

It runs on this machine and takes one SHA-256 of each of these:
- ``physics``: MuJoCo's state after every step. The env is the variant's training env,
  played from a seeded reset with seeded random actions (``--steps`` of them);
- ``frames``: the frame rendered at each of those states;
- ``observation``: what the policy reads at each step;
- ``encoder``: z of a fixed batch of seeded random frames, from the variant's frame
  encoder (none for a variant without one);
- ``dream``: the dreams of those frames with seeded noise, from the variant's subgoal
  model, runtime and precision (none for a variant that does not dream);
- ``mlp``: a small torch MLP's parameters after 20 Adam steps on seeded data, the kind of
  layers the policies are made of.

The inputs of ``encoder``, ``dream`` and ``mlp`` are fixed and do not depend on the
env's. So a difference in them is in that computation alone. A difference in ``frames``
with ``physics`` the same is in the rendering.

It writes ``<out>/<CPU kind>.json`` atomically. The file holds the hashes, the kind, the
CPU's model, the library versions and the commit. Then it compares the file with every
other file in ``<out>``: one row per computation, ``same`` or ``differs`` for each other
kind. The table notes a file made at other library versions, config, steps or commit,
since its hashes may then differ for that reason alone. A file of this machine's own
kind that holds other hashes is kept as it is, not overwritten: the same kind then gave
other bits, and the table shows it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from src.bench.options import positive_int
from src.envs.frame_models import ImaginationSettings, load_frame_encoder
from src.envs.kitchen_state import kitchen_state
from src.rl.config import DREAMER_KITCHEN_ID, parse_config
from src.rl.factories import make_env
from src.rl.records.fingerprint import learning_config, versions
from src.rl.records.git import git_commit
from src.utils.cpu import describe_kind, kernel_environment, read_cpu_kind
from src.utils.errors import exit_status
from src.utils.io import atomic_path

REPO = Path(__file__).resolve().parents[2]
COMPUTATIONS = ("physics", "frames", "observation", "encoder", "dream", "mlp")
# What a file's hashes depend on beside the CPU kind: a file that differs in one is noted.
SETTINGS = ("config", "steps", "seed", "versions", "kernel_environment", "commit")
PROBE_FRAMES = 4


class Hasher:
    """One SHA-256 over a sequence of arrays, their dtype and shape included."""

    def __init__(self) -> None:
        self._hash = hashlib.sha256()
        self.empty = True

    def add(self, value: Any) -> None:
        array = np.ascontiguousarray(np.asarray(value))
        self._hash.update(f"{array.dtype.str}{array.shape}".encode())
        self._hash.update(array.tobytes())
        self.empty = False

    def hexdigest(self) -> str | None:
        return None if self.empty else self._hash.hexdigest()[:16]


def _unwrapped_env(venv) -> Any:
    """The one env under ``venv``'s wrappers (a DummyVecEnv of one), unwrapped."""
    base = venv
    while hasattr(base, "venv"):
        base = base.venv
    return base.envs[0].unwrapped


def env_hashes(config, steps: int, seed: int) -> dict[str, str | None]:
    """``physics``, ``frames`` and ``observation`` over ``steps`` seeded random actions."""
    venv = make_env(config, 1, seed, evaluation=False)
    env = _unwrapped_env(venv)
    draws = np.random.default_rng(seed)
    hashes = {name: Hasher() for name in ("physics", "frames", "observation")}
    venv.seed(seed)
    observation = venv.reset()
    try:
        for _ in range(steps):
            for value in observation.values() if isinstance(observation, dict) else [observation]:
                hashes["observation"].add(value)
            # DreamerKitchen holds its kitchen; FrankaKitchen-v1 (ppo_state) is one.
            hashes["physics"].add(kitchen_state(getattr(env, "kitchen", env))["physics"])
            if getattr(env, "renderer", None) is not None:
                hashes["frames"].add(env.current_frame())
            action = np.clip(draws.normal(size=(1, *venv.action_space.shape)), -1, 1)
            observation, _, _, _ = venv.step(action.astype(np.float32))
    finally:
        venv.close()
    return {name: hasher.hexdigest() for name, hasher in hashes.items()}


def model_hashes(config, seed: int) -> dict[str, str | None]:
    """``encoder`` and ``dream`` of fixed frames, with the variant's own models."""
    kwargs = config.env.kwargs
    found: dict[str, str | None] = {"encoder": None, "dream": None}
    if config.env.id != DREAMER_KITCHEN_ID:
        return found
    completed = learning_config(config)["env"]["kwargs"]  # with the env's defaults
    uses_latent = "latent" in (completed["goal_representation"], completed["potential"])
    dreams = completed["goal_source"] == "diffusion"
    predictor = ImaginationSettings.from_env_kwargs(kwargs).load() if dreams else None
    encoder = load_frame_encoder(kwargs.get("encoder") or None) if uses_latent else None
    model = predictor if predictor is not None else encoder
    if model is None:
        return found
    size = model.image_size
    frames = np.random.default_rng(seed).integers(0, 256, (PROBE_FRAMES, size, size), np.uint8)
    if encoder is not None:
        hasher = Hasher()
        hasher.add(encoder.encode(frames[:, None]))
        found["encoder"] = hasher.hexdigest()
    if predictor is not None:
        vocabulary = predictor.task_vocabulary
        tasks = None if vocabulary is None else [vocabulary[0]] * PROBE_FRAMES
        hasher = Hasher()
        hasher.add(predictor.predict(frames, torch.Generator().manual_seed(seed), tasks=tasks))
        found["dream"] = hasher.hexdigest()
    return found


def mlp_hash(seed: int) -> str:
    """A 59 → 256 → 256 → 9 tanh MLP's parameters after 20 Adam steps on seeded data."""
    torch.manual_seed(seed)
    net = torch.nn.Sequential(
        torch.nn.Linear(59, 256), torch.nn.Tanh(),
        torch.nn.Linear(256, 256), torch.nn.Tanh(),
        torch.nn.Linear(256, 9),
    )  # fmt: skip
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-4)
    inputs, targets = torch.randn(64, 59), torch.randn(64, 9)
    for _ in range(20):
        optimizer.zero_grad()
        torch.nn.functional.mse_loss(net(inputs), targets).backward()
        optimizer.step()
    hasher = Hasher()
    for parameter in net.parameters():
        hasher.add(parameter.detach().numpy())
    return str(hasher.hexdigest())  # never empty: the net has parameters


def read_record(path: Path) -> dict[str, Any]:
    """A file this script wrote, with a clear error for anything else in ``--out``."""
    try:
        record = json.loads(path.read_text())
        if not isinstance(record, dict) or not isinstance(record.get("hashes"), dict):
            raise ValueError("it has no hashes")
        return {**record, "cpu_kind": str(record["cpu_kind"])}
    except (ValueError, KeyError) as error:
        raise ValueError(
            f"{path} is not a file of kernel_hashes.py ({error}); move it out of the folder "
            "or pass another --out"
        ) from error


def kind_file_name(kind: str) -> str:
    return kind.replace(" ", "_").replace("+", "-").replace("/", "-") + ".json"


def compare(record: dict[str, Any], others: list[dict[str, Any]]) -> str:
    """The table: one row per computation, one column per other kind."""
    if not others:
        return "no file of another kind yet: run this on one to compare"
    header = ["computation", *(other["cpu_kind"] for other in others)]
    rows = []
    for name in COMPUTATIONS:
        cells = [name]
        for other in others:
            mine, theirs = record["hashes"].get(name), other["hashes"].get(name)
            if mine is None and theirs is None:
                cells.append("-")
            else:
                cells.append("same" if mine == theirs else "differs")
        rows.append(cells)
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]
    for other in others:
        unlike = [key for key in SETTINGS if other.get(key) != record.get(key)]
        if unlike:
            lines.append(
                f"note: {other['cpu_kind']}'s file has another {', '.join(unlike)}: its "
                "hashes may not compare with these"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/ppo_dreamer_latent.yaml")
    parser.add_argument("--steps", type=positive_int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=REPO / "results/cpu_kinds/kernel_hashes")
    args = parser.parse_args()
    config, _ = parse_config(["--config", args.config, "--env.n_envs", "1",
                              "--env.vec_env", "dummy"])  # fmt: skip
    torch.set_num_threads(config.torch_threads)
    cpu = read_cpu_kind()
    kind = describe_kind(cpu.vendor, cpu.features)
    path = args.out / kind_file_name(kind)
    # Read before the hashing, so that a stray file stops it at once.
    earlier = read_record(path) if path.is_file() else None
    others = [read_record(other) for other in sorted(args.out.glob("*.json")) if other != path]
    record = {
        "cpu_kind": kind,
        "cpu_model": cpu.model,
        "config": args.config,
        "steps": args.steps,
        "seed": args.seed,
        "torch_threads": config.torch_threads,
        "versions": versions(),
        "kernel_environment": kernel_environment(),
        "commit": git_commit(REPO),
        "hashes": {
            **env_hashes(config, args.steps, args.seed),
            **model_hashes(config, args.seed),
            "mlp": mlp_hash(args.seed),
        },
    }
    notes = []
    if earlier is not None and earlier["hashes"] != record["hashes"]:
        notes.append(f"note: {path} holds other hashes of this kind; kept as it was")
        others = [earlier, *others]
    else:
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    print(f"{kind} ({cpu.model}): {path}")
    print("\n".join([*notes, compare(record, others)]))
    print(json.dumps({"cpu_kind": kind, "hashes": record["hashes"]}))


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
