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

A hypothesis whose seeds are not all in (its sweep config's ``variants`` plan more
seeds of the variant or its baseline than the tables hold, or hold none yet) reads **not
decided**, with how many of each have finished (per-run CSVs in ``runs/`` that reach
``total_timesteps``): no word is quoted from a part of the plan's seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from src.rl.evaluations import read_evaluations
from src.study.summary import read_summary, summary_cell
from src.utils.errors import exit_status
from src.utils.report import emit_report

SAMPLED = "sampled_success_rate"


def _probability(row: dict[str, str], baseline: str, table: Path) -> str:
    key = f"p_improvement_vs_{baseline}"
    point, low, high = (summary_cell(row, key + end, table) for end in ("", "_low", "_high"))
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def planned_seeds(config: dict) -> dict[str, int]:
    """Seeds the sweep config plans, by variant (each ``rl`` config's name is its
    variant's, as ``configs/rl/`` has them); empty for a config without ``variants``."""
    planned: dict[str, int] = {}
    for spec in config.get("variants") or []:
        try:
            name, seeds = Path(spec["config"]).stem, len(spec["seeds"])
        except (KeyError, TypeError):
            raise ValueError(f"sweep.yaml: {spec!r} is not a variant with seeds") from None
        planned[name] = planned.get(name, 0) + seeds  # a variant may be listed twice
    return planned


def finished_seeds(results: Path, variant: str, total: int) -> int:
    """The per-run CSVs of ``variant`` in ``results/runs/`` whose last evaluation reached
    ``total`` steps: its finished runs, those held out of the tables included."""
    return sum(
        bool(rows) and rows[-1]["step"] >= total
        for rows in map(read_evaluations, sorted((results / "runs" / variant).glob("seed*.csv")))
    )


def not_decided(
    results: Path, name: str, variant: str, baseline: str, config: dict, planned: dict[str, int]
) -> dict[str, str]:
    """The row of a hypothesis whose planned seeds are not all in the tables yet."""
    total = config.get("total_timesteps")
    if not isinstance(total, int):
        raise ValueError(f"{results / 'sweep.yaml'} has no total_timesteps")
    done = {
        who: f"{finished_seeds(results, who, total)} of {planned[who]}"
        for who in (variant, baseline)
    }
    return {
        "hypothesis": name,
        "comparison": f"`{variant}` above `{baseline}`",
        "seeds": f"{done[variant]} against {done[baseline]} finished",
        "P(AUC > baseline) [95 % CI]": "–",
        "verdict": "not decided",
    }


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
    planned = planned_seeds(config)
    unknown = [n for n in (variant, baseline) if planned and n not in planned]
    if unknown:
        raise ValueError(
            f"{name}: {', '.join(unknown)} is not a variant of the study (its variants: "
            f"{', '.join(planned)})"
        )
    comparisons = config.get("comparisons") or []
    written_by_sweep = baseline == study_baseline or any(
        isinstance(c, dict) and c.get("baseline") == baseline and variant in c.get("variants", [])
        for c in comparisons
    )
    if baseline == study_baseline:
        folder, tables = results, [results / "summary.csv"]
    else:  # the sweep's layout, or one comparison written by `compare` alone
        folder = results / f"vs_{baseline}"
        tables = [folder / metric / "summary.csv", folder / "summary.csv"]
    table = next((path for path in tables if path.is_file()), None)
    if table is None and planned and written_by_sweep:  # its runs are not in yet
        return not_decided(results, name, variant, baseline, config, planned)
    if table is None:
        raise ValueError(
            f"{name}: no {tables[0]}: compare {variant} against {baseline} first (a "
            "baseline other than the study's is a `comparisons:` entry of the sweep "
            "config, written by `python -m src.cli sweep --config <its config> "
            "--results_only`)"
        )
    rows = read_summary(table)
    verdict_key = f"verdict_vs_{baseline}"
    if planned and any(
        summary_cell(rows[who], "seeds", table, int) < planned[who]
        if who in rows and "seeds" in rows[who]
        else who not in rows
        for who in (variant, baseline)
    ):
        return not_decided(results, name, variant, baseline, config, planned)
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
