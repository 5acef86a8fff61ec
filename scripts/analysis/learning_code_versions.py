"""Which runs of a study share their learning code, from git alone: for runs that record
only their commits (``results/<study>/commit.txt``, as Figure 4's do), not a fingerprint.

    python scripts/analysis/learning_code_versions.py [--results results/figure4]
        [--out results/figure4/code_versions.md]

A run's code, at each commit it trained from (a resumed run may have several), is its
learning source, its variant's config (with the study's overrides, ``sweep.yaml``) and
its subgoal model, as ``src/study/code_versions.py`` reads them from git.

Two commits ran the same learning code for a variant exactly when all three are the
same blobs. A start "with uncommitted changes" ran code that git does not hold: its
code is unknown. Library versions and the machine's precisions are not in git either,
so runs that share code may still differ in those (the fingerprint that runs record now
has them). Writes a Markdown report; prints where it wrote it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import yaml

from src.rl.records.run_fingerprints import digest, flat_differences
from src.study.code_versions import (
    Git,
    changed_files,
    learning_source,
    model_blobs,
    parse_commits,
    variant_config,
)
from src.utils.errors import exit_status
from src.utils.io import atomic_path, check_output_file
from src.utils.report import format_table


def _label(prefix: str, keys: dict[str, str], key: str) -> str:
    """A stable short name per distinct key, in the order keys are first met."""
    if key not in keys:
        keys[key] = f"{prefix}{len(keys) + 1}"
    return keys[key]


def analyse(results: Path, repo: Path) -> dict[str, Any]:
    """The study's runs by code version, and what each label stands for."""
    git = Git(repo)
    for name in ("commit.txt", "sweep.yaml"):
        if not (results / name).is_file():
            raise ValueError(
                f"{results / name} does not exist: give --results of a study that `sweep` "
                "wrote (it holds commit.txt and sweep.yaml)"
            )
    runs = parse_commits((results / "commit.txt").read_text())
    if not runs:
        raise ValueError(f"{results / 'commit.txt'} names no run: the study has none finished")
    sweep = yaml.safe_load((results / "sweep.yaml").read_text())
    configs, overrides = {}, {}
    for spec in sweep["variants"]:
        path = repo / spec["config"]
        variant = (yaml.safe_load(path.read_text()) or {}).get("variant", path.stem)
        configs[variant] = spec["config"]
        overrides[variant] = {**(sweep.get("overrides") or {}), **(spec.get("overrides") or {})}

    commits = git.in_order({s.commit for segments in runs.values() for s in segments})
    sources = {commit: learning_source(git, commit) for commit in commits}
    source_keys: dict[str, str] = {}
    source_of = {commit: _label("S", source_keys, digest(sources[commit])) for commit in commits}

    config_keys: dict[str, dict[str, str]] = {}
    model_keys: dict[str, str] = {}
    version_keys: dict[str, str] = {}
    versions: dict[str, dict[str, Any]] = {}
    config_values: dict[str, dict[str, dict]] = {}
    model_values: dict[str, dict[str, str | None]] = {}
    run_rows = []
    for name, segments in sorted(runs.items()):
        variant = name.split("/")[0]
        labels = []
        for segment in segments:
            if segment.dirty:
                labels.append(f"unknown ({segment.commit[:7]} had uncommitted changes)")
                continue
            config = variant_config(git, segment.commit, configs[variant], overrides[variant])
            config_label = _label("C", config_keys.setdefault(variant, {}), digest(config))
            config_values.setdefault(variant, {})[config_label] = config
            model = model_blobs(git, segment.commit, config)
            model_label = "none"
            if model is not None:
                model_label = _label("M", model_keys, digest(model))
                model_values[model_label] = model
            source_label = source_of[segment.commit]
            parts = {"source": source_label, "config": config_label, "model": model_label}
            label = _label("V", version_keys, digest([variant, parts]))
            entry = versions.setdefault(label, {"variant": variant, **parts, "runs": []})
            if name not in entry["runs"]:
                entry["runs"].append(name)
            labels.append(label)
        if not segments:
            code = "unknown (no commit recorded)"
        elif len(set(labels)) == 1:
            code = labels[0]
        else:
            code = "mixed: " + " then ".join(
                f"{label} from step {segment.step}" if index else label
                for index, (label, segment) in enumerate(zip(labels, segments, strict=True))
            )
        run_rows.append({"run": name, "variant": variant, "code": code, "segments": segments})
    return {
        "commits": commits,
        "sources": sources,
        "source_of": source_of,
        "versions": versions,
        "runs": run_rows,
        "configs": config_values,
        "models": model_values,
    }


def _join(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _variant_sentence(variant: str, rows: list[dict]) -> str:
    """The sentence "**v** (5 runs, 3 code versions): seed0 and seed1 share V2; seed2 alone
    on V3; …"."""
    groups: dict[str, list[str]] = {}
    for row in rows:
        groups.setdefault(row["code"], []).append(row["run"].split("/")[1])
    phrases = []
    for code, seeds in groups.items():
        if not code.startswith("V"):
            phrases += [f"{seed} {code}" for seed in seeds]
        elif len(seeds) > 1:
            phrases.append(f"{_join(seeds)} share {code}")
        else:
            phrases.append(f"{seeds[0]} alone on {code}")
    return f"- **{variant}** ({len(rows)} runs, {len(groups)} codes): " + "; ".join(phrases) + "."


def _segments(row: dict) -> str:
    return " then ".join(
        segment.commit[:7] + " (dirty)" * segment.dirty + (f" from {segment.step}" if index else "")
        for index, segment in enumerate(row["segments"])
    )


def _source_rows(analysis: dict[str, Any]) -> list[dict]:
    """One row per learning source, in commit order, with what changed from the one
    before."""
    rows: dict[str, dict] = {}
    previous = None
    for commit in analysis["commits"]:
        label = analysis["source_of"][commit]
        if label in rows:
            rows[label]["commits"] += ", " + commit[:7]
            continue
        files = analysis["sources"][commit]
        changed = changed_files(analysis["sources"][previous], files) if previous else []
        rows[label] = {
            "source": label,
            "commits": commit[:7],
            "files": len(files),
            "changed from the S before": "; ".join(changed) or "(the first)",
        }
        previous = commit
    return list(rows.values())


def _config_lines(configs: dict[str, dict[str, dict]]) -> list[str]:
    lines = []
    for variant, by_label in configs.items():
        labels = list(by_label)
        if len(labels) == 1:
            lines.append(f"- {variant}: one config ({labels[0]}) at every commit it ran from")
        for before, after in zip(labels, labels[1:], strict=False):
            diff = [
                f"`{key}` {old!r} → {new!r}"
                for key, old, new in flat_differences(by_label[before], by_label[after])
            ]
            lines.append(f"- {variant} {after} differs from {before}: {'; '.join(diff)}")
    return lines


def report(analysis: dict[str, Any], results: Path) -> str:
    runs, versions = analysis["runs"], analysis["versions"]
    by_variant: dict[str, list[dict]] = {}
    for row in runs:
        by_variant.setdefault(row["variant"], []).append(row)
    one_code = sum(
        len({row["code"] for row in rows}) == 1 and rows[0]["code"].startswith("V")
        for rows in by_variant.values()
    )
    lines = [
        f"# Learning code of the {len(runs)} runs in {results.as_posix()}",
        "",
        "Computed from git by `python scripts/analysis/learning_code_versions.py --results "
        f"{results.as_posix()}`. What counts (its docstring): the files under `src/` that "
        "`src/rl/train.py` imports, less the modules that do not train, compared function by "
        "function without comments and docstrings; the variant's config as parsed, with the "
        "study's overrides; the subgoal model's files. Runs of one code "
        "version (V) ran the same learning code; library versions and the machine's "
        "precisions are not in git, so they may still differ in those. A start with "
        "uncommitted changes ran code git does not hold: unknown.",
        "",
        "## Which runs share code",
        "",
        *[_variant_sentence(variant, rows) for variant, rows in by_variant.items()],
        "",
        f"{one_code} of {len(by_variant)} variants ran all their seeds on one code version.",
        "",
        "## Each run",
        "",
        format_table(
            [{"run": r["run"], "code": r["code"], "commits": _segments(r)} for r in runs],
            ["run", "code", "commits"],
        ),
        "",
        "## Code versions",
        "",
        "One learning source (S), one config of the variant (C), one subgoal model (M).",
        "",
        format_table(
            [
                {"version": label, **entry, "runs": ", ".join(entry["runs"])}
                for label, entry in versions.items()
            ],
            ["version", "variant", "source", "config", "model", "runs"],
        ),
        "",
        "## Learning sources",
        "",
        "Two recorded commits ran the same learning source exactly when they share an S.",
        "",
        format_table(
            _source_rows(analysis), ["source", "commits", "files", "changed from the S before"]
        ),
        "",
        "## Configs",
        "",
        *_config_lines(analysis["configs"]),
        "",
        "## Subgoal models",
        "",
        *[
            f"- {label}: " + ", ".join(f"`{path}` blob {blob}" for path, blob in blobs.items())
            for label, blobs in analysis["models"].items()
        ],
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("results/figure4"))
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument(
        "--out", type=Path, default=None, help="default: <results>/code_versions.md"
    )
    args = parser.parse_args(argv)
    out = check_output_file(args.out or args.results / "code_versions.md", "--out")
    analysis = analyse(args.results, args.repo)
    with atomic_path(out) as tmp:
        tmp.write_text(report(analysis, args.results))
    summary = {row["run"]: row["code"] for row in analysis["runs"]}
    print(json.dumps({"out": str(out), "versions": len(analysis["versions"]), "runs": summary}))
    return 0


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
