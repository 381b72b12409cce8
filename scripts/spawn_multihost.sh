#!/usr/bin/env bash
# Run a multi-host scenario on one Linux machine (root): one test host per [[host]] table
# (scripts/lib/testhosts.sh: network namespace, private /dev/shm and /tmp/iceoryx2, addresses
# 10.77.0.1, .2, ... in file order, so the scenario's listen addresses must be those), one
# `ptswarm launch --host NAME` per host with a shared run id. Results land in
# <out-dir>/<host>/ (summary.json on the plant's host). Everything is removed on exit and on
# Ctrl-C.
#
#   scripts/spawn_multihost.sh <scenario> <out-dir>
#
# Environment:
#   PTSWARM_BIN     the ptswarm binary (default: target/release/ptswarm, built if missing)
#   PTSWARM_RUN_ID  run id (default: mh-<pid>)
#   PTSWARM_ARGS    extra arguments for every launcher, e.g. "--duration 10 --no-report"
set -euo pipefail
topo=${1:?usage: scripts/spawn_multihost.sh <scenario> <out-dir>}
out=${2:?usage: scripts/spawn_multihost.sh <scenario> <out-dir>}
here=$(cd "$(dirname "$0")/.." && pwd)
# The launchers run inside the test hosts' namespaces: give them absolute paths.
[ -f "$topo" ] || { echo "spawn_multihost: $topo: no such scenario file" >&2; exit 2; }
topo=$(realpath "$topo")
mkdir -p "$out" && out=$(realpath "$out")
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet)
fi
run_id=${PTSWARM_RUN_ID:-mh-$$}
read -r -a extra <<< "${PTSWARM_ARGS:-}"
"$bin" check "$topo" > /dev/null   # exits 2 with file:line: field: message on a bad file
# Host names in file order: the `name` of each [[host]] table.
mapfile -t hosts < <(awk '/^\[\[host\]\]/{h=1; next} /^\[/{h=0} h && /^name *=/{gsub(/.*= *"|".*/, ""); print}' "$topo")
[ ${#hosts[@]} -ge 2 ] || { echo "spawn_multihost: $topo has fewer than two [[host]] tables" >&2; exit 2; }
plant=$(awk '/^\[placement\]/{p=1; next} /^\[/{p=0} p && /^plant *=/{gsub(/.*= *"|".*/, ""); print}' "$topo")
plant=${plant:-${hosts[0]}}
name=mh$(( $$ % 100000 ))
testhosts=$here/scripts/lib/testhosts.sh
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 0.5
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  "$testhosts" down "$name"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
"$testhosts" up "$name" "${hosts[@]}"
mkdir -p "$out"
# Every other host first, the plant's host last (any order works: Zenoh retries).
order=()
for h in "${hosts[@]}"; do [ "$h" = "$plant" ] || order+=("$h"); done
order+=("$plant")
for h in "${order[@]}"; do
  mkdir -p "$out/$h"
  "$testhosts" exec "$name" "$h" "$bin" launch "$topo" --host "$h" --run-id "$run_id" \
    --out "$out/$h" "${extra[@]}" > "$out/$h/launch.log" 2>&1 &
  pids+=($!)
  echo "host $h: launcher pid $!, log $out/$h/launch.log"
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=$?; done
echo "run $run_id done (exit $status); summary: $out/$plant/summary.json"
exit $status
