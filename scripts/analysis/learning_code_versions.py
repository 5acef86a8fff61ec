"""Which runs of a study share their learning code, from git alone: for runs that record
only their commits (``results/<study>/commit.txt``, as Figure 4's do), not a fingerprint.

    python scripts/analysis/learning_code_versions.py [--results results/figure4]
        [--out results/figure4/code_versions.md]

A run's code, at each commit it trained from (a resumed run may have several), is:

- the **learning source**: the files under ``src/`` that ``src/rl/train.py`` imports at
  that commit, followed through every import statement of every file reached (those
  inside functions too, and module names written as strings: Gymnasium's entry points,
  a package's lazy ``_EXPORTS``), less the modules that do not train
  (``src.rl.fingerprint.NOT_LEARNING``: command lines, benchmarks, the sweep's
  launcher, compare, what reads saved policies, report tables, provenance). Read
  statically, so a file counts when the run could import it. Compared as code: each
  top-level function and class by its syntax tree, the rest of a module as one, so
  comments, docstrings and layout do not count, nor the functions that only record a
  run's commits (:data:`PROVENANCE_UNITS`);
- the variant's **config**: its YAML as parsed (comments do not count) with the study's
  overrides (``sweep.yaml``); the defaults it does not set are code, in
  ``src/rl/config.py``;
- the **subgoal model**: the git blobs of the model file and its JSON config, for
  variants that imagine (``env.kwargs.checkpoint``, default
  ``checkpoints/subgoal_cpu.safetensors``).

Two commits ran the same learning code for a variant exactly when all three are the
same blobs. A start "with uncommitted changes" ran code that git does not hold: its
code is unknown. Library versions and the machine's precisions are not in git either,
so runs that share code may still differ in those (the fingerprint that runs record now
has them). Writes a Markdown report; prints where it wrote it.
"""

from __future__ import annotations

import argparse
import ast
import json
import posixpath
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from src.rl.config import BASE_KEY, merge_configs
from src.rl.fingerprint import CONFIG_NOT_LEARNING, digest, flatten, is_learning_source
from src.utils.io import atomic_path
from src.utils.report import format_table

ENTRY = "src/rl/train.py"
SHIPPED_MODEL = "checkpoints/subgoal_cpu.safetensors"
DREAMER_ID = "DreamerKitchen-v0"
DIRTY = " (with uncommitted changes)"
MODULE_STRING = re.compile(r"src(\.\w+)+(:\w+)?")
# Functions that only write and read a run's commits.txt, in callbacks.py before they
# moved to src/rl/run_provenance.py (a NOT_LEARNING module): not learning code either.
PROVENANCE_UNITS = (
    "record_run_commit",
    "read_run_commits",
    "read_run_starts",
    "describe_run_starts",
)
SEGMENT = re.compile(r"([0-9a-f]{40})((?: \(with uncommitted changes\))?)(?: from step (\d+))?")


@dataclass(frozen=True)
class Segment:
    """One start of a run: its commit, from which step, and whether it was dirty."""

    commit: str
    step: int
    dirty: bool


class Git:
    """Reads of one repository, blobs cached by id."""

    def __init__(self, repo: Path) -> None:
        self.repo = repo
        self._blobs: dict[str, str] = {}

    def run(self, *args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(self.repo), *args], capture_output=True, text=True, check=True
        ).stdout

    def tree(self, commit: str, under: str) -> dict[str, str]:
        """path → blob id of every file under ``under`` at ``commit``."""
        listing = self.run("ls-tree", "-r", "-z", commit, "--", under)
        files = {}
        for entry in filter(None, listing.split("\0")):
            meta, path = entry.split("\t", 1)
            files[path] = meta.split()[2]
        return files

    def blob(self, blob: str) -> str:
        if blob not in self._blobs:
            self._blobs[blob] = self.run("cat-file", "blob", blob)
        return self._blobs[blob]

    def blob_id(self, commit: str, path: str) -> str | None:
        try:
            return self.run("rev-parse", "--verify", "--quiet", f"{commit}:{path}").strip()
        except subprocess.CalledProcessError:
            return None

    def in_order(self, commits: set[str]) -> list[str]:
        """``commits`` oldest first, as HEAD's history orders them."""
        history = self.run("rev-list", "--reverse", "--topo-order", "HEAD").split()
        position = {commit: index for index, commit in enumerate(history)}
        missing = sorted(commits - set(position))
        if missing:
            raise ValueError(f"commits not in the history of HEAD: {', '.join(missing)}")
        return sorted(commits, key=position.__getitem__)


def parse_commits(text: str) -> dict[str, list[Segment]]:
    """``commit.txt``: "<variant>/seed<k> <commit>[ (with uncommitted changes)]
    [then <commit>… from step N]…" per line → run name → its starts."""
    runs = {}
    for line in text.splitlines():
        if " " not in line:
            continue
        name, described = line.split(" ", 1)
        segments = []
        for part in described.split(" then "):
            match = SEGMENT.fullmatch(part.strip())
            if match is None:  # "unknown (the run did not record it)"
                segments = []
                break
            segments.append(Segment(match[1], int(match[3] or 0), bool(match[2])))
        runs[name] = segments
    return runs


def _module_file(module: str, files: dict[str, str]) -> list[str]:
    """The files importing ``module`` executes: each package's ``__init__.py`` on the
    way, then the module's own file."""
    parts = module.split(".")
    found = []
    for end in range(1, len(parts) + 1):
        base = "/".join(parts[:end])
        for candidate in (f"{base}/__init__.py", f"{base}.py"):
            if candidate in files:
                found.append(candidate)
                break
    return found


def _lazy_exports(tree: ast.Module) -> dict[str, str]:
    """A package's ``_EXPORTS = {name: module}`` (names its ``__getattr__`` imports)."""
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and any(getattr(target, "id", None) == "_EXPORTS" for target in node.targets)
            and isinstance(node.value, ast.Dict)
        ):
            return {
                key.value: value.value
                for key, value in zip(node.value.keys, node.value.values, strict=True)
                if isinstance(key, ast.Constant) and isinstance(value, ast.Constant)
            }
    return {}


def _package_of(path: str) -> str:
    module = path.removesuffix(".py").replace("/", ".")
    if path.endswith("__init__.py"):
        return module.removesuffix(".__init__")
    return module.rpartition(".")[0]


def imported_files(git: Git, commit: str, entry: str = ENTRY) -> dict[str, str]:
    """path → blob of every ``src/`` file that ``entry`` imports at ``commit``, itself
    included, before the NOT_LEARNING filter."""
    files = git.tree(commit, "src")
    if entry not in files:
        raise ValueError(f"{commit[:12]} has no {entry}")
    trees: dict[str, ast.Module] = {}

    def parsed(path: str) -> ast.Module:
        if path not in trees:
            trees[path] = ast.parse(git.blob(files[path]))
        return trees[path]

    seen, pending = set(), [*_module_file("src", files), entry]
    while pending:
        path = pending.pop()
        if path in seen:
            continue
        seen.add(path)
        tree = parsed(path)
        exported = set(_lazy_exports(tree).values())
        for node in ast.walk(tree):
            modules: list[str] = []
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    package = _package_of(path).split(".")
                    package = package[: len(package) - node.level + 1]
                    base = ".".join(filter(None, [*package, base]))
                modules = [base]
                for alias in node.names:
                    target = f"{base}.{alias.name}"
                    init = f"{base.replace('.', '/')}/__init__.py"
                    lazy = _lazy_exports(parsed(init)) if init in files else {}
                    modules.append(lazy.get(alias.name, target))
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                if MODULE_STRING.fullmatch(node.value) and node.value not in exported:
                    modules = [node.value.split(":")[0]]
            for module in modules:
                if module == "src" or module.startswith("src."):
                    pending.extend(_module_file(module, files))
    return {path: files[path] for path in sorted(seen)}


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(body, list)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return tree


def code_units(text: str) -> dict[str, str]:
    """A module's code as its top-level definitions (name → hash of its syntax tree,
    docstrings left out) and ``(module level)`` for the rest: comments, docstrings and
    layout change no unit. :data:`PROVENANCE_UNITS` are left out."""
    units: dict[str, list[str]] = {}
    for node in _strip_docstrings(ast.parse(text)).body:
        name = "(module level)"
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            name = node.name
        if name in PROVENANCE_UNITS:
            continue
        units.setdefault(name, []).append(ast.dump(node))
    return {name: digest(dumps) for name, dumps in units.items()}


def learning_source(git: Git, commit: str) -> dict[str, dict[str, str]]:
    """path → :func:`code_units` of each learning file that ``src/rl/train.py`` imports."""
    return {
        path: code_units(git.blob(blob))
        for path, blob in imported_files(git, commit).items()
        if is_learning_source(path)
    }


def _set_dotted(config: dict, key: str, value: Any) -> None:
    *parents, last = key.split(".")
    for parent in parents:
        config = config.setdefault(parent, {})
    config[last] = value


def variant_config(git: Git, commit: str, path: str, overrides: dict[str, Any]) -> dict | None:
    """The variant's YAML at ``commit`` as parsed, over its ``base`` chain at the same
    commit (src/rl/config.py), the overrides applied, less the keys that decide no
    learning (as a run's fingerprint leaves them out); None when a file is not there."""
    config: dict = {}
    seen: set[str] = set()
    while path not in seen:
        seen.add(path)
        blob = git.blob_id(commit, path)
        if blob is None:
            return None
        values = yaml.safe_load(git.blob(blob)) or {}
        base = values.pop(BASE_KEY, None)
        config = merge_configs(values, config)
        if base is None:
            break
        path = posixpath.normpath(posixpath.join(posixpath.dirname(path), base))
    else:  # a cycle of bases: parse_config refuses it, so no run trained from it
        return None
    for key, value in overrides.items():
        _set_dotted(config, key, value)
    for key in CONFIG_NOT_LEARNING:
        config.pop(key, None)
    return config


def model_blobs(git: Git, commit: str, config: dict | None) -> dict[str, str | None] | None:
    """The blobs of the subgoal model a config's env loads; None where it loads none."""
    env = (config or {}).get("env") or {}
    kwargs = env.get("kwargs") or {}
    imagines = kwargs.get("goal_source", "diffusion") == "diffusion"
    if env.get("id", DREAMER_ID) != DREAMER_ID or not imagines:
        return None
    weights = str(kwargs.get("checkpoint") or SHIPPED_MODEL)
    paths = [weights]
    if weights.endswith(".safetensors"):
        paths.append(weights.removesuffix(".safetensors") + ".json")
    return {path: git.blob_id(commit, path) for path in paths}


def _label(prefix: str, keys: dict[str, str], key: str) -> str:
    """A stable short name per distinct key, in the order keys are first met."""
    if key not in keys:
        keys[key] = f"{prefix}{len(keys) + 1}"
    return keys[key]


def _changed_files(old: dict[str, dict[str, str]], new: dict[str, dict[str, str]]) -> list[str]:
    """``path (added)``, ``path (removed)``, ``path: name, name`` for changed units."""
    changes = []
    for path in sorted(set(old) | set(new)):
        if path not in old or path not in new:
            changes.append(f"{path} ({'added' if path not in old else 'removed'})")
            continue
        before, after = old[path], new[path]
        names = [n for n in sorted(set(before) | set(after)) if before.get(n) != after.get(n)]
        if names:
            changes.append(f"{path}: {', '.join(names)}")
    return changes


def analyse(results: Path, repo: Path) -> dict[str, Any]:
    """The study's runs by code version, and what each label stands for."""
    git = Git(repo)
    runs = parse_commits((results / "commit.txt").read_text())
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
    """"**v** (5 runs, 3 code versions): seed0 and seed1 share V2; seed2 alone on V3; …"."""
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
        changed = _changed_files(analysis["sources"][previous], files) if previous else []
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
            old, new = flatten(by_label[before]), flatten(by_label[after])
            diff = [
                f"`{key}` {old.get(key)!r} → {new.get(key)!r}"
                for key in sorted(set(old) | set(new))
                if old.get(key) != new.get(key)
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
            [{"version": label, **entry, "runs": ", ".join(entry["runs"])}
             for label, entry in versions.items()],  # fmt: skip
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
    analysis = analyse(args.results, args.repo)
    out = args.out or args.results / "code_versions.md"
    with atomic_path(out) as tmp:
        tmp.write_text(report(analysis, args.results))
    summary = {row["run"]: row["code"] for row in analysis["runs"]}
    print(json.dumps({"out": str(out), "versions": len(analysis["versions"]), "runs": summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
