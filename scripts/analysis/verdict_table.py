"""A study's hypotheses as one Markdown table, each row read from the tables the sweep
wrote, so that a README quotes the words and intervals the plan's rule computed rather
than copies of them:

    python scripts/analysis/verdict_table.py results/latent \
        --hypothesis H1 ppo_dreamer_latent ppo_state \
        --hypothesis H2 ppo_dreamer_latent ppo_image_latent

A hypothesis against the study's baseline (its ``sweep.yaml``'s ``baseline``) reads
``results/<study>/summary.csv``; against any other baseline, the comparison the sweep's
``comparisons:`` wrote in ``results/<study>/vs_<baseline>/success_rate/summary.csv``
(``sweep --results_only`` writes them from the per-run CSVs). Each row: P(AUC of the
variant > AUC of the baseline) on the headline evaluations with its 95 % interval and the
verdict there, P on the rule's ``confirm_metric`` (the training rollouts, which "helps"
also needs where the plan says so), and P on the sampled-action evaluations beside it
where the study has them. Then one JSON line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from src.study.summary import read_summary, summary_cell
from src.utils.errors import exit_status
from src.utils.report import emit_report

SAMPLED = "sampled_success_rate"


def _probability(row: dict[str, str], baseline: str, table: Path) -> str:
    key = f"p_improvement_vs_{baseline}"
    point, low, high = (summary_cell(row, key + end, table) for end in ("", "_low", "_high"))
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def hypothesis_row(results: Path, name: str, variant: str, baseline: str) -> dict[str, str]:
    """One hypothesis's row; ``ValueError`` naming the missing table or row and the fix."""
    if variant == baseline:
        raise ValueError(f"{name}: {variant} against itself; name another baseline")
    try:
        config = yaml.safe_load((results / "sweep.yaml").read_text())
        study_baseline = config["baseline"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
        raise ValueError(f"{results / 'sweep.yaml'} is not a sweep's config ({error!r})") from None
    metric = config.get("metric", "success_rate")
    rule = config.get("verdict") or {}
    if not isinstance(rule, dict):
        raise ValueError(f"{results / 'sweep.yaml'}: its verdict is not a rule ({rule!r})")
    confirm = rule.get("confirm_metric")
    if baseline == study_baseline:
        folder, tables = results, [results / "summary.csv"]
    else:  # the sweep's layout, or one comparison written by `compare` alone
        folder = results / f"vs_{baseline}"
        tables = [folder / metric / "summary.csv", folder / "summary.csv"]
    table = next((path for path in tables if path.is_file()), None)
    if table is None:
        raise ValueError(
            f"{name}: no {tables[0]}: compare {variant} against {baseline} first (a "
            "baseline other than the study's is a `comparisons:` entry of the sweep "
            "config, written by `python -m src.cli sweep --config <its config> "
            "--results_only`)"
        )
    rows = read_summary(table)
    verdict_key = f"verdict_vs_{baseline}"
    if variant not in rows or verdict_key not in rows[variant]:
        what = "no row of" if variant not in rows else "no verdict (no rule) for"
        raise ValueError(f"{name}: {table} has {what} {variant} against {baseline}")
    row = rows[variant]
    if "seeds" not in row or (baseline in rows and "seeds" not in rows[baseline]):
        raise ValueError(f"{table} has no seeds column: write it again with `sweep --results_only`")
    borderline = row.get(f"{verdict_key}_borderline", "")
    out = {
        "hypothesis": name,
        "comparison": f"`{variant}` above `{baseline}`",
        "seeds": f"{row['seeds']} against {rows[baseline]['seeds']}"
        if baseline in rows
        else row["seeds"],
        "P(AUC > baseline) [95 % CI]": _probability(row, baseline, table),
        "verdict": row[verdict_key] + (" (borderline)" if borderline else ""),
    }
    if confirm is not None:  # the metric "helps" also needs, where the rule names one
        out[f"P, {confirm}"] = (
            f"{summary_cell(row, f'p_improvement_vs_{baseline}_{confirm}', table):.2f}"
        )
    sampled = folder / SAMPLED / "summary.csv"
    if sampled.is_file() and variant in (sampled_rows := read_summary(sampled)):
        out["P, sampled actions [95 % CI]"] = _probability(sampled_rows[variant], baseline, sampled)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="a study's results folder (results/<study>)")
    parser.add_argument(
        "--hypothesis",
        nargs=3,
        action="append",
        required=True,
        metavar=("NAME", "VARIANT", "BASELINE"),
        help="one row: its name, the variant, the baseline it is compared with",
    )
    args = parser.parse_args(argv)
    if not (args.results / "sweep.yaml").is_file():
        print(
            f"error: {args.results / 'sweep.yaml'} does not exist: give a study's results "
            "folder, as `sweep` writes it",
            file=sys.stderr,
        )
        return 2
    try:
        rows = [hypothesis_row(args.results, *hypothesis) for hypothesis in args.hypothesis]
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    columns = list(dict.fromkeys(key for row in rows for key in row))
    emit_report({"study": args.results.name, "hypotheses": rows}, rows, columns)
    return 0


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
