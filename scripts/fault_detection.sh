#!/usr/bin/env bash
# Detection time of killed (SIGKILL) and hung (SIGSTOP) followers over repeated runs at random
# ticks: min / median / max of `detected_after_ms`, ticks lost, and the survivors' formation
# error 10 s after the fault.
#
#   scripts/fault_detection.sh [runs-per-kind=10] [out-dir=runs/fault-detection]
set -euo pipefail
n=${1:-10}
out=${2:-runs/fault-detection}
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
[ -x "$bin" ] || (cd "$here" && cargo build --release --quiet)
mkdir -p "$out"
for kind in kill stop; do
  for i in $(seq 1 "$n"); do
    tick=$(( 1000 + RANDOM % 4000 ))          # fault between 1 s and 5 s
    dur=$(( tick / 1000 + 11 ))               # run 10 s past the fault
    dir="$out/$kind-$i"
    "$bin" launch "$here/topologies/paper.toml" --out "$dir" --duration "$dur" --no-report \
      --fault "$kind:F3@$tick" > "$dir.log" 2>&1 || true
  done
done
python3 - "$out" "$n" <<'PY'
import json, statistics, sys, os
out, n = sys.argv[1], int(sys.argv[2])
for kind, label in (("kill", "dead"), ("stop", "hung")):
    det, lost, err = [], [], []
    for i in range(1, n + 1):
        p = os.path.join(out, f"{kind}-{i}", "summary.json")
        if not os.path.exists(p):
            continue
        s = json.load(open(p))
        f = [x for x in s.get("faults", []) if x["target"] == "F3" and x["kind"] == label]
        if not f:
            continue
        det.append(f[0]["detected_after_ms"])
        lost.append(s["ticks"] - s["followers"]["F3"]["samples"])
        err.append(max(s["followers"][k]["final_position_error_m"] or 0 for k in ("F1", "F2", "F4")))
    if det:
        print(f"{kind:4s}: {len(det)} runs, detection ms min {min(det):.1f} median {statistics.median(det):.1f} "
              f"max {max(det):.1f}; F3 ticks lost median {statistics.median(lost):.0f}; "
              f"survivors' worst error 10 s after: median {statistics.median(err):.3f} m, max {max(err):.3f} m")
    else:
        print(f"{kind}: no detections recorded")
PY
