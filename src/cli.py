"""One entry point: ``python -m src.cli <command> ...``.

``fit``/``validate``/``test``/``predict`` go to LightningCLI (the subgoal model's, or the
frame encoder's for a FrameEncoder config);
the other commands are the project's own. Each command's module is imported only when
it runs, so ``collect`` does not pay for importing torch's training stack and a
broken optional stage cannot break the others.

An error the project raises on purpose (a missing dataset or model, a size that does not
fit, a bad value) is printed as ``error: ...`` with exit status 2, without a traceback;
``python -m src.cli --debug <command> ...`` or ``DREAMER_DEBUG=1`` shows it. The mapping
is :func:`src.utils.errors.exit_status`, which ``rl``'s own entry point (a sweep's trial)
shares.
"""

from __future__ import annotations

import importlib
import sys
from contextlib import nullcontext

import yaml
from jsonargparse import set_loader

from src.utils.errors import debug_mode, exit_status
from src.utils.yaml_files import load_yaml_naming_the_file

LIGHTNING_SUBCOMMANDS = ("fit", "validate", "test", "predict")

# command -> (module, function, one-line help); each function takes the remaining argv.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "quickstart": ("src.quickstart", "main", "the main job, end to end"),
    "collect": ("src.kitchen.collect", "main", "record scripted-expert episodes to Minari"),
    "pairs": ("src.data.cli", "main", "build the frame-pair cache and a preview PNG"),
    "export": ("src.diffusion.export", "main", "EMA weights of a checkpoint as .safetensors"),
    "dreams": (
        "src.diffusion.gallery",
        "main",
        "PNG: dreams toward each task from a held-out state, or along a task sequence",
    ),
    "rl": ("src.rl.train", "main", "train an SB3 agent from configs/rl/<variant>.yaml"),
    "compare": ("src.study.compare", "main", "IQM learning curves and a table at a common budget"),
    "sweep": ("src.study.sweep", "main", "(variant × seed) rl runs on Ray Tune, then compare"),
    "replicate": (
        "src.study.replicate",
        "main",
        "rerun a study's run to N steps: same evaluations?",
    ),
    "evaluate": ("src.rl.evaluate", "main", "score a saved policy on seeded episodes, a GIF"),
    "export_policy": ("src.rl.export_policy", "main", "a run's policy alone, small, to ship"),
    "export_encoder": (
        "src.encoder.export",
        "main",
        "a frame encoder as .safetensors: from fit's .ckpt, or UNet-pooled from its preset",
    ),
}

BENCHMARKS: dict[str, tuple[str, str, str]] = {
    "render": ("src.bench.render", "main", "our renderer vs FrankaKitchen-v1 rgb_array"),
    "expert": ("src.bench.expert", "main", "scripted expert success per task"),
    "sampler": ("src.bench.sampler", "main", "diffusion samplers vs copy-current"),
    "subgoal_nets": ("src.bench.subgoal_nets", "main", "GFLOP and ms of cheaper subgoal nets"),
    "env": ("src.bench.env", "main", "DreamerKitchen-v0 vs rendered FrankaKitchen-v1 steps/s"),
    "train": ("src.bench.train", "main", "PPO training steps/s: state, image, dreamer"),
    "precision": ("src.bench.precision", "main", "bfloat16 vs float32: dreams, SAC layers"),
    "sac_update": ("src.bench.sac_update", "main", "ms per SAC update under settings"),
    "encoder": (
        "src.bench.encoder",
        "main",
        "frame encoders vs pixel distance: ranking, progress, probe, cost",
    ),
}


def _usage() -> str:
    lines = ["usage: python -m src.cli [--debug] <command> [options]", "", "commands:"]
    for name in LIGHTNING_SUBCOMMANDS:
        lines.append(f"  {name:<14} LightningCLI {name}: the subgoal model, or a frame encoder")
    for name, (_, _, text) in COMMANDS.items():
        lines.append(f"  {name:<14} {text}")
    lines.append(f"  {'bench':<14} benchmarks: " + ", ".join(BENCHMARKS))
    return "\n".join(lines + _bench_lines("    bench "))


def _bench_lines(prefix: str) -> list[str]:
    width = max(map(len, BENCHMARKS))
    return [f"{prefix}{name:<{width}} {text}" for name, (_, _, text) in BENCHMARKS.items()]


def _run(target: tuple[str, str, str], argv: list[str]) -> int:
    module_name, function_name, _ = target
    result = getattr(importlib.import_module(module_name), function_name)(argv)
    return int(result or 0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = argv[:1] == ["--debug"]
    if debug:
        argv = argv[1:]
    # Every command reads its --config through jsonargparse.
    set_loader("yaml", load_yaml_naming_the_file, exceptions=(yaml.YAMLError,))
    # --debug as DREAMER_DEBUG for this command only: the commands that map their own
    # errors (rl, for a sweep's trials) and the processes they start see it too.
    with debug_mode() if debug else nullcontext():
        return exit_status(lambda: _dispatch(argv))


def _dispatch(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command in LIGHTNING_SUBCOMMANDS:
        # The subgoal model's LightningCLI, or the frame encoder's for a config whose
        # model is a FrameEncoder (src/encoder/routing.py reads the config to decide).
        from src.encoder.routing import lightning_cli_module

        return _run((lightning_cli_module(rest), "main", ""), argv)
    if command in COMMANDS:
        return _run(COMMANDS[command], rest)
    if command == "bench":
        if rest[:1] in (["-h"], ["--help"]):
            lines = ["usage: python -m src.cli bench <benchmark> [options]", "", "benchmarks:"]
            print("\n".join(lines + _bench_lines("  ")))
            return 0
        if not rest or rest[0] not in BENCHMARKS:
            known = ", ".join(BENCHMARKS)
            print(f"bench needs one of: {known} (got {rest[:1] or 'nothing'})", file=sys.stderr)
            return 2
        return _run(BENCHMARKS[rest[0]], rest[1:])
    print(f"unknown command {command!r}\n\n{_usage()}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
