#!/usr/bin/env bash
# Run the whole test suite, slow tests included (sets up .venv/ first when needed).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m "not slow"` for the fast set.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# --durations: the slowest tests at the end, to keep a CI run within its minutes.
exec .venv/bin/python -m pytest -m "slow or not slow" --durations=20 "$@"
