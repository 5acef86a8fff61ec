"""Which run of a variant a study ships: the one with the median eval AUC among its seeds,
the shipping protocol of the pre-registered plans (results/latent/PLAN.md, "Shipping a
policy"), computed from a finished study's committed per-run CSVs:

    python scripts/analysis/median_run.py results/latent ppo_dreamer_latent \
        --runs_root runs/latent --name ppo_dreamer_latent_kettle

The AUC is ``per_run.md``'s: compare's loading and ``run_scores``, on the study's metric
(its ``sweep.yaml``), over the common budget of every run of the study. It is checked
against the headline ``summary.csv``: the same budget, and the variant's seeds all in the
table (a seed held back while the study runs is refused, not counted). With an even
number of seeds the lower of the two middle runs is taken; equal AUCs are ordered by
seed. Prints the chosen run and the ``export_policy`` command for its run directory, then
the variant's runs by AUC and one JSON line.

A run directory that is not on this machine (it went with the machine that trained it)
is named, with the ``replicate`` command that trains the run again from its committed
config, to run from the study's pinned checkout on its CPU kind; the ``export_policy``
command then names the rerun, to ship only where ``replicate`` says that every evaluation
row came back.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import yaml

from src.study.compare import load_runs
from src.study.curves import SUCCESS_METRICS, common_budget, run_scores
from src.study.replicate import rerun_path
from src.study.summary import read_summary, summary_cell
from src.utils.errors import exit_status
from src.utils.report import emit_report

# compare's default threshold for a success rate; steps to it are not used here, but
# run_scores computes them beside the AUC.
THRESHOLD = 0.9


def _seed(name: str) -> int:
    return int(name.removeprefix("seed")) if name.removeprefix("seed").isdigit() else 1 << 30


def _headline(results: Path, variant: str) -> tuple[dict, dict[str, str]]:
    """(the study's sweep config, the variant's row of its headline table)."""
    try:
        config = yaml.safe_load((results / "sweep.yaml").read_text())
        rows = read_summary(results / "summary.csv")
    except (OSError, yaml.YAMLError, csv.Error) as error:
        raise ValueError(
            f"{results} holds no readable sweep.yaml and summary.csv ({error}): give a "
            "study's results folder, as `sweep` writes it"
        ) from None
    if not isinstance(config, dict) or variant not in rows:
        found = ", ".join(sorted(rows)) or "none"
        raise ValueError(
            f"{results / 'summary.csv'} has no row of {variant} (its variants: {found})"
        )
    return config, rows[variant]


def median_run(results: Path, variant: str) -> tuple[list[dict], dict]:
    """(the variant's runs with their AUCs, lowest first; the chosen one). ``ValueError``
    naming the problem when the study holds no such variant, or its tables do not hold
    every committed run yet."""
    config, row = _headline(results, variant)
    table_path = results / "summary.csv"
    metric = config.get("metric", "success_rate")
    if metric not in SUCCESS_METRICS:
        raise ValueError(
            f"{results / 'sweep.yaml'}: metric {metric!r} is none of {', '.join(SUCCESS_METRICS)}"
        )
    seeds = summary_cell(row, "seeds", table_path, int)
    _, variants = load_runs([results / "runs"], metric, ())
    mine = variants.get(variant, [])
    if not mine:
        raise ValueError(f"{results / 'runs'} holds no committed run of {variant}")
    if len(mine) != seeds:
        raise ValueError(
            f"{results / 'summary.csv'} counts {row['seeds']} seeds of {variant} and "
            f"{results / 'runs'} holds {len(mine)}: a seed is held back while the study "
            "runs; choose once every seed is in the tables"
        )
    budget = common_budget([run for runs in variants.values() for run in runs])
    table = tuple(
        summary_cell(row, key, table_path, float) for key in ("budget_start_steps", "budget_steps")
    )
    if any(abs(a - b) > 1e-6 * max(1.0, abs(b)) for a, b in zip(budget, table, strict=True)):
        raise ValueError(
            f"the committed runs' common budget {budget[0]:.0f}–{budget[1]:.0f} is not the "
            f"headline table's {table[0]:.0f}–{table[1]:.0f}: write the tables again "
            "(`sweep --results_only`) first"
        )
    aucs = run_scores(mine, THRESHOLD, budget)["auc"]
    rows = sorted(
        (
            {"run": run.name, "auc": round(float(auc), 6), "last_step": int(run.steps[-1])}
            for run, auc in zip(mine, aucs, strict=True)
        ),
        key=lambda row: (row["auc"], _seed(row["run"])),
    )
    return rows, {**rows[(len(rows) - 1) // 2], "budget": [int(budget[0]), int(budget[1])]}


def _rerun(results: Path, variant: str, run: str) -> tuple[str, Path]:
    """(the ``replicate`` command that trains ``run`` again, the rerun's directory), from
    the study's ``sweep.yaml``, as ``replicate`` reads it."""
    config = yaml.safe_load((results / "sweep.yaml").read_text())
    steps = config.get("total_timesteps")
    if not isinstance(steps, int) or isinstance(steps, bool):
        raise ValueError(
            f"{results / 'sweep.yaml'} gives no total_timesteps ({steps!r}), which a rerun "
            "of the run needs: give the study's results folder, as `sweep` writes it"
        )
    command = f"python -m src.cli replicate {results / 'runs' / variant / run}.csv --steps {steps}"
    root = Path(config.get("output_root", "runs"))
    return command, rerun_path(root, results.name, variant, _seed(run))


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
    print(
        f"the median eval AUC of {len(rows)} runs of {args.variant}, over env steps "
        f"{chosen['budget'][0]}–{chosen['budget'][1]}: {chosen['run']} ({chosen['auc']:.3f})"
    )
    replicate = None
    if not run_dir.is_dir():
        try:
            replicate, rerun_dir = _rerun(args.results, args.variant, chosen["run"])
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        print(
            f"its run directory {run_dir} is not on this machine: train it again from the "
            "study's pinned checkout, on the study's CPU kind, and ship the rerun only where "
            f"replicate says that every evaluation row came back:\n  {replicate}"
        )
        run_dir = rerun_dir
    command = f"python -m src.cli export_policy --policy {run_dir} --out checkpoints/{name}.zip"
    print(f"to ship it: {command}\n")
    table = [{**row, "chosen": "median" if row["run"] == chosen["run"] else ""} for row in rows]
    summary = {
        "variant": args.variant,
        **chosen,
        "run_dir": str(run_dir),
        "replicate": replicate,
        "command": command,
    }
    emit_report(summary, table, list(table[0]))
    return 0


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
