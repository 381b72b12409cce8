#!/usr/bin/env bash
# Benchmark part: (a) raw two-process ping-pong (iceoryx2 and UDS, every wait strategy) and (b) the
# lock-step round of the paper scenario over both transports.
# A thin wrapper around `ptswarm bench --only latency`.
#
#   scripts/bench_latency.sh [out-dir] [extra ptswarm bench arguments, e.g. --quick]
#
# Environment:
#   PTSWARM_BIN   the ptswarm binary (default: target/release/ptswarm, built if missing)
#
# Writes bench.json, bench.md, PNG plots, logs/ and runs/ into out-dir (default
# runs/bench-latency) and prints the tables and the targets.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-runs/bench-latency}
shift || true
bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
if [ ! -x "$bin" ]; then
  (cd "$here" && cargo build --release --quiet --bin ptswarm)
fi
exec "$bin" bench --only latency --out "$out" --topology "$here/topologies/paper.toml" "$@"
