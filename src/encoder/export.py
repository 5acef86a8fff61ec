"""``python -m src.cli export_encoder``: a frame encoder as ``.safetensors`` + ``.json``.

Two sources, one output:

- ``--checkpoint RUN/last.ckpt``: a ``fit`` checkpoint of a trained encoder (autoencoder,
  β-VAE, time-contrastive); its EMA encoder is written, the decoder left behind. The
  checkpoint is read weights-only (``torch.load(weights_only=True)``), so a file that
  would run code on load is refused, not run.
- ``--config configs/encoder/unet_pooled.yaml``: a preset whose encoder has nothing to
  train (the frozen subgoal UNet, pooled): LightningCLI builds the module from the preset
  (any ``--model.*`` option after it applies too) and its network is written as it is.

``--out`` defaults to ``checkpoints/encoder_<kind>.safetensors``; an existing one is
replaced only with ``--overwrite``. Both files are written together and atomically
(:func:`src.utils.io.atomic_paths`).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from src.diffusion.predictor import DATA_CONFIG_KEYS
from src.encoder.encoder import (
    CHECKPOINT_KEY,
    ENCODER_FORMAT,
    FrameEncoderModel,
    config_path,
)
from src.encoder.nets import build_encoder_net
from src.utils.io import check_output_file, file_sha256, missing_file
from src.utils.lightning_checkpoint import read_lightning_checkpoint

EMA_ENCODER_PREFIX = "ema.module.encoder."


def _read_checkpoint(path: Path) -> Mapping[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(missing_file(path, "checkpoint"))
    return read_lightning_checkpoint(
        path,
        "frame-encoder",
        "FrameEncoder",
        CHECKPOINT_KEY,
        "FrameEncoder writes one; a subgoal model's .ckpt goes to `export`",
    )


def model_from_checkpoint(path: str | Path) -> FrameEncoderModel:
    """The EMA encoder of a FrameEncoder ``fit`` checkpoint, with its training data."""
    path = Path(path)
    checkpoint = _read_checkpoint(path)
    meta = dict(checkpoint[CHECKPOINT_KEY])
    if meta.get("format") != ENCODER_FORMAT:
        raise ValueError(
            f"{path}: frame-encoder checkpoint of format {meta.get('format')!r}, this code "
            f"reads {ENCODER_FORMAT!r}"
        )
    state_dict = {
        key[len(EMA_ENCODER_PREFIX) :]: value
        for key, value in checkpoint["state_dict"].items()
        if key.startswith(EMA_ENCODER_PREFIX)
    }
    net = build_encoder_net(meta["net"])
    net.load_state_dict(state_dict)
    data = checkpoint.get("datamodule_hyper_parameters") or {}
    meta["data"] = {key: data[key] for key in DATA_CONFIG_KEYS if key in data}
    meta["source"] = {
        **meta.get("source", {}),
        "checkpoint": str(path),
        "checkpoint_sha256": file_sha256(path),
        "global_step": checkpoint.get("global_step"),
        "epoch": checkpoint.get("epoch"),
    }
    return FrameEncoderModel(net, meta)


def model_from_preset(argv: list[str]) -> FrameEncoderModel:
    """The encoder a preset configures (LightningCLI's arguments, no subcommand), built
    and not trained: for the objective that has nothing to train."""
    from src.encoder.cli import make_cli

    cli = make_cli([*argv, "--trainer.logger", "false"], run=False)
    if cli.model.hparams.objective != "unet_pooled":
        raise ValueError(
            f"objective {cli.model.hparams.objective!r} is trained: fit it (python -m src.cli "
            "fit --config <preset>), then export its checkpoint with --checkpoint"
        )
    data = dict(cli.datamodule.hparams) if cli.datamodule is not None else {}
    return cli.model.to_model(data)


def _check_out(out: Path, overwrite: bool) -> Path:
    """``out``, or ``ValueError`` where it or its .json cannot be written, or exists
    without ``--overwrite`` (the default names a shipped encoder)."""
    for path in (out, config_path(out)):
        check_output_file(path, "--out", overwrite=overwrite)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m src.cli export_encoder", description=__doc__.split("\n\n")[0]
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", type=Path, help="a FrameEncoder .ckpt from `fit`")
    source.add_argument(
        "--config",
        action="append",
        help="a preset with nothing to train (configs/encoder/unet_pooled.yaml); repeatable, "
        "and LightningCLI --model.* / --data.* options may follow",
    )
    parser.add_argument("--out", type=Path, help="default: checkpoints/encoder_<kind>.safetensors")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace an existing --out and its .json"
    )
    args, rest = parser.parse_known_args(argv)
    if args.out is not None:  # before the encoder is built: a bad or taken --out costs nothing
        _check_out(args.out, args.overwrite)
    if args.checkpoint is not None:
        if args.checkpoint.suffix == ".safetensors":
            raise ValueError(
                f"--checkpoint {args.checkpoint} is already an export: export_encoder reads a "
                "FrameEncoder .ckpt from fit; an exported encoder is used as it is "
                "(env.kwargs.encoder, bench encoder --encoders)"
            )
        if rest:
            parser.error(f"unrecognized arguments with --checkpoint: {' '.join(rest)}")
        model = model_from_checkpoint(args.checkpoint)
    else:
        model = model_from_preset([item for c in args.config for item in ("--config", c)] + rest)
    out = args.out or _check_out(
        Path("checkpoints") / f"encoder_{model.kind}.safetensors", args.overwrite
    )
    path = model.save(out)
    size_mb = path.stat().st_size / 1e6
    print(
        f"{path} ({size_mb:.2f} MB, {model.kind}, d = {model.latent_dim}, "
        f"{model.image_size} px) and {path.with_suffix('.json').name}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
