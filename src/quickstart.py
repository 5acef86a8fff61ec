"""``python -m src.cli quickstart``: the project's main job, end to end, on shipped defaults.

1. Record the scripted-expert Minari dataset (skipped when it already exists).
2. Render and cache its frame pairs; write a preview PNG of pairs.
"""

from __future__ import annotations

import time
from pathlib import Path

import minari
from jsonargparse import ArgumentParser

from src.data.cli import build_parser as build_pairs_parser
from src.data.frame_pairs import FramePairSpec, load_or_build_frame_pairs
from src.data.preview import save_pair_preview
from src.kitchen.collect import CollectConfig, collect_dataset
from src.kitchen.collect import build_parser as build_collect_parser


def _step(number: int, text: str) -> float:
    print(f"\n[{number}] {text}", flush=True)
    return time.perf_counter()


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli quickstart", description=__doc__)
    parser.add_argument("--collect_config", type=str, default="configs/data/kitchen_expert.yaml")
    parser.add_argument("--pairs_config", type=str, default="configs/data/frame_pairs.yaml")
    parser.add_argument("--out", type=str, default="outputs/quickstart")
    args = parser.parse_args(argv)
    out = Path(args.out)
    start = time.perf_counter()

    collect_values = build_collect_parser().parse_args(["--config", args.collect_config]).as_dict()
    collect_values.pop("config", None)
    collect = CollectConfig(**collect_values)
    t = _step(1, f"expert dataset {collect.dataset_id} ({args.collect_config})")
    if collect.dataset_id in minari.list_local_datasets():
        print("    already in the local Minari store: kept as it is")
    else:
        dataset = collect_dataset(collect)
        print(
            f"    wrote {dataset.total_episodes} episodes, {dataset.total_steps} steps "
            f"in {time.perf_counter() - t:.0f} s"
        )

    pairs_args = build_pairs_parser().parse_args(["--config", args.pairs_config])
    spec = FramePairSpec(**{**pairs_args.pairs.as_dict(), "dataset_id": collect.dataset_id})
    t = _step(2, f"frame pairs at {spec.image_size} px, k = {spec.k} ({args.pairs_config})")
    pairs, cache = load_or_build_frame_pairs(spec, pairs_args.cache_dir)
    preview = save_pair_preview(pairs, out / "pairs.png")
    print(
        f"    {len(pairs)} pairs from {len(pairs.episode_ids)} episodes in "
        f"{time.perf_counter() - t:.0f} s\n    cache   {cache}\n    preview {preview}"
    )

    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s; outputs in {out}/")
    return 0
