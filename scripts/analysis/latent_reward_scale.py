"""How large a latent distance is against a pixel distance on the expert's own moves: the
measurement that fixes the latent variants' reward scales before the latent study
(configs/rl/ppo_dreamer_latent_shaped.yaml, sac_her_dreamer_latent.yaml; docs/encoder.md,
"In the env"):

    python scripts/analysis/latent_reward_scale.py [--encoder NAME_OR_PATH]
        [--episodes 8] [--k 5] [--cache_dir runs/cache]

On the expert dataset's first ``--episodes`` episodes (rendered at the encoder's size
with the render preset it was trained on), every frame pair (I_t, I_{t+k}) the subgoal
model trains on: the pixel distance ‖I − I′‖₂/√(H·W) and the latent distance
‖z − z′‖₂/√d (src/envs/rewards.py), and the same for pairs whose second frame is drawn
at random from the other pairs. Prints a table and one JSON line; the ratio of the two
medians over the k-step pairs is what a latent reward is divided by to cost the
expert's moves what the pixel reward costs them.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from src.bench.options import positive_int
from src.data.frame_pairs import FramePairSpec, load_or_build_frame_pairs
from src.envs.frame_models import encoder_path, load_frame_encoder
from src.envs.rewards import latent_distance, pixel_distance
from src.utils.errors import exit_status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--encoder", default=None, help="default: the env's default encoder")
    parser.add_argument("--dataset_id", default="dreamer/kitchen-expert-v1")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--k", type=positive_int, default=5)
    parser.add_argument("--cache_dir", default="runs/cache")
    parser.add_argument("--seed", type=int, default=0, help="draws the random pairs")
    args = parser.parse_args()
    encoder = load_frame_encoder(args.encoder)
    preset = encoder.data_config.get("render_preset", "lite")
    spec = FramePairSpec(
        dataset_id=args.dataset_id,
        k=args.k,
        num_episodes=args.episodes,
        image_size=encoder.image_size,
        render_preset=preset,
    )
    pairs, _ = load_or_build_frame_pairs(spec, args.cache_dir)
    frames = pairs.frames[:, None]
    z = encoder.encode(frames)
    shuffled = np.random.default_rng(args.seed).permutation(len(pairs.current))
    future = {"k-step": pairs.future, "random": pairs.future[shuffled]}
    medians = {}
    print(f"{len(pairs.current)} pairs, k = {args.k}, {args.episodes} episodes, {preset}")
    print("| pairs | pixel median | latent median | latent / pixel |")
    print("|---|---|---|---|")
    for name, second in future.items():
        pixel = float(np.median(pixel_distance(frames[pairs.current], frames[second])))
        latent = float(np.median(latent_distance(z[pairs.current], z[second])))
        medians[name] = {"pixel": pixel, "latent": latent, "ratio": latent / pixel}
        print(f"| {name} | {pixel:.4f} | {latent:.4f} | {latent / pixel:.2f} |")
    print(
        json.dumps(
            {
                "encoder": str(encoder_path(args.encoder)),
                "pairs": len(pairs.current),
                "k": args.k,
                "episodes": args.episodes,
                "medians": medians,
            }
        )
    )


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
