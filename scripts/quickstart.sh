#!/usr/bin/env bash
# Set up .venv/ (when needed), then run the project's main job end to end on the
# shipped defaults. Outputs land in outputs/quickstart/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m src.cli quickstart "$@"
