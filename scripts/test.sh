#!/usr/bin/env bash
# Run the whole test suite, slow tests included (sets up .venv/ first when needed).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m "not slow"` for the fast set.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# -n logical: a worker per CPU (pytest-xdist; "auto" counts physical cores, one on a
# two-thread VM). --dist loadfile: a test file runs whole on one worker, so its module
# fixtures (a fit, a collected dataset) are made once. -n 0 runs the suite in this one
# process, as plain pytest does.
# Why: on these 2-core machines the last landing CI before the workers took 1,683 s
# and the first with them 898 s (both 2026-12-24). Two runs on shared machines, not one:
# a rough figure, not a ratio measured side by side.
# --durations: the slowest tests at the end, to keep a CI run within its minutes.
exec .venv/bin/python -m pytest -m "slow or not slow" -n logical --dist loadfile --durations=20 "$@"
