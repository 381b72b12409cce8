#!/usr/bin/env bash
# Benchmark part: (d) paced 1 kHz runs: tick-start jitter, round, deadline misses and CPU per tick of
# the paper scenario with the defaults of a paced run, then back to back every lever (each other wait
# strategy, /dev/cpu_dma_latency not held), a tree of 64 followers paced for 10 s (jitter.paced_64),
# next to cyclictest at the same 1 ms interval (Debian package rt-tests: installed if missing).
# A thin wrapper around `ptswarm bench --only jitter`.
#
#   scripts/bench_jitter.sh [out-dir] [extra ptswarm bench arguments, e.g. --quick]
#
# Environment:
#   PTSWARM_BIN   the ptswarm binary (default: target/release/ptswarm, built if missing)
#
# Writes bench.json, bench.md, PNG plots, logs/ and runs/ into out-dir (default
# runs/bench-jitter) and prints the tables and the targets.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-runs/bench-jitter}
shift || true
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
"$here/scripts/ensure_cyclictest.sh"
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet --bin ptswarm)
fi
exec "$bin" bench --only jitter --out "$out" --topology "$here/topologies/paper.toml" "$@"
