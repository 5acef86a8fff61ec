#!/usr/bin/env bash
# Runs a command beside a study's training without slowing it:
#   bash scripts/low_priority.sh CI=true bash .ci/run      (or any command and its args)
# `nice -n 19` alone does not do it where the kernel groups processes by session
# (autogroup, /proc/sys/kernel/sched_autogroup_enabled = 1): the CPU is shared between
# sessions first, so a job started from another shell took half the cores whatever its
# nice (sac_state at 18 env steps/s beside a CI run, 37 without). In a session of its own
# whose group is at nice 19, it gets what the training leaves: a CI run's tests cost
# sac_state about 8 % (docs/sweeps.md, measured).
set -u
[ $# -gt 0 ] || { echo "usage: scripts/low_priority.sh [VAR=value ...] COMMAND [ARGS ...]" >&2; exit 2; }
exec setsid bash -c '
  # Where the kernel has no autogroups, the file is missing: nice alone is all there is.
  [ -w /proc/self/autogroup ] && echo 19 > /proc/self/autogroup
  exec nice -n 19 env "$@"
' low_priority "$@"
