"""The notebooks under ``notebooks/``: the committed copies carry the outputs of a run from
top to bottom (cheap), and each one still runs against the current code (slow: it
executes an in-memory copy with small sizes, so the committed file is left as it is).

``bash scripts/refresh_notebooks.sh`` re-executes them in place and saves the outputs.
"""

from __future__ import annotations

import time
from pathlib import Path

import nbformat
import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = ["01_data", "02_dreams", "03_results"]
# Each notebook takes under ~2 minutes on 2 cores; a cell stuck for this long has failed.
CELL_TIMEOUT_S = 300
KERNEL_NAME = "dreamer-policy-tests"
REFRESH = "bash scripts/refresh_notebooks.sh"


def test_the_three_notebooks_are_there():
    assert [path.stem for path in NOTEBOOKS] == EXPECTED


def _code_cells(notebook) -> list:
    return [cell for cell in notebook.cells if cell.cell_type == "code"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_committed_notebook_carries_its_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    nbformat.validate(notebook)
    cells = _code_cells(notebook)
    counts = [cell.execution_count for cell in cells]
    assert counts == list(range(1, len(cells) + 1)), (
        f"{path.name} was not executed top to bottom in one kernel (execution counts "
        f"{counts}); run {REFRESH}"
    )
    errors = [
        f"cell {notebook.cells.index(cell)}: {output.ename}: {output.evalue}"
        for cell in cells
        for output in cell.outputs
        if output.output_type == "error"
    ]
    assert not errors, f"{path.name} was saved with errors {errors}; run {REFRESH}"
    figures = [
        output
        for cell in cells
        for output in cell.outputs
        if any(mime.startswith("image/") for mime in output.get("data", {}))
    ]
    assert figures, f"{path.name} has no figures in its outputs; run {REFRESH}"


@pytest.fixture
def notebook_kernel(tmp_path, monkeypatch) -> str:
    """A kernel spec for this interpreter (the venv's), under a name no user spec has."""
    from ipykernel.kernelspec import write_kernel_spec

    write_kernel_spec(tmp_path / "jupyter" / "kernels" / KERNEL_NAME)
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    return KERNEL_NAME


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_notebook_runs_with_small_sizes(path, notebook_kernel, tmp_path, monkeypatch):
    from nbclient import NotebookClient

    # Small sizes, outputs in tmp_path, and an empty Minari store: each notebook records
    # the small dataset it needs, as on a fresh clone.
    monkeypatch.delenv("DREAMER_NOTEBOOK_FULL", raising=False)
    monkeypatch.setenv("DREAMER_NOTEBOOK_OUT", str(tmp_path / "outputs"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT_S,
        kernel_name=notebook_kernel,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    start = time.perf_counter()
    try:
        client.execute()  # raises CellExecutionError, with the cell's traceback, on an error
    finally:
        nbformat.write(notebook, tmp_path / path.name)  # the executed copy, to inspect
    print(f"{path.name}: {time.perf_counter() - start:.0f} s")
    assert all(cell.execution_count for cell in _code_cells(notebook))
