"""``python -m src.cli bench expert``: the scripted expert's success rate per task.

Each task gets its own episodes of FrankaKitchen-v1 (default observation noise) with
only that task to complete, one per seed; an episode ends when the env reports the
task done or after ``--max_steps``. Mean steps are over the successful episodes.

``--sequence`` plays ``--tasks`` instead as one episode per seed, in the order given,
as an env asked for all of them runs (it ends when every task is done): per task the
success rate and the mean step of its completion, and for the whole sequence the
success rate (every task done) with the mean and largest step of the last completion,
the figures an episode limit for that sequence must cover.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from src.bench.options import positive_int
from src.kitchen.env import make_franka_kitchen
from src.kitchen.expert import SOLVABLE_TASKS, KitchenExpert, run_episode, validate_solvable
from src.utils.report import emit_report


def benchmark(tasks: list[str], seeds: int, max_steps: int) -> dict[str, dict[str, float]]:
    """Success rate and mean steps to completion per task, over ``seeds`` episodes."""
    results = {}
    for task in tasks:
        env = make_franka_kitchen([task], max_steps)
        expert = KitchenExpert(env, [task])
        steps = [run_episode(env, expert, seed).completions.get(task) for seed in range(seeds)]
        env.close()
        solved = [s for s in steps if s is not None]
        results[task] = {
            "success": len(solved) / seeds,
            "mean_steps": float(np.mean(solved)) if solved else float("nan"),
        }
    return results


def benchmark_sequence(tasks: list[str], seeds: int, max_steps: int) -> dict:
    """Per task of one sequence, and for the sequence: success rate and the steps of
    completion over the successful episodes (mean; the sequence's also the largest)."""
    env = make_franka_kitchen(tasks, max_steps)
    expert = KitchenExpert(env, tasks)
    completions = [run_episode(env, expert, seed, order=tasks).completions for seed in range(seeds)]
    env.close()
    results = {}
    for task in tasks:
        steps = [done[task] for done in completions if task in done]
        results[task] = {
            "success": len(steps) / seeds,
            "mean_steps": float(np.mean(steps)) if steps else float("nan"),
        }
    ends = [max(done.values()) for done in completions if set(tasks) <= set(done)]
    results["sequence"] = {
        "success": len(ends) / seeds,
        "mean_steps": float(np.mean(ends)) if ends else float("nan"),
        "max_steps": float(max(ends)) if ends else float("nan"),
    }
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m src.cli bench expert", description=__doc__)
    parser.add_argument(
        "--seeds", type=positive_int, default=50, help="episodes per task (seeds 0..N-1)"
    )
    parser.add_argument("--tasks", nargs="+", default=list(SOLVABLE_TASKS), help="tasks to test")
    parser.add_argument(
        "--max_steps", type=positive_int, default=280, help="step limit per episode"
    )
    parser.add_argument(
        "--sequence",
        action="store_true",
        help="play --tasks as one sequence per episode, in the order given",
    )
    args = parser.parse_args(argv)
    try:
        tasks = validate_solvable(args.tasks)
    except ValueError as error:
        parser.error(str(error))

    start = time.perf_counter()
    if args.sequence:
        if len(set(tasks)) != len(tasks):
            parser.error(f"--sequence needs distinct tasks, got {tasks}")
        results = benchmark_sequence(tasks, args.seeds, args.max_steps)
    else:
        results = benchmark(tasks, args.seeds, args.max_steps)
    rows = [{"task": task, **values} for task, values in results.items()]
    # NaN is not JSON: a task never solved has no mean steps.
    rounded = {
        task: {k: None if np.isnan(v) else round(v, 4) for k, v in values.items()}
        for task, values in results.items()
    }
    summary = {"seeds": args.seeds, "max_steps": args.max_steps}
    if args.sequence:
        summary["sequence"] = {"tasks": tasks, **rounded.pop("sequence")}
    summary["tasks"] = rounded
    print(f"wall time {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    columns = ["task", "success", "mean_steps"] + ["max_steps"] * args.sequence
    emit_report(summary, rows, columns)
    return 0
