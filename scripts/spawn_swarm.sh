#!/usr/bin/env bash
# Spawn a swarm by hand, without the launcher: the plant, the leader and one process per
# follower, each a separate background OS process over iceoryx2 shared memory.
#
#   scripts/spawn_swarm.sh <topology> [out-dir]
#
# Environment:
#   PTSWARM_BIN      the ptswarm binary (default: target/release/ptswarm, built if missing)
#   PTSWARM_RUN_ID   run id (default: spawn-<pid>-<time>)
#   PTSWARM_ARGS     extra arguments for every role, e.g. "--rate 1000 --duration 10": a paced
#                    run whose roles all know the rate gets what `ptswarm launch` gives it (a
#                    wait by the period, SCHED_FIFO 20 where permitted; each role's log says)
#   PTSWARM_PLANT_ARGS  extra arguments for the plant only, e.g. "--no-mcap"
#
# Writes <out-dir>/pids (role pid per line) so scripts/fault_kill_neighbour.sh can find the
# processes; waits for the plant; stops whatever is left by PID; prints where the results are.
# The leader and followers write their dropped-sample counts to <out-dir>/drops-<name>.json.
set -euo pipefail
topo=${1:?usage: scripts/spawn_swarm.sh <topology> [out-dir]}
out=${2:-runs/spawn-$(date +%Y%m%d-%H%M%S)}
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet)
fi
run_id=${PTSWARM_RUN_ID:-spawn-$$-$(date +%s)}
read -r -a extra <<< "${PTSWARM_ARGS:-}"
read -r -a plant_extra <<< "${PTSWARM_PLANT_ARGS:-}"
"$bin" check "$topo" > /dev/null   # exits 2 with file:line: field: message on a bad file
mapfile -t followers < <("$bin" check "$topo" --list-followers)
mkdir -p "$out"
: > "$out/pids"
pids=()
cleanup() {
  for pid in "${pids[@]}"; do
    kill -CONT "$pid" 2>/dev/null || true
    kill -TERM "$pid" 2>/dev/null || true
  done
  sleep 0.5
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
}
trap 'cleanup; exit 130' INT TERM

"$bin" leader "$topo" --run-id "$run_id" --drops-dir "$out" "${extra[@]}" > "$out/leader.log" 2>&1 &
pids+=($!); echo "leader $!" >> "$out/pids"
for f in "${followers[@]}"; do
  "$bin" follower "$topo" --run-id "$run_id" --id "$f" --drops-dir "$out" "${extra[@]}" > "$out/$f.log" 2>&1 &
  pids+=($!); echo "$f $!" >> "$out/pids"
done
"$bin" plant "$topo" --run-id "$run_id" --out "$out" "${extra[@]}" "${plant_extra[@]}" > "$out/plant.log" 2>&1 &
plant=$!
pids+=($plant); echo "plant $plant" >> "$out/pids"
echo "spawn_swarm: run id $run_id, plant pid $plant, ${#followers[@]} followers; pids in $out/pids"
status=0
wait "$plant" || status=$?
# Followers and leader exit on the plant's END message; give them a moment, then stop them.
for _ in $(seq 1 50); do
  alive=0
  for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
  [ "$alive" = 0 ] && break
  sleep 0.05
done
cleanup
trap - INT TERM
cat "$out/plant.log"
echo "spawn_swarm: plant exited with $status; results in $out (summary.json, trace.bin, trace.csv, latency.json)"
exit "$status"
