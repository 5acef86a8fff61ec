"""Which tasks each run's final policy does: its last checkpoint replayed on the
evaluation episodes training scored it on, task by task (the per-task completion rates
of results/four_tasks/PLAN.md's metrics):

    python scripts/analysis/task_completion.py runs/four_tasks
        [--out results/four_tasks/task_completion.json]

For every run directory under the paths (as ``compare`` finds them), its latest
checkpoint plays the run's own evaluation (``eval.episodes`` episodes seeded with the
training seed + 10,000, in ``eval.deterministic``'s action mode) through ``evaluate``.
Per run: the fraction of episodes that did each task, and whether the replay gave the
tasks completed per episode that training's evaluation at that step recorded in
``evaluations.csv`` (``replayed``: a check that the figures are the run's). Runs from
before training evaluated after each update (docs/rl.md, "Resuming") recorded their
evaluation at the last step one update before the checkpoint there, so for them a
difference is expected and ``training_sparse_return`` is that earlier policy's. Per
variant: each task's mean rate over its runs. Prints a table of runs, then the
per-variant summary with every run's row as one JSON line (and writes it to ``--out``:
the replays kept beside a study's results, since the checkpoints they come from stay
on the machine that trained them).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from src.rl.config import parse_config
from src.rl.evaluate import evaluate_policy
from src.rl.evaluations import EVALUATIONS_CSV, read_evaluations
from src.rl.factories import EVAL_SEED_OFFSET
from src.rl.runs.checkpoints import load_latest_checkpoint
from src.study.compare import find_runs, run_directory
from src.utils.errors import exit_status
from src.utils.io import check_output_file
from src.utils.report import emit_report


def replay_run(run_dir: Path) -> dict | None:
    """The run's last checkpoint on its own evaluation episodes; None without one."""
    checkpoint = load_latest_checkpoint(run_dir)
    if checkpoint is None:
        return None
    config, _ = parse_config(["--config", str(run_dir / "config.yaml")])
    summary, _ = evaluate_policy(run_dir, config.eval.episodes, config.seed + EVAL_SEED_OFFSET)
    step = int(checkpoint["step"])
    evaluations = run_dir / EVALUATIONS_CSV  # a run found by its event files may lack it
    rows = read_evaluations(evaluations) if evaluations.is_file() else []
    recorded = [row["sparse_return"] for row in rows if int(row["step"]) == step]
    training = recorded[-1] if recorded else math.nan
    return {
        "step": step,
        "episodes": config.eval.episodes,
        "sparse_return": summary["sparse_return"],
        "training_sparse_return": training,
        "replayed": bool(np.isclose(summary["sparse_return"], training)),
        **summary["task_completion"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run directories or their roots")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        if args.out is not None:  # before minutes of replays, not after
            check_output_file(args.out, "--out")
        found = find_runs(args.paths)
        rows = []
        for variant, name, source in found:
            run_dir = run_directory(source)
            if run_dir is None:  # a committed CSV: no checkpoint beside it
                continue
            replayed = replay_run(run_dir)
            if replayed is not None:
                rows.append({"variant": variant, "run": name, **replayed})
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not rows:
        print(
            f"error: no run with a checkpoint under {', '.join(map(str, args.paths))}; give "
            "the training runs' directories (runs/<study>), not a study's committed CSVs",
            file=sys.stderr,
        )
        return 2
    fixed = ["variant", "run", "step", "episodes", "sparse_return", "training_sparse_return"]
    task_lists = {tuple(key for key in row if key not in [*fixed, "replayed"]) for row in rows}
    if len(task_lists) > 1:
        print(
            f"error: the runs ask for different tasks ({sorted(task_lists)}); give one "
            "study's runs",
            file=sys.stderr,
        )
        return 2
    tasks = list(task_lists.pop())
    summary = {
        "tasks": tasks,
        "all_replayed": all(row["replayed"] for row in rows),
        "variants": {
            variant: {
                "runs": len(runs),
                **{task: float(np.mean([row[task] for row in runs])) for task in tasks},
            }
            for variant in sorted({row["variant"] for row in rows})
            for runs in [[row for row in rows if row["variant"] == variant]]
        },
        # A run without a recorded evaluation at its checkpoint's step: null, not NaN.
        "runs": [
            {
                key: None if isinstance(value, float) and math.isnan(value) else value
                for key, value in row.items()
            }
            for row in rows
        ],
    }
    emit_report(summary, rows, [*fixed, "replayed", *tasks], out=args.out)
    return 0


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
