#!/usr/bin/env bash
# Set up everything into .venv/ at the repository root (idempotent: a second run with
# an unchanged pyproject.toml installs nothing).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
STAMP=".venv/.installed-$(sha256sum pyproject.toml | cut -c1-16)"

if [[ -f "$STAMP" ]]; then
    exit 0
fi
if [[ ! -x .venv/bin/python ]]; then
    echo "[setup] creating .venv with $($PYTHON --version)"
    "$PYTHON" -m venv .venv
fi
echo "[setup] installing into .venv (first time: a few minutes)"
.venv/bin/python -m pip install --quiet --upgrade pip
# torch first and pinned: 2.13.0 is the CPU wheel kept on the project's machines; left
# to the resolver, torch would come as a multi-GB CUDA build.
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[dev]"
rm -f .venv/.installed-*
touch "$STAMP"
echo "[setup] done"
