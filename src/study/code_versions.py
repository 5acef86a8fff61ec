"""A run's learning code read from git alone, at the commits it trained from: for runs
that record only their commits (``results/<study>/commit.txt``, as Figure 4's do), not a
fingerprint. ``replicate`` and ``scripts/analysis/learning_code_versions.py`` read it.

A run's code at a commit is:

- the **learning source**: the files under ``src/`` that ``src/rl/train.py`` imports at
  that commit, followed through every import statement of every file reached (those
  inside functions too, and module names written as strings: Gymnasium's entry points,
  a package's lazy ``_EXPORTS``), less the modules that do not train
  (``src.rl.records.fingerprint.NOT_LEARNING``). Read statically, so a file counts when the run
  could import it. Compared as code: each top-level function and class by its syntax
  tree, the rest of a module as one, so comments, docstrings and layout do not count, nor
  the functions that only record a run's commits (:data:`PROVENANCE_UNITS`);
- the variant's **config**: its YAML as parsed, over its base chain at that commit, with
  the study's overrides;
- the **subgoal model**: the git blobs of the model file and its JSON config, for
  variants that imagine.
"""

from __future__ import annotations

import ast
import posixpath
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from src.rl.config import BASE_KEY, base_names, merge_configs
from src.rl.records.fingerprint import CONFIG_NOT_LEARNING, is_learning_source
from src.rl.records.run_fingerprints import digest

ENTRY = "src/rl/train.py"
# The env's default subgoal model at a commit: the file src/diffusion/predictor.py names
# there (SHIPPED_MODEL_NAME), else, before that name existed, subgoal_cpu, the default of
# every commit until 2026-12-24.
SHIPPED_MODEL = "checkpoints/subgoal_cpu.safetensors"
PREDICTOR = "src/diffusion/predictor.py"
SHIPPED_MODEL_NAME = re.compile(r'^SHIPPED_MODEL_NAME = "([^"]+)"', re.MULTILINE)
DREAMER_ID = "DreamerKitchen-v0"
MODULE_STRING = re.compile(r"src(\.\w+)+(:\w+)?")
# Functions that only write and read a run's commits.txt, in callbacks.py before they
# moved to src/rl/records/commits.py (a NOT_LEARNING module): not learning code either.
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
    commit (src/rl/config.py: a base is one file or a list, each over the ones before
    it), the overrides applied, less the keys that decide no learning (as a run's
    fingerprint leaves them out); None when a file is not there."""
    config = _composed_at(git, commit, path, ())
    if config is None:
        return None
    for key, value in overrides.items():
        _set_dotted(config, key, value)
    for key in CONFIG_NOT_LEARNING:
        config.pop(key, None)
    return config


def _composed_at(git: Git, commit: str, path: str, chain: tuple[str, ...]) -> dict | None:
    """The file ``path`` at ``commit`` over its bases; None for a missing file or a cycle
    of bases (which parse_config refuses, so no run trained from it)."""
    if path in chain:
        return None
    blob = git.blob_id(commit, path)
    if blob is None:
        return None
    values = yaml.safe_load(git.blob(blob)) or {}
    base = values.pop(BASE_KEY, None)
    if base is None:
        return values
    merged: dict = {}
    for name in base_names(base, path):
        parent = posixpath.normpath(posixpath.join(posixpath.dirname(path), name))
        composed = _composed_at(git, commit, parent, (*chain, path))
        if composed is None:
            return None
        merged = merge_configs(merged, composed)
    return merge_configs(merged, values)


def model_blobs(git: Git, commit: str, config: dict | None) -> dict[str, str | None] | None:
    """The blobs of the subgoal model a config's env loads; None where it loads none."""
    env = (config or {}).get("env") or {}
    kwargs = env.get("kwargs") or {}
    imagines = kwargs.get("goal_source", "diffusion") == "diffusion"
    if env.get("id", DREAMER_ID) != DREAMER_ID or not imagines:
        return None
    weights = str(kwargs.get("checkpoint") or default_model_at(git, commit))
    if "/" not in weights and git.blob_id(commit, weights) is None:
        weights = f"checkpoints/{weights}"  # a bare shipped name, as the env resolves it
    paths = [weights]
    if weights.endswith(".safetensors"):
        paths.append(weights.removesuffix(".safetensors") + ".json")
    return {path: git.blob_id(commit, path) for path in paths}


def default_model_at(git: Git, commit: str) -> str:
    """The path of the env's default subgoal model at ``commit``."""
    blob = git.blob_id(commit, PREDICTOR)
    named = SHIPPED_MODEL_NAME.search(git.blob(blob)) if blob else None
    return f"checkpoints/{named[1]}" if named else SHIPPED_MODEL


def changed_files(old: dict[str, dict[str, str]], new: dict[str, dict[str, str]]) -> list[str]:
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
