"""``python -m src.cli pairs``: build (or reuse) the frame-pair cache, write a preview."""

from __future__ import annotations

import time

from jsonargparse import ActionConfigFile, ArgumentParser

from src.data.frame_pairs import FramePairSpec, load_or_build_frame_pairs
from src.data.preview import save_pair_preview


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m src.cli pairs", description=__doc__)
    parser.add_argument("--config", action=ActionConfigFile)
    parser.add_class_arguments(FramePairSpec, "pairs")
    parser.add_argument("--cache_dir", type=str, default=".cache/frame_pairs")
    parser.add_argument("--preview", type=str | None, default=None, help="PNG path for a preview")
    parser.add_argument("--preview_pairs", type=int, default=6)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
