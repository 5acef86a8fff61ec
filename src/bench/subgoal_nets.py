"""``bench subgoal_nets``: what cheaper subgoal networks would cost, against subgoal_cpu's.

Candidate architectures (untrained: cost does not depend on the weights) beside the
network of ``subgoal_cpu`` (the row ``shipped network``: the teacher, the env's default
model until 2026-12-24, still shipped), at its frame size and task vocabulary: the GFLOP
of one batch-1 forward (``torch.utils.flop_counter``), the parameters, and the
milliseconds of one forward at batch 1 on ``--threads`` torch threads, timed in
interleaved rounds in this one process (so a busy neighbour slows every row alike). With
``--checkpoint``, trained models join as rows too, timed through
``SubgoalPredictor.predict`` with the env's sampler (the whole dream: uint8 in, uint8
out). ``--runtime torch onnx`` times every row once per runtime of the network (PyTorch
eager, ONNX Runtime).

A table, then one JSON line: ``{"rows": [{"net", "runtime", "gflops", "params_m", "ms",
"gflops_ratio", "speedup"}, ...], "threads", "cpu"}``; the ratios are the first row's
(subgoal_cpu's network, first runtime) over the row's (higher is cheaper), measured in
the same run.
"""

from __future__ import annotations

import argparse
from typing import Any

import torch

from src.diffusion.cost import dream_gflop, forward_gflop, interleaved_ms, predict_call
from src.diffusion.onnx_runtime import OnnxNet
from src.diffusion.predictor import (
    INFERENCE_DEFAULTS,
    RUNTIMES,
    TEACHER_CHECKPOINT,
    SubgoalPredictor,
)
from src.diffusion.unet import ConditionalUNet
from src.utils.precision import cpu_description
from src.utils.report import emit_report

# The network every candidate is a change of, and the first row, which the ratios are
# of: subgoal_cpu's (the teacher), not the env's default. The default since 2026-12-24,
# subgoal_patch2_distill, is one of the candidates ("patch 2, mid attention only"), so
# following it would compare it with itself and fold its patches twice; the committed
# results (results/dream_cost/) are against this network too.
REFERENCE_CHECKPOINT = TEACHER_CHECKPOINT
COLUMNS = ("net", "runtime", "gflops", "params_m", "ms", "gflops_ratio", "speedup")
NO_LEVEL_ATTENTION = {"down_block_types": ["DownBlock2D"] * 3, "up_block_types": ["UpBlock2D"] * 3}
# The options issue 27 named, each alone and combined: a space-to-depth stem (the UNet
# works at half the frame size inside), fewer channels, no attention at the levels. The
# first, "shipped network", is subgoal_cpu's (REFERENCE_CHECKPOINT); its name is the one
# the committed results report.
CANDIDATES: dict[str, dict[str, Any]] = {
    "shipped network": {},
    "no level attention": NO_LEVEL_ATTENTION,
    "no attention at all": {**NO_LEVEL_ATTENTION, "mid_block_attention": False},
    "channels (16, 32, 48)": {
        "block_out_channels": [16, 32, 48], "norm_num_groups": 16, "attention_head_dim": 6
    },
    "patch 2": {"patch_size": 2},
    "patch 2, mid attention only": {"patch_size": 2, **NO_LEVEL_ATTENTION},
    "patch 2, channels (32, 64, 80)": {
        "patch_size": 2, "block_out_channels": [32, 64, 80], "norm_num_groups": 16,
        "attention_head_dim": 10,
    },
    # Smaller students for a distilled dream (the patch-2 network at a quarter of its
    # FLOPs again): fewer channels, or a 4×4 fold (16, 8 and 4 px inside).
    "patch 2, mid attention only, channels (16, 32, 48)": {
        "patch_size": 2, **NO_LEVEL_ATTENTION, "block_out_channels": [16, 32, 48],
        "norm_num_groups": 16, "attention_head_dim": 6,
    },
    "patch 4, mid attention only": {"patch_size": 4, **NO_LEVEL_ATTENTION},
}  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m src.cli bench subgoal_nets", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--checkpoint",
        nargs="*",
        default=[],
        help="trained models (.safetensors or .ckpt) to time through predict as well",
    )
    parser.add_argument("--rounds", type=int, default=20, help="timed rounds (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the env's: 1)")
    parser.add_argument(
        "--runtime",
        nargs="+",
        choices=[runtime for runtime in RUNTIMES if runtime != "auto"],
        default=["torch"],
        help="what runs each network, one row each: torch (eager) and/or onnx (ONNX Runtime)",
    )
    return parser


def candidate_nets(shipped: ConditionalUNet) -> dict[str, ConditionalUNet]:
    """Each candidate as a change of the shipped network's config."""
    return {
        name: ConditionalUNet.from_config({**shipped.config, **change}).eval()
        for name, change in CANDIDATES.items()
    }


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    if args.rounds < 1 or args.threads < 1:
        raise ValueError("--rounds and --threads must be ≥ 1")
    torch.set_num_threads(args.threads)
    shipped = SubgoalPredictor.from_checkpoint(REFERENCE_CHECKPOINT, device="cpu")
    nets = candidate_nets(shipped.net)
    rows: list[dict[str, Any]] = []
    runs = {}
    for runtime in args.runtime:
        for name, net in nets.items():
            size, channels = net.sample_size, net.image_channels
            frame = torch.zeros(1, channels, size, size)
            task = None if net.task_vocabulary is None else torch.zeros(1, dtype=torch.long)
            call = OnnxNet(net) if runtime == "onnx" else net

            def forward(call=call, frame=frame, task=task):
                with torch.inference_mode():
                    call(frame, torch.tensor([999]), frame, task)

            key = f"{name} [{runtime}]"
            runs[key] = forward
            rows.append(
                {
                    "net": name,
                    "runtime": runtime,
                    "key": key,
                    "gflops": forward_gflop(net),
                    "params_m": sum(p.numel() for p in net.parameters()) / 1e6,
                }
            )
        sampler = (INFERENCE_DEFAULTS["sampler"], INFERENCE_DEFAULTS["steps"])
        for path in args.checkpoint:
            predictor = SubgoalPredictor.from_checkpoint(
                path,
                device="cpu",
                sampler=sampler[0],
                steps=sampler[1],
                precision="32",
                runtime=runtime,
            )
            name = f"{path} ({sampler[0]}-{sampler[1]} dream)"
            key = f"{name} [{runtime}]"
            runs[key] = predict_call(predictor)
            rows.append(
                {
                    "net": name,
                    "runtime": runtime,
                    "key": key,
                    "gflops": dream_gflop(predictor),
                    "params_m": sum(p.numel() for p in predictor.net.parameters()) / 1e6,
                }
            )
    ms = interleaved_ms(runs, args.rounds)
    base = rows[0]
    base_ms = ms[base["key"]]
    for row in rows:
        row["ms"] = ms[row.pop("key")]
        row["gflops_ratio"] = base["gflops"] / row["gflops"]
        row["speedup"] = base_ms / row["ms"]
    summary = {"rows": rows, "threads": args.threads, "rounds": args.rounds}
    summary["cpu"] = cpu_description()
    print(f"cpu: {summary['cpu']}; {args.threads} thread(s); float32; batch 1")
    emit_report(summary, rows, COLUMNS)
    return 0
