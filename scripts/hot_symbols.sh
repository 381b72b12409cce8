#!/usr/bin/env bash
# Regenerates build/hot-symbols.txt: the functions of the ptswarm binary that a running swarm
# executes every tick, hottest first. build.rs hands the file to the linker
# (`--symbol-ordering-file`), which places these functions next to each other at the start of
# the code; each process then touches a third fewer code pages per tick, which is what a
# process switch costs on a large swarm (docs/performance-log.md, "Hot code in one place").
#
#   sudo scripts/hot_symbols.sh            # about 2 minutes; needs root (perf -a) and perf
#
# Run it after a change of the hot path, of a dependency (iceoryx2) or of the toolchain:
# symbol names carry a hash of the crate's build, so a stale file orders fewer of them (the
# linker skips the names it does not find; `ptswarm bench` prints how many it found).
# What it does: builds the release binary, profiles four runs (the tree of 64 paced and in
# lock-step, the paper scenario paced and in lock-step) with `perf record -a -F 4999` for 6 s
# each, and writes every function of the ptswarm binary that has a sample, ordered by its share
# of the samples summed over the four runs, then the functions of the previous file that the
# binary still has (what this profile missed).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
[ "$(id -u)" -eq 0 ] || { echo "hot_symbols: needs root (perf record -a)" >&2; exit 2; }
if ! command -v perf >/dev/null; then
  echo "hot_symbols: installing perf (Debian: linux-perf)" >&2
  apt-get install -y -q linux-perf >/dev/null || { echo "hot_symbols: no perf" >&2; exit 2; }
fi
cargo build --release -q
bin="$here/target/release/ptswarm"
tmp=$(mktemp -d /tmp/ptswarm-hot.XXXXXX)
launcher=""
cleanup() {
  [ -n "$launcher" ] && kill -INT "$launcher" 2>/dev/null && wait "$launcher" 2>/dev/null
  rm -rf "$tmp"
}
trap cleanup EXIT INT TERM
i=0
for run in "tree-64.toml --rate 1000 --duration 14" "tree-64.toml --duration 60" \
           "paper.toml --rate 1000 --duration 12" "paper.toml --duration 600"; do
  i=$((i + 1))
  echo "hot_symbols: profiling topologies/$run" >&2
  # shellcheck disable=SC2086 # the run's words are its arguments
  "$bin" launch topologies/$run --no-mcap --no-report --out "$tmp/run$i" >"$tmp/run$i.log" 2>&1 &
  launcher=$!
  sleep 4
  perf record -q -F 4999 -a -o "$tmp/$i.data" -- sleep 6 >/dev/null 2>&1
  kill -INT "$launcher" 2>/dev/null || true
  wait "$launcher" 2>/dev/null || true
  launcher=""
  perf report -i "$tmp/$i.data" --no-demangle --dsos ptswarm --sort sym --stdio -q 2>/dev/null |
    awk '$2 == "[.]" { sub("%", "", $1); print $3, $1 }' >"$tmp/$i.txt"
done
cat "$tmp"/[0-9].txt |
  awk '{ share[$1] += $2 } END { for (s in share) printf "%.4f %s\n", share[s], s }' |
  sort -k1,1gr -k2 | awk '{ print $2 }' >"$tmp/hot-symbols.txt"
n=$(wc -l <"$tmp/hot-symbols.txt")
[ "$n" -ge 50 ] || { echo "hot_symbols: only $n symbols sampled; file left as it was" >&2; exit 1; }
# A 6 s profile misses some of what runs rarely (a run samples 190-420 functions): keep, after
# the new ones, the functions of the previous file that the binary still has.
if [ -f build/hot-symbols.txt ] && command -v nm >/dev/null; then
  nm --defined-only "$bin" | awk 'NF >= 3 { print $NF }' | sort -u >"$tmp/defined.txt"
  awk 'NR == FNR { seen[$0] = 1; next } FILENAME == ARGV[2] { have[$0] = 1; next }
       have[$0] && !seen[$0] { print; seen[$0] = 1 }' \
    "$tmp/hot-symbols.txt" "$tmp/defined.txt" build/hot-symbols.txt >"$tmp/kept.txt"
  cat "$tmp/kept.txt" >>"$tmp/hot-symbols.txt"
fi
n=$(wc -l <"$tmp/hot-symbols.txt")
mkdir -p build
mv "$tmp/hot-symbols.txt" build/hot-symbols.txt
echo "hot_symbols: wrote build/hot-symbols.txt ($n functions); rebuild to link with it" >&2
