#!/usr/bin/env bash
# Re-execute the notebooks in place, top to bottom, and save them with their outputs (the
# committed copies carry them; tests/test_notebooks.py checks that they do). Their files go
# to outputs/notebooks/. Small sizes unless DREAMER_NOTEBOOK_FULL=1; names select notebooks:
#   bash scripts/refresh_notebooks.sh                       # all of them
#   bash scripts/refresh_notebooks.sh notebooks/02_dreams.ipynb
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ "$#" -eq 0 ]; then set -- notebooks/*.ipynb; fi
exec .venv/bin/python - "$@" <<'PY'
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from ipykernel.kernelspec import write_kernel_spec
from nbclient import NotebookClient

kernels = Path(tempfile.mkdtemp(prefix="dreamer-kernels-"))
# This interpreter's kernel (the venv's), under a name no user kernel spec shadows.
write_kernel_spec(kernels / "kernels" / "dreamer-policy")
os.environ["JUPYTER_PATH"] = str(kernels)
for name in sys.argv[1:]:
    path = Path(name).resolve()
    notebook = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    NotebookClient(
        notebook,
        timeout=600,
        kernel_name="dreamer-policy",
        record_timing=False,  # no timestamps in the committed file: diffs show content only
        resources={"metadata": {"path": str(path.parent)}},
    ).execute()
    notebook.metadata["kernelspec"] = {
        "display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"
    }
    nbformat.write(notebook, path)
    print(f"{path.name}: executed in {time.perf_counter() - start:.0f} s", flush=True)
PY
