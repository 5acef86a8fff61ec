"""``python -m src.cli export``: a training checkpoint's EMA weights as a small,
weights-only ``.safetensors`` file (config, scheduler and training data in the ``.json``
beside it) — the form the project ships its default subgoal model in."""

from __future__ import annotations

from pathlib import Path

from jsonargparse import ActionYesNo, ArgumentParser

from src.diffusion.predictor import SubgoalPredictor
from src.utils.io import check_output_file


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli export", description=__doc__)
    parser.add_argument("--checkpoint", type=str, required=True, help="a .ckpt from `fit`")
    parser.add_argument("--out", type=str, default="checkpoints/subgoal_cpu.safetensors")
    parser.add_argument(
        "--overwrite",
        action=ActionYesNo,
        default=False,
        help="replace an existing --out (the default names the model the shipped agent pins)",
    )
    args = parser.parse_args(argv)
    # Before the checkpoint is read: a bad or taken --out costs nothing. The default is
    # the shipped subgoal model, which an export must not replace unasked.
    for path in (Path(args.out), Path(args.out).with_suffix(".json")):  # weights, config
        check_output_file(path, "--out", overwrite=args.overwrite)
    predictor = SubgoalPredictor.from_checkpoint(args.checkpoint, device="cpu")
    path = predictor.save_weights(args.out)
    size_mb = path.stat().st_size / 1e6
    print(f"{path} ({size_mb:.1f} MB) and {path.with_suffix('.json')} from {args.checkpoint}")
    return 0
