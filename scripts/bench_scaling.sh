#!/usr/bin/env bash
# Benchmark part: (c) scaling of the lock-step round with N = 4, 8, 16, 32, 64 followers (generated trees).
# A thin wrapper around `ptswarm bench --only scaling`.
#
#   scripts/bench_scaling.sh [out-dir] [extra ptswarm bench arguments, e.g. --quick]
#
# Environment:
#   PTSWARM_BIN   the ptswarm binary (default: target/release/ptswarm, built if missing)
#
# Writes bench.json, bench.md, PNG plots, logs/ and runs/ into out-dir (default
# runs/bench-scaling) and prints the tables and the targets.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-runs/bench-scaling}
shift || true
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet --bin ptswarm)
fi
exec "$bin" bench --only scaling --out "$out" --topology "$here/topologies/paper.toml" "$@"
