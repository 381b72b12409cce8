#!/usr/bin/env bash
# Benchmark: 64 followers (a generated tree) paced at 1 kHz for 60 s, next to cyclictest for as
# long (Debian package rt-tests: installed if missing). Goal of issue 12: deadline misses <= 0.1 %,
# round p99 below the period; stretch: no more misses than cyclictest's wake-ups later than 1 ms.
# A thin wrapper around `ptswarm bench --only paced64 --paced-64-s 60`.
#
#   scripts/bench_paced_64.sh [out-dir] [extra ptswarm bench arguments, e.g. --no-dma-latency]
#
# Environment:
#   PTSWARM_BIN   the ptswarm binary (default: target/release/ptswarm, built if missing)
#   PACED_64_S    simulated seconds (default 60)
#
# Writes bench.json, bench.md, logs/ and runs/ into out-dir (default runs/bench-paced-64) and
# prints the tables and the targets.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-runs/bench-paced-64}
shift || true
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
"$here/scripts/ensure_cyclictest.sh"
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet --bin ptswarm)
fi
exec "$bin" bench --only paced64 --paced-64-s "${PACED_64_S:-60}" --out "$out" --topology "$here/topologies/paper.toml" "$@"
