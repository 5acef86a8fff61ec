"""The layout is the architecture: stages import only downward, no module imports in a
circle, and what the fingerprint counts as learning code follows from where a file lives."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from src.rl.records.fingerprint import NOT_LEARNING, is_learning_source

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
# Lowest first. A module may import its own stage and the stages below it.
STAGES = (
    "src/utils/",
    "src/kitchen/",
    "src/data/",
    "src/diffusion/",
    "src/encoder/",
    "src/envs/",
    "src/rl/",
    "src/study/",
    "src/bench/",
    "src/quickstart.py",
    "src/cli.py",
)
# study and bench both sit on rl; neither reads the other.
SIBLINGS = {("src/study/", "src/bench/"), ("src/bench/", "src/study/")}
MAX_MODULE_LINES = 600


def _modules() -> dict[str, Path]:
    """dotted name → file of every module under src/."""
    found = {}
    for path in SRC.rglob("*.py"):
        relative = path.relative_to(ROOT).with_suffix("")
        parts = relative.parts[:-1] if relative.name == "__init__" else relative.parts
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """The project modules that ``path`` imports (``from src.x import y`` names module
    ``src.x.y`` when there is one, else ``src.x``)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{alias.name}" for alias in node.names] + [node.module]
        else:
            continue
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name.startswith("src") and name != "src":
                found.add(name)
    return found


def _relative(module: str) -> str:
    return MODULES[module].relative_to(ROOT).as_posix()


def _stage(relative: str) -> int:
    for index, stage in enumerate(STAGES):
        if relative == stage or (stage.endswith("/") and relative.startswith(stage)):
            return index
    raise AssertionError(f"{relative} belongs to no stage of {STAGES}: add it to one")


def test_every_module_belongs_to_a_stage():
    for module in MODULES:
        if module != "src":
            _stage(_relative(module))


def test_no_module_imports_a_higher_stage():
    upward = []
    for module, path in MODULES.items():
        if module == "src":
            continue
        here = _relative(module)
        for imported in _imports(path, top_level_only=False):
            there = _relative(imported)
            pair = tuple(STAGES[_stage(p)] for p in (here, there))
            if _stage(there) > _stage(here) or pair in SIBLINGS:
                upward.append(f"{here} imports {there}")
    assert upward == []


def test_no_import_cycle_among_modules():
    graph = {module: _imports(path, top_level_only=True) for module, path in MODULES.items()}
    state: dict[str, int] = {}  # 1: on the path, 2: done
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for imported in sorted(graph.get(module, ())):
            # A package's __init__ is imported by its modules first: not a cycle.
            if module.startswith(imported + "."):
                continue
            if state.get(imported) == 1:
                cycles.append(" -> ".join([*path[path.index(imported) :], imported]))
            elif imported not in state:
                visit(imported, [*path, imported])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_learning_code_never_imports_what_the_fingerprint_leaves_out():
    """Else a change to a study or a benchmark could change a run without changing its
    fingerprint. Recording (``src/rl/records/``) is imported by training to write the
    records, which training never reads back; the printed tables (``report.py``) by the
    commands that print them."""
    leaks = []
    for module, path in MODULES.items():
        here = _relative(module)
        if module == "src" or not is_learning_source(here):
            continue
        for imported in _imports(path, top_level_only=False):
            there = _relative(imported)
            allowed = there.startswith("src/rl/records/") or there == "src/utils/report.py"
            if not is_learning_source(there) and not allowed:
                leaks.append(f"{here} imports {there}")
    assert leaks == []


@pytest.mark.parametrize(
    ("relative", "learning"),
    [
        ("src/rl/train.py", True),
        ("src/rl/runs/checkpoints.py", True),
        ("src/envs/dreamer_kitchen.py", True),
        ("src/cli.py", False),
        ("src/study/sweep.py", False),
        ("src/bench/train.py", False),
        ("src/rl/records/fingerprint.py", False),
        ("src/utils/report.py", False),
        ("src/utils/io.py", True),
        # Paths of runs recorded before the move are judged where the file lives now.
        ("src/rl/sweep.py", False),
        ("src/rl/bench_train.py", False),
        ("src/rl/checkpoints.py", True),
    ],
)
def test_what_counts_as_learning_code_follows_from_the_place(relative, learning):
    assert is_learning_source(relative) is learning
    assert all((ROOT / place).exists() for place in NOT_LEARNING)


def test_each_package_says_what_it_owns():
    for init in SRC.rglob("__init__.py"):
        docstring = ast.get_docstring(ast.parse(init.read_text()))
        assert docstring and len(docstring.split()) >= 8, f"{init} needs a docstring"


def test_no_module_is_over_the_size_limit():
    long = {
        _relative(module): lines
        for module, path in MODULES.items()
        if (lines := len(path.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}
