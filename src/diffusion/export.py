"""``python -m src.cli export``: a training checkpoint's EMA weights as a small,
weights-only ``.safetensors`` file (config, scheduler and training data in the ``.json``
beside it) — the form the project ships its default subgoal model in."""

from __future__ import annotations

from jsonargparse import ArgumentParser

from src.diffusion.predictor import SubgoalPredictor


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli export", description=__doc__)
    parser.add_argument("--checkpoint", type=str, required=True, help="a .ckpt from `fit`")
    parser.add_argument("--out", type=str, default="checkpoints/subgoal_cpu.safetensors")
    args = parser.parse_args(argv)
    predictor = SubgoalPredictor.from_checkpoint(args.checkpoint, device="cpu")
    path = predictor.save_weights(args.out)
    size_mb = path.stat().st_size / 1e6
    print(f"{path} ({size_mb:.1f} MB) and {path.with_suffix('.json')} from {args.checkpoint}")
    return 0
