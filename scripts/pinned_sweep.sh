#!/usr/bin/env bash
# Starts a study's sweep from a checkout pinned at the study's commit, and the watcher that
# commits its results, both in the background. On a fresh machine, after
# `bash scripts/setup.sh`, it is one command for the steps of docs/sweeps.md ("Or the study
# runs from a checkout of its own"), so a session loses no minute of a run that needs them:
#   bash scripts/pinned_sweep.sh latent de6e3c5
# The pinned checkout is ../<study>_code beside this one (PINNED_DIR names another). It is
# made where it is missing and refused where it stands at another commit. Its
# results/<study>, runs and .venv become links to this checkout's, so the sweep writes its
# runs and results where the watcher commits them. A third argument names the sweep config
# where it is not the pinned checkout's configs/sweeps/<study>.yaml (a budget changed on
# main after the pin: docs/sweeps.md). The script then waits WAIT_S seconds (default 90): a
# sweep that has exited by then (a refusal: another CPU kind, another fingerprint) is
# reported with this start's last lines of its log, and no watcher is started.
# Logs: runs/logs/<study>_sweep.log and runs/logs/<study>_watch.log, appended to.
set -u
usage="usage: scripts/pinned_sweep.sh STUDY COMMIT [SWEEP_CONFIG]"
study=${1:?$usage}
commit=${2:?$usage}
fail() { echo "error: $*" >&2; exit 2; }
config=configs/sweeps/${study}.yaml
if [ -n "${3:-}" ]; then  # absolute: the sweep reads it from the pinned checkout
  config=$(realpath -- "$3") && [ -f "$config" ] || fail "no sweep config $3"
fi
cd "$(dirname "$0")/.."
main=$PWD

[ -d "results/$study" ] || fail "no results/$study here; name a study of results/"
[ -x .venv/bin/python ] || fail "no .venv/bin/python here: run bash scripts/setup.sh first"
full=$(git rev-parse --verify -q "${commit}^{commit}") \
  || fail "no commit $commit in this checkout (the study's README names its commit)"
pinned=${PINNED_DIR:-$(dirname "$main")/${study}_code}

git worktree prune  # a checkout lost with an earlier machine would block the next add
if [ -e "$pinned" ]; then
  head=$(git -C "$pinned" rev-parse HEAD 2> /dev/null) \
    || fail "$pinned is not a git checkout: move it away, or name another with PINNED_DIR"
  [ "$head" = "$full" ] \
    || fail "$pinned stands at ${head:0:7}, not at the study's ${full:0:7}: every run of a" \
      "study trains at one commit; move it away, or name another with PINNED_DIR"
else
  git worktree add -q --detach "$pinned" "$full" || fail "git worktree add $pinned failed"
fi

link() {  # link NAME TARGET: the pinned checkout's NAME becomes a link to TARGET
  local name=$1 target=$2 path=$pinned/$1
  if [ -L "$path" ]; then
    [ "$(readlink "$path")" = "$target" ] \
      || fail "$path links to $(readlink "$path"), not $target: remove the link"
    return 0
  fi
  if [ -e "$path" ]; then
    # Only the copy the commit checked out is replaced: anything a run wrote there stays.
    git -C "$pinned" ls-files --error-unmatch -- "$name" > /dev/null 2>&1 \
      && [ -z "$(git -C "$pinned" status --porcelain -- "$name")" ] \
      || fail "$path holds files of its own: move them into $target, then run this again"
    rm -rf "$path"
  fi
  mkdir -p "$(dirname "$path")"
  ln -s "$target" "$path"
}
mkdir -p runs/logs
link "results/$study" "$main/results/$study"
link runs "$main/runs"
link .venv "$main/.venv"

sweep_log=runs/logs/${study}_sweep.log
watch_log=runs/logs/${study}_watch.log
if pgrep -f -- "src\.cli sweep --config ${config}\$" > /dev/null; then
  fail "a sweep of $config is already running (pgrep -af 'src.cli sweep'): stop it first"
fi
# The log is appended to across sessions: a refusal reports this start's lines only.
start_line=$(($([ -f "$sweep_log" ] && wc -l < "$sweep_log" || echo 0) + 1))
echo "$(date -u +%FT%TZ) pinned_sweep: $study at ${full:0:7} from $pinned" >> "$sweep_log"
# PYTHONPATH puts the pinned src/ first for the driver and Ray's trial workers (the
# editable install maps src to this checkout otherwise). nohup keeps it running after
# this shell ends.
(
  cd "$pinned" || exit 2
  MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=$pinned exec nohup .venv/bin/python -m \
    src.cli sweep --config "$config" < /dev/null >> "$main/$sweep_log" 2>&1
) &
sweep_pid=$!

for ((waited = 0; waited < ${WAIT_S:-90}; waited++)); do
  if ! kill -0 "$sweep_pid" 2> /dev/null; then
    wait "$sweep_pid"
    code=$?
    echo "error: the sweep exited with status $code within ${waited} s; its output" \
      "(the end of this start's lines in $sweep_log):" >&2
    tail -n +"$start_line" "$sweep_log" | tail -n 15 >&2
    exit 1
  fi
  sleep 1
done
if pgrep -f -- "commit_study_results\.sh $study( |\$)" > /dev/null; then
  echo "note: a watcher of $study is already running; none started"
else
  watcher=(bash scripts/commit_study_results.sh "$study")
  [ -n "${3:-}" ] && watcher+=("$config")
  nohup "${watcher[@]}" < /dev/null >> "$watch_log" 2>&1 &
fi
echo "sweep running (pid $sweep_pid) at ${full:0:7} from $pinned: $sweep_log; watcher: $watch_log"
