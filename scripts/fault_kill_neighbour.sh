#!/usr/bin/env bash
# Kill (or hang) one follower of a running swarm from outside, with kill(1).
#
#   scripts/fault_kill_neighbour.sh <out-dir> <follower> [KILL|STOP|TERM] [delay-s]
#
# <out-dir> is the directory of a swarm started by scripts/spawn_swarm.sh (it holds the `pids`
# file). After [delay-s] (default 0) seconds, sends the signal (default KILL) to that follower's
# PID only. The plant detects the loss (node dead for KILL, tick timeout for STOP), applies the
# failsafe and records the fault in <out-dir>/summary.json when the run ends.
set -euo pipefail
dir=${1:?usage: scripts/fault_kill_neighbour.sh <out-dir> <follower> [KILL|STOP|TERM] [delay-s]}
who=${2:?usage: scripts/fault_kill_neighbour.sh <out-dir> <follower> [KILL|STOP|TERM] [delay-s]}
sig=${3:-KILL}
delay=${4:-0}
for _ in $(seq 1 100); do [ -f "$dir/pids" ] && grep -q "^$who " "$dir/pids" && break; sleep 0.1; done
pid=$(awk -v w="$who" '$1 == w { print $2 }' "$dir/pids")
if [ -z "$pid" ]; then
  echo "fault_kill_neighbour: no process named $who in $dir/pids" >&2
  exit 2
fi
sleep "$delay"
kill -s "$sig" "$pid"
echo "fault_kill_neighbour: sent SIG$sig to $who (pid $pid) at $(date +%T.%N)"
