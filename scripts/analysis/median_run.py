"""Which run of a variant a study ships: the one with the median eval AUC among its seeds,
the shipping protocol of the pre-registered plans (results/latent/PLAN.md, "Shipping a
policy"), computed from the study's committed per-run CSVs:

    python scripts/analysis/median_run.py results/latent ppo_dreamer_latent \
        [--runs_root runs/latent] [--name ppo_dreamer_latent_kettle]

The AUC is compare's (``src.study.curves.run_scores``) over the common budget of every
run of the study, the budget ``per_run.md`` and ``summary.md`` use once no run is held
back; the AUCs printed here are that table's. With an even number of seeds the lower of
the two middle runs is taken; equal AUCs are ordered by seed. Prints the chosen run and
the ``export_policy`` command for its run directory, then the variant's runs by AUC and
one JSON line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from src.study.curves import common_budget, find_runs, load_run, run_scores
from src.utils.report import emit_report

# compare's default threshold for a success rate; steps to it are not used here, but
# run_scores computes them beside the AUC.
THRESHOLD = 0.9


def _seed(name: str) -> int:
    return int(name.removeprefix("seed")) if name.removeprefix("seed").isdigit() else 1 << 30


def median_run(results: Path, variant: str) -> tuple[list[dict], dict]:
    """(the variant's runs with their AUCs, lowest first; the chosen one). ``ValueError``
    naming the problem when the study holds no such variant."""
    runs_dir = results / "runs"
    if not runs_dir.is_dir():
        raise ValueError(f"{runs_dir} does not exist: give a study's results folder")
    runs = [run for v, name, source in find_runs([runs_dir]) if (run := load_run(v, name, source))]
    mine = [run for run in runs if run.variant == variant]
    if not mine:
        found = ", ".join(sorted({run.variant for run in runs})) or "none"
        raise ValueError(f"no runs of {variant} in {runs_dir} (its variants: {found})")
    budget = common_budget(runs)
    aucs = run_scores(mine, THRESHOLD, budget)["auc"]
    rows = sorted(
        (
            {"run": run.name, "auc": round(float(auc), 6), "last_step": int(run.steps[-1])}
            for run, auc in zip(mine, aucs, strict=True)
        ),
        key=lambda row: (row["auc"], _seed(row["run"])),
    )
    return rows, {**rows[(len(rows) - 1) // 2], "budget": [int(budget[0]), int(budget[1])]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="a study's results folder (results/<study>)")
    parser.add_argument("variant")
    parser.add_argument(
        "--runs_root", type=Path, default=None, help="the study's run directories (runs/<study>)"
    )
    parser.add_argument("--name", default=None, help="the shipped file's name, without .zip")
    args = parser.parse_args(argv)
    try:
        rows, chosen = median_run(args.results, args.variant)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    runs_root = args.runs_root or Path("runs") / args.results.name
    run_dir = runs_root / args.variant / chosen["run"]
    name = args.name or f"{args.variant}_{args.results.name}"
    command = f"python -m src.cli export_policy --policy {run_dir} --out checkpoints/{name}.zip"
    print(
        f"the median eval AUC of {len(rows)} runs of {args.variant}, over env steps "
        f"{chosen['budget'][0]}–{chosen['budget'][1]}: {chosen['run']} ({chosen['auc']:.3f})\n"
        f"to ship it: {command}\n"
    )
    table = [{**row, "chosen": "median" if row["run"] == chosen["run"] else ""} for row in rows]
    summary = {"variant": args.variant, **chosen, "run_dir": str(run_dir), "command": command}
    emit_report(summary, table, list(table[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
