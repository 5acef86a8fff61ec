"""Do a run's first training episodes foretell whether it learns the task? The
early-success check of results/figure4/README.md, from a study's committed per-run CSVs:

    python scripts/analysis/early_success.py [--results results/figure4] [--learned 0.1]

Each run's training-rollout success (SB3's ``rollout/success_rate``: the last 100
training episodes, sampled actions) at its first evaluation (16,384 steps in
Figure 4), its highest, and at its last evaluation; "learned" is a last figure of at
least ``--learned`` (the default 0.1 falls in the gap between the Figure 4 runs that
learned kettle and those that did not: results/figure4/README.md). Prints one row
per variant (runs that learned, of how many), then one row per run sorted by the early
figure, so the table shows where the runs that learned and those that did not part,
then one JSON line.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from src.rl.evaluations import read_evaluations
from src.study.compare import ROLLOUT_SUCCESS
from src.study.curves import RUN_CSV
from src.utils.errors import exit_status
from src.utils.report import emit_report, format_table


def run_rows(results: Path, learned: float) -> list[dict]:
    """One row per ``runs/<variant>/seed<k>.csv`` under ``results``."""
    rows = []
    # The per-run CSVs compare reads (seed<k>.csv), no other file beside them.
    paths = [
        path for path in (results / "runs").glob("*/seed*.csv") if RUN_CSV.fullmatch(path.name)
    ]
    for path in sorted(paths):
        try:
            evaluations = read_evaluations(path)
        except (KeyError, ValueError) as error:  # a cell that is not a number, a bad header
            raise ValueError(f"{path} is not a per-run CSV of `sweep` ({error})") from None
        if not evaluations:
            raise ValueError(f"{path} holds no evaluation rows, only its header: restore it")
        if ROLLOUT_SUCCESS not in evaluations[0]:
            raise ValueError(f"{path} has no {ROLLOUT_SUCCESS} column")
        # An evaluation before any training episode ended has no rollout success (NaN):
        # the early figure is the first there is. Without one at the last evaluation
        # (a CSV from before the column) whether the run learned cannot be told.
        logged = [(row["step"], row[ROLLOUT_SUCCESS]) for row in evaluations]
        logged = [(step, value) for step, value in logged if not math.isnan(value)]
        if not logged or math.isnan(evaluations[-1][ROLLOUT_SUCCESS]):
            raise ValueError(
                f"{path}: its {ROLLOUT_SUCCESS} is missing at its last evaluation (a CSV "
                "from before the column); this check needs it"
            )
        rows.append(
            {
                "variant": path.parent.name,
                "seed": int(path.stem.removeprefix("seed")),
                "early_step": logged[0][0],
                "early": logged[0][1],
                "highest": max(value for _, value in logged),
                "last": logged[-1][1],
                "learned": logged[-1][1] >= learned,
            }
        )
    return sorted(rows, key=lambda row: (row["early"], row["variant"], row["seed"]))


def variant_rows(runs: list[dict]) -> list[dict]:
    return [
        {
            "variant": variant,
            "learned": sum(r["learned"] for r in runs if r["variant"] == variant),
            "runs": sum(r["variant"] == variant for r in runs),
        }
        for variant in sorted({r["variant"] for r in runs})
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results/figure4"))
    parser.add_argument("--learned", type=float, default=0.1)
    args = parser.parse_args()
    if not 0.0 < args.learned <= 1.0:  # NaN too
        raise ValueError(f"--learned {args.learned}: a success rate, in (0, 1]")
    if not (args.results / "runs").is_dir():
        raise ValueError(
            f"{args.results / 'runs'} does not exist; pass --results of a study "
            "that `sweep` wrote (it holds runs/<variant>/seed<k>.csv)"
        )
    runs = run_rows(args.results, args.learned)
    if not runs:
        raise ValueError(f"no per-run CSVs in {args.results / 'runs'}")
    variants = variant_rows(runs)
    print(format_table(variants, ["variant", "learned", "runs"]), end="\n\n", flush=True)
    summary = {"results": str(args.results), "learned_at": args.learned, "variants": variants}
    emit_report({**summary, "runs": runs}, runs, list(runs[0]))


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
