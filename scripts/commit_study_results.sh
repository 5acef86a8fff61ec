#!/usr/bin/env bash
# Commits results/<study> each time a running sweep rewrites it (a run finished), so a
# session that stops mid-study loses no finished run's small results:
#   nohup bash scripts/commit_study_results.sh shaping > runs/logs/commit_watch.log 2>&1 &
# It commits only what the sweep writes there, every 2 minutes at most: the folder's
# hand-written README.md and PLAN.md are left for their author to commit under a message
# of their own (a PLAN.md addition is a decision, not a finished run).
set -u
study=${1:?usage: scripts/commit_study_results.sh STUDY (a folder of results/)}
cd "$(dirname "$0")/.."
folder="results/${study}"
[ -d "$folder" ] || { echo "error: no $folder; name a study of configs/sweeps/" >&2; exit 2; }
written=("$folder" ":(exclude)$folder/README.md" ":(exclude)$folder/PLAN.md")
while true; do
  sleep 120
  if [ -n "$(git status --porcelain -- "${written[@]}")" ]; then
    sleep 15  # the sweep writes several files: let it finish
    runs=$(ls "$folder"/runs/*/seed*.csv 2>/dev/null | sed "s|$folder/runs/||; s|\.csv||" | tr '\n' ' ')
    for try in 1 2 3; do
      git add -- "${written[@]}" && git commit -q -m "$folder: finished runs so far: ${runs}" -- "${written[@]}" && break
      sleep 5
    done
  fi
done
