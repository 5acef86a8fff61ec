"""How large each run's PPO updates were: SB3's own training statistics (``train/*`` in a
run's TensorBoard events), summarised per run and per variant, to tell whether one
variant's policy moves less per update than another's:

    python scripts/analysis/ppo_update_stats.py runs/latent [--since 0.5]
        [--min_step 150000] [--keep_from results/latent/ppo_updates.json]
        [--out results/latent/ppo_updates.json]

For every run directory under the paths (as ``compare`` finds them), the mean of each
statistic over the updates logged from ``--since`` of the run's last step on (0: all of
them); then, per variant, the smallest, median and largest of those run means. A run
that logged a step twice (resumed after its last checkpoint) counts that update once,
its latest value, as ``compare`` reads it. Prints a table of runs, then the per-variant
summary and every run's row as one JSON line (and writes it to ``--out``, atomically).

``--min_step`` leaves out runs whose last logged update is before that step (a run still
training, during a study). ``--keep_from`` an earlier JSON of this script keeps its rows of
runs not found this time (their directory gone with its machine: a study spans sessions,
and the event files stay out of git), marked ``"kept_from"``; a run found again is read
afresh. Run with both after each session's finished runs, and the committed JSON holds
every finished run's statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.study.compare import find_runs, run_directory, scalars_by_step
from src.utils.errors import exit_status
from src.utils.io import check_output_file
from src.utils.report import emit_report

# SB3 PPO's logged update statistics: the KL between the policy before and after an
# update, the fraction of samples its ratio clip cut, and the Gaussian's std.
STATISTICS = ("train/approx_kl", "train/clip_fraction", "train/std")


def run_statistics(run_dir: Path, since: float) -> dict[str, float] | None:
    """Mean of each statistic over the updates from ``since`` × the last logged step on,
    and how many updates that is; None for a directory without PPO's statistics."""
    accumulator = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    accumulator.Reload()
    present = set(accumulator.Tags()["scalars"])
    if not set(STATISTICS) <= present:
        return None
    logged = {tag: scalars_by_step(accumulator, tag) for tag in STATISTICS}
    last = max(max(values) for values in logged.values())
    row: dict[str, float] = {"updates": 0, "last_step": int(last)}
    for tag, values in logged.items():
        kept = [value for step, value in values.items() if step >= since * last]
        row[tag.removeprefix("train/")] = float(np.mean(kept))
        row["updates"] = max(row["updates"], len(kept))
    return row


def summarise(rows: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """Per variant and statistic: the smallest, median and largest run mean."""
    summary: dict[str, dict[str, dict[str, float]]] = {}
    for variant in sorted({row["variant"] for row in rows}):
        runs = [row for row in rows if row["variant"] == variant]
        summary[variant] = {"runs": len(runs)}
        for tag in STATISTICS:
            name = tag.removeprefix("train/")
            values = [row[name] for row in runs]
            summary[variant][name] = {
                "min": float(np.min(values)),
                "median": float(np.median(values)),
                "max": float(np.max(values)),
            }
    return summary


def _kept_rows(keep_from: Path | None, out: Path | None, since: float) -> list[dict]:
    """The rows of ``keep_from`` (an earlier JSON of this script), checked; ``ValueError``
    naming what is wrong. A ``keep_from`` that is not there is refused (a mistyped path
    would drop every kept row from ``--out``) unless it is ``--out`` itself: the first
    pass of a file that each pass keeps adding to, as the study's watcher runs it."""
    if keep_from is None or (not keep_from.exists() and out is not None and keep_from == out):
        return []
    if not keep_from.is_file():
        raise ValueError(
            f"--keep_from {keep_from}: no such file; give an earlier JSON of this script"
        )
    try:
        earlier = json.loads(keep_from.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"--keep_from {keep_from}: not JSON ({error})") from None
    if not isinstance(earlier, dict) or "since" not in earlier:
        raise ValueError(f"--keep_from {keep_from} is not a JSON of this script")
    if earlier["since"] != since:
        raise ValueError(
            f"--keep_from {keep_from} was made with --since {earlier['since']}: its rows "
            f"would not compare with --since {since}'s"
        )
    runs = earlier.get("runs")
    if runs is None:
        raise ValueError(
            f"--keep_from {keep_from} holds no per-run rows (written before this script "
            "kept them): run without --keep_from, with every run directory at hand"
        )
    needed = {"variant", "run", *(tag.removeprefix("train/") for tag in STATISTICS)}
    if not isinstance(runs, list) or not all(
        isinstance(row, dict) and needed <= row.keys() for row in runs
    ):
        raise ValueError(
            f"--keep_from {keep_from}: its runs are not rows of {', '.join(sorted(needed))}"
        )
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run directories or their roots")
    parser.add_argument(
        "--since", type=float, default=0.0, help="from this fraction of a run's steps on"
    )
    parser.add_argument(
        "--min_step", type=int, default=0, help="leave out runs whose last update is earlier"
    )
    parser.add_argument(
        "--keep_from", type=Path, default=None, help="an earlier JSON: keep its runs not found"
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if not 0.0 <= args.since < 1.0:
        print(f"error: --since must be in [0, 1), got {args.since}", file=sys.stderr)
        return 2
    try:
        if args.out is not None:  # before the event files are read, not after
            check_output_file(args.out, "--out")
        kept = _kept_rows(args.keep_from, args.out, args.since)
        found = find_runs(args.paths)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    rows = []
    for variant, name, source in found:
        # A per-run CSV carries evaluations only; the training statistics are in the
        # run directory's event files.
        run_dir = run_directory(source)
        if run_dir is None:
            continue
        statistics = run_statistics(run_dir, args.since)
        if statistics is not None and statistics["last_step"] >= args.min_step:
            rows.append({"variant": variant, "run": name, **statistics})
    found_now = {(row["variant"], row["run"]) for row in rows}
    for row in kept:
        if (row["variant"], row["run"]) not in found_now:
            rows.append({**row, "kept_from": row.get("kept_from", str(args.keep_from))})
    rows.sort(key=lambda row: (row["variant"], row["run"]))
    if not rows:
        print(
            f"error: no run under {', '.join(map(str, args.paths))} logged PPO's training "
            f"statistics ({', '.join(STATISTICS)}) to step {args.min_step} or later; give "
            "the training runs' directories "
            "(runs/<study>), not a study's committed CSVs",
            file=sys.stderr,
        )
        return 2
    summary = {"since": args.since, "variants": summarise(rows), "runs": rows}
    columns = ["variant", "run", "updates", "last_step", "approx_kl", "clip_fraction", "std"]
    emit_report(summary, rows, columns, out=args.out)
    return 0


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
