#!/usr/bin/env bash
# Chaos soak: a paced swarm (1000 Hz) and a seeded schedule of faults on random followers and
# the leader, one at a time: SIGKILL + restart with `ptswarm follower ... --rejoin`,
# SIGSTOP ... SIGCONT of a follower, SIGSTOP ... SIGCONT of the leader.
#
#   scripts/chaos.sh <scenario> <minutes> <seed> [out-dir]
#
# Environment:
#   PTSWARM_BIN     the ptswarm binary (default: target/release/ptswarm, built if missing)
#   CHAOS_TARGETS   "all" (default) or "followers" (no leader faults)
#   CHAOS_RUN_ID    run id (default chaos-<seed>-<pid>)
#   CHAOS_TICK_TIMEOUT_MS  every role's --tick-timeout-ms (default 1000): the plant declares a
#                   silent follower hung after it, a follower drops a silent leader after half.
#                   The paced default (100 ms, 50 ms for the leader) is below the scheduling
#                   noise of a shared 2-vCPU host: a process descheduled that long is a real but
#                   uninjected hang, and the soak checks the injected faults' story. The
#                   injected stops last 1.5-1.9 s, longer than the timeout.
#
# Prints, and writes to <out-dir>/chaos.json: faults injected vs faults in summary.json
# (expected one for one: kill -> dead, restart -> rejoined, follower stop -> hung,
# follower cont -> rejoined, leader stop -> hung, leader cont -> resumed), ticks completed,
# NaN, minimum separation, open fds and RSS of the plant at start and end, and the iceoryx2
# files created on the host during the run that are left after it (any run's). Exits 1 when the
# plant failed, a fault is not told one for one, or a value is NaN.
set -Eeuo pipefail
# A step that fails says which, instead of a silent exit.
trap 'echo "chaos.sh: line $LINENO: \"$BASH_COMMAND\" failed (exit $?)" >&2' ERR
topo=${1:?usage: scripts/chaos.sh <scenario> <minutes> <seed> [out-dir]}
minutes=${2:?minutes}
seed=${3:?seed}
out=${4:-runs/chaos-$seed-$(date +%Y%m%d-%H%M%S)}
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet -p ptswarm-cli)
fi
targets=${CHAOS_TARGETS:-all}
tick_timeout=${CHAOS_TICK_TIMEOUT_MS:-1000}
run_id=${CHAOS_RUN_ID:-chaos-$seed-$$}
duration=$(python3 -c "print(float('$minutes') * 60)")
mkdir -p "$out"
marker="$out/.start"
: > "$marker"
mapfile -t followers < <("$bin" check "$topo" --list-followers)
RANDOM=$seed

declare -A pid
all_pids=()
cleanup() {
  for p in "${all_pids[@]}"; do kill -CONT "$p" 2>/dev/null || true; kill -TERM "$p" 2>/dev/null || true; done
  sleep 0.5
  for p in "${all_pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  for p in "${all_pids[@]}"; do wait "$p" 2>/dev/null || true; done
  # What the SIGKILLed processes left (dead iceoryx2 nodes, the run's wake-up table), as
  # `ptswarm launch` does at the end of a run.
  "$bin" clean >/dev/null 2>&1 || true
}
trap 'cleanup; exit 130' INT TERM

start_role() { # name args...
  local name=$1; shift
  "$bin" "$@" "$topo" --run-id "$run_id" --duration "$duration" \
    --tick-timeout-ms "$tick_timeout" >> "$out/$name.log" 2>&1 &
  pid[$name]=$!
  all_pids+=($!)
}

start_role leader leader
for f in "${followers[@]}"; do start_role "$f" follower --id "$f"; done
"$bin" plant "$topo" --run-id "$run_id" --duration "$duration" --rate 1000 --out "$out" \
  --tick-timeout-ms "$tick_timeout" > "$out/plant.log" 2>&1 &
plant=$!
all_pids+=($plant)

sample() { # fds rss_kb of the plant; "0 0" once it has gone (it may exit between two lines)
  local fds rss
  fds=$({ ls "/proc/$plant/fd" 2>/dev/null || true; } | wc -l)
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$plant/status" 2>/dev/null || true)
  echo "$fds ${rss:-0}"
}
sleep 3
read -r fds0 rss0 < <(sample)
fds1=$fds0; rss1=$rss0
: > "$out/injected"
t0=$(date +%s.%N)
elapsed() { python3 -c "import time; print(time.time() - $t0)"; }
alive() { kill -0 "$plant" 2>/dev/null; }
# Leave room at the end: no fault starts in the last 8 s of wall time.
budget=$(python3 -c "print($duration - 3 - 8)")
while alive && python3 -c "import sys; sys.exit(0 if $(elapsed) < $budget else 1)"; do
  sleep $((3 + RANDOM % 4))
  alive || break
  read -r a b < <(sample); [ "$a" -gt 0 ] && { fds1=$a; rss1=$b; }
  nf=${#followers[@]}
  f=${followers[$((RANDOM % nf))]}
  choices=3; [ "$targets" = followers ] && choices=2
  case $((RANDOM % choices)) in
    0) kill -KILL "${pid[$f]}"; wait "${pid[$f]}" 2>/dev/null || true
       echo "$f dead" >> "$out/injected"
       sleep 1.$((RANDOM % 10))
       start_role "$f" follower --id "$f" --rejoin
       echo "$f rejoined" >> "$out/injected" ;;
    1) kill -STOP "${pid[$f]}"; echo "$f hung" >> "$out/injected"
       sleep 1.$((5 + RANDOM % 5))
       kill -CONT "${pid[$f]}"; echo "$f rejoined" >> "$out/injected" ;;
    2) kill -STOP "${pid[leader]}"; echo "leader hung" >> "$out/injected"
       sleep 1.$((5 + RANDOM % 5))
       kill -CONT "${pid[leader]}"; echo "leader resumed" >> "$out/injected" ;;
  esac
done
while alive; do
  read -r a b < <(sample); [ "$a" -gt 0 ] && { fds1=$a; rss1=$b; }
  sleep 0.5
done
status=0
wait "$plant" || status=$?
for _ in $(seq 1 60); do
  any=0; for p in "${all_pids[@]}"; do kill -0 "$p" 2>/dev/null && any=1; done
  [ "$any" = 0 ] && break; sleep 0.05
done
cleanup
trap - INT TERM
left=$({ find /dev/shm /tmp/iceoryx2 -newer "$marker" \( -name "*${run_id}*" -o -name 'iox2_*' \) 2>/dev/null || true; } | wc -l)
python3 - "$out" "$status" "$fds0" "$rss0" "$fds1" "$rss1" "$left" <<'EOF'
import collections, json, sys
out, status, fds0, rss0, fds1, rss1, left = sys.argv[1:]
inj = collections.Counter(tuple(l.split()) for l in open(f"{out}/injected") if l.strip())
s = json.load(open(f"{out}/summary.json"))
kinds = {"dead", "hung", "rejoined", "resumed"}
got = collections.Counter((f["target"], f["kind"]) for f in s.get("faults", []) if f["kind"] in kinds)
keys = sorted(set(inj) | set(got))
mism = {f"{k[0]} {k[1]}": [inj[k], got[k]] for k in keys if inj[k] != got[k]}
r = {
    "plant_exit": int(status), "faults_injected": sum(inj.values()),
    "faults_in_summary": sum(got.values()), "mismatched": mism,
    "ticks": s["ticks"], "completed": s.get("completed"), "nan": s["nan"],
    "min_separation_m": s["min_separation_m"], "min_separation_at": s["min_separation_at"],
    "separation_violated_after_fault": s.get("separation_violated_after_fault"),
    "plant_fds": [int(fds0), int(fds1)], "plant_rss_kb": [int(rss0), int(rss1)],
    "iceoryx2_left": int(left),
}
json.dump(r, open(f"{out}/chaos.json", "w"), indent=1)
print(json.dumps(r, indent=1))
# iceoryx2_left counts every iceoryx2 file of the host created during the soak (another run's
# too), so it is reported, not judged; tests/chaos.rs checks this run's resources exactly.
ok = r["plant_exit"] == 0 and not mism and not r["nan"] and r["faults_injected"] > 0
sys.exit(0 if ok else 1)
EOF
