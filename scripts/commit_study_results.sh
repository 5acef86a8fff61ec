#!/usr/bin/env bash
# Commits results/<study> while a sweep runs, so a session or a machine that stops
# mid-study loses neither a finished run's small results nor a running one's evaluations:
#   nohup bash scripts/commit_study_results.sh shaping > runs/logs/commit_watch.log 2>&1 &
# Every 2 minutes it first keeps each started run's evaluation rows and fingerprint in
# results/<study>/attempts/ (`sweep --snapshot`: a run directory lost with its machine
# leaves its rows there) and each finished PPO run's update statistics in
# results/<study>/ppo_updates.json (scripts/analysis/ppo_update_stats.py, which keeps the
# rows of runs whose directory is gone: the event files stay out of git), then commits
# what the sweep, the snapshot and the statistics wrote there, and
# nothing else: the folder's hand-written README.md and PLAN.md are left for their author
# to commit under a message of their own (a PLAN.md addition is a decision, not a run).
#
# The second argument is the study's sweep config, where it is not
# configs/sweeps/<study>.yaml (a study run from a pinned checkout). The environment:
# PYTHON (default .venv/bin/python), WATCH_INTERVAL_S (120), WATCH_SETTLE_S (15: the wait
# before committing, for the sweep to finish writing), WATCH_ONCE=1 (one pass, no wait).
set -u
study=${1:?usage: scripts/commit_study_results.sh STUDY [SWEEP_CONFIG] (a folder of results/)}
config=${2:-configs/sweeps/${study}.yaml}
cd "$(dirname "$0")/.."
folder="results/${study}"
[ -d "$folder" ] || { echo "error: no $folder; name a study of configs/sweeps/" >&2; exit 2; }
[ -f "$config" ] || { echo "error: no sweep config $config; give its path second" >&2; exit 2; }
python=${PYTHON:-.venv/bin/python}
[ -x "$python" ] || command -v "$python" > /dev/null || python=python
written=("$folder" ":(exclude)$folder/README.md" ":(exclude)$folder/PLAN.md")

update_statistics() {
  # Only when a run has finished since the last pass (its per-run CSV is new), and only
  # where the script is (a checkout of this project).
  local script=scripts/analysis/ppo_update_stats.py
  [ -f "$script" ] || return 0
  [ -n "$(git status --porcelain -- "$folder/runs")" ] || return 0
  local settings
  settings=$("$python" -c 'import sys, yaml; c = yaml.safe_load(open(sys.argv[1]))
print(c.get("output_root", "runs"), c["total_timesteps"])' "$config") || return 0
  read -r root budget <<< "$settings"
  [ -d "$root" ] || return 0
  nice -n 19 "$python" "$script" "$root" --since 0 --min_step "$budget" \
    --keep_from "$folder/ppo_updates.json" --out "$folder/ppo_updates.json" > /dev/null 2>&1 \
    || echo "note: $(date -u +%FT%TZ) no PPO statistics written (no finished PPO run yet?)" >&2
}

pass() {
  # At the lowest priority: the training beside it comes first.
  if ! nice -n 19 "$python" -m src.cli sweep --config "$config" --snapshot > /dev/null; then
    echo "warning: $(date -u +%FT%TZ) the snapshot of $folder's attempts failed" >&2
  fi
  update_statistics
  if [ -n "$(git status --porcelain -- "${written[@]}")" ]; then
    sleep "${WATCH_SETTLE_S:-15}"  # the sweep writes several files: let it finish
    runs=$(ls "$folder"/runs/*/seed*.csv 2>/dev/null | sed "s|$folder/runs/||; s|\.csv||" | tr '\n' ' ')
    attempts=$(ls "$folder"/attempts/*/seed*/attempt*.csv 2>/dev/null | wc -l)
    message="$folder: finished runs so far: ${runs}(attempts kept: ${attempts})"
    for try in 1 2 3; do
      git add -- "${written[@]}" && git commit -q -m "$message" -- "${written[@]}" && break
      sleep 5
    done
  fi
}

if [ -n "${WATCH_ONCE:-}" ]; then
  pass
  exit 0
fi
while true; do
  sleep "${WATCH_INTERVAL_S:-120}"
  pass
done
