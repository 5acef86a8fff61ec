"""How many of a SAC checkpoint's Adam moments are denormal, and what they cost a step.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python scripts/adam_denormals.py \
        --checkpoint runs/sac_her_dreamer/seed0/checkpoints/model_000016384.zip \
        [--config configs/rl/sac_her_dreamer.yaml]

The first-layer weights of inputs that are constant over a batch get exactly zero
gradients, so Adam's first moment of each decays by beta1 every update into the
denormal range (below float32's smallest normal, 1.2e-38) and stays there; arithmetic on
denormals is many times slower on x86. This loads the checkpoint's weights and optimizer
states into the model its config builds (as a resume does, nothing unpickled), prints the
share of denormal first and second moments of each optimizer, then times ``--steps``
actor + critic optimizer steps with gradients that are zero where a moment has decayed
and random elsewhere, as in training. It times them in two fresh processes at the
config's torch_threads: one that keeps denormals, one that calls ``configure_torch``
first as ``rl`` training does (denormals flushed to zero in every torch thread), and
prints the median ms of each and their ratio. A checkpoint written with the flush holds
no denormal moments to measure.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _model(config_path: str, checkpoint: str):
    from src.rl.checkpoints import load_model_checkpoint
    from src.rl.config import parse_config
    from src.rl.train import build_model, make_env

    with tempfile.TemporaryDirectory() as output_dir:
        # A small replay buffer: only the networks and optimizers are measured.
        argv = ["--config", config_path, "--sac.buffer_size", "1000", "--output_dir", output_dir]
        config, _ = parse_config(argv)
        venv = make_env(config, 1, config.seed, evaluation=False)
        model = build_model(config, venv)
        venv.close()
    load_model_checkpoint(model, Path(checkpoint))
    return config, model


def _optimizers(model) -> dict:
    return {"actor": model.actor.optimizer, "critic": model.critic.optimizer}


def census(config_path: str, checkpoint: str) -> None:
    import torch

    _, model = _model(config_path, checkpoint)
    smallest_normal = torch.finfo(torch.float32).tiny
    for name, optimizer in _optimizers(model).items():
        for key in ("exp_avg", "exp_avg_sq"):
            moments = [state[key] for state in optimizer.state.values()]
            total = sum(moment.numel() for moment in moments)
            denormal = sum(
                int(((moment != 0) & (moment.abs() < smallest_normal)).sum()) for moment in moments
            )
            print(f"{name} {key}: {denormal / total:.1%} of {total:,} denormal")


def time_steps(config_path: str, checkpoint: str, steps: int, flush: bool) -> None:
    import torch

    if flush:
        from src.rl.train import configure_torch

        configure_torch(1)  # first, before any torch thread starts; the count comes below
    config, model = _model(config_path, checkpoint)
    torch.set_num_threads(config.torch_threads)
    smallest_normal = torch.finfo(torch.float32).tiny
    generator = torch.Generator().manual_seed(0)
    for optimizer in _optimizers(model).values():
        for parameter, state in optimizer.state.items():
            live = state["exp_avg"].abs() >= smallest_normal
            noise = torch.randn(parameter.shape, generator=generator) * 1e-4
            parameter.grad = torch.where(live, noise, torch.zeros_like(noise))
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        for optimizer in _optimizers(model).values():
            optimizer.step()
        times.append((time.perf_counter() - start) * 1e3)
    print(statistics.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, help="a SAC run's model_<step>.zip")
    parser.add_argument("--config", default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument("--steps", type=int, default=10, help="optimizer steps timed")
    parser.add_argument("--time", choices=["kept", "flushed"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if not Path(args.checkpoint).is_file():
        parser.error(f"--checkpoint {args.checkpoint}: no such file")
    if args.time:  # a child process: one of the two timings
        time_steps(args.config, args.checkpoint, args.steps, flush=args.time == "flushed")
        return
    census(args.config, args.checkpoint)
    medians = {}
    for mode in ("kept", "flushed"):
        child = [sys.executable, __file__, "--checkpoint", args.checkpoint]
        child += ["--config", args.config, "--steps", str(args.steps), "--time", mode]
        result = subprocess.run(child, cwd=ROOT, capture_output=True, text=True)
        if result.returncode != 0:
            sys.exit(f"the {mode} timing failed:\n{result.stderr[-2000:]}")
        medians[mode] = float(result.stdout.split()[-1])
    print(
        f"actor + critic optimizer step, median of {args.steps}: "
        f"{medians['kept']:.1f} ms with denormals kept, {medians['flushed']:.1f} ms flushed "
        f"({medians['kept'] / medians['flushed']:.1f}x)"
    )


if __name__ == "__main__":
    main()
