#!/usr/bin/env bash
# Set up everything into .venv/ at the repository root, at the versions constraints.txt
# pins (idempotent: a second run with unchanged pyproject.toml and constraints.txt
# installs nothing).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
STAMP=".venv/.installed-$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)"

if [[ -f "$STAMP" ]]; then
    exit 0
fi
if [[ ! -x .venv/bin/python ]]; then
    echo "[setup] creating .venv with $($PYTHON --version)"
    "$PYTHON" -m venv .venv
fi
echo "[setup] installing into .venv (first time: a few minutes)"
.venv/bin/python -m pip install --quiet --upgrade pip
# torch first, at its pin in constraints.txt, as the CPU build: left to the resolver
# (PyPI), torch 2.13.0 comes as a multi-GB CUDA build. PyTorch's CPU wheel index has the
# CPU build; where it cannot be reached (offline machines with their own wheel mirror, as
# the project's are), the plain pin installs what that mirror keeps. The probe gives up
# after 5 s.
TORCH="$(grep -E '^torch==' constraints.txt)"
TORCH_CPU_INDEX="https://download.pytorch.org/whl/cpu"
if .venv/bin/python - "$TORCH_CPU_INDEX/torch/" <<'PROBE'
import sys
import urllib.request

try:
    urllib.request.urlopen(sys.argv[1], timeout=5).close()
except Exception:  # unreachable: no network, no DNS, a proxy that refuses
    sys.exit(1)
PROBE
then
    .venv/bin/python -m pip install --quiet --index-url "$TORCH_CPU_INDEX" "$TORCH"
else
    .venv/bin/python -m pip install --quiet "$TORCH"
fi
.venv/bin/python -m pip install --quiet --constraint constraints.txt -e ".[dev]"
rm -f .venv/.installed-*
touch "$STAMP"
echo "[setup] done"
