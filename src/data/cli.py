"""``python -m src.cli pairs``: build (or reuse) the frame-pair cache, write a preview."""

from __future__ import annotations

import time
from pathlib import Path

from jsonargparse import ActionConfigFile, ArgumentParser

from src.data.frame_pairs import FramePairSpec, load_or_build_frame_pairs
from src.data.preview import save_pair_preview
from src.utils.io import check_output_dir, check_output_file


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m src.cli pairs", description=__doc__)
    parser.add_argument("--config", action=ActionConfigFile)
    parser.add_class_arguments(FramePairSpec, "pairs")
    parser.add_argument("--cache_dir", type=str, default=".cache/frame_pairs")
    parser.add_argument("--preview", type=str | None, default=None, help="PNG path for a preview")
    parser.add_argument("--preview_pairs", type=int, default=6)
    return parser


def _check_outputs(args) -> None:
    """Before the cache is built (minutes for a large dataset): where it and the preview go."""
    check_output_dir(args.cache_dir, "--cache_dir", writable=False)
    if args.preview is None:
        if args.preview_pairs != build_parser().get_default("preview_pairs"):
            raise ValueError("--preview_pairs sizes the preview: give --preview PNG too")
        return
    if Path(args.preview).suffix.lower() != ".png":
        raise ValueError(f"--preview {args.preview}: the preview is a PNG; name a .png file")
    check_output_file(args.preview, "--preview")
    if args.preview_pairs < 1:
        raise ValueError(f"--preview_pairs must be ≥ 1, got {args.preview_pairs}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _check_outputs(args)
    spec = FramePairSpec(**args.pairs.as_dict())
    start = time.perf_counter()
    pairs, path = load_or_build_frame_pairs(spec, args.cache_dir)
    seconds = time.perf_counter() - start
    print(
        f"{len(pairs)} pairs (k = {spec.k}) from {len(pairs.episode_ids)} episodes, "
        f"{len(pairs.frames)} frames at {spec.image_size} px, in {seconds:.1f} s → {path}"
    )
    if args.preview:
        print(f"preview → {save_pair_preview(pairs, args.preview, args.preview_pairs)}")
    return 0
