#!/usr/bin/env bash
# Regenerates README.md's performance section from one full `ptswarm bench` run: its bench.md,
# headings moved two levels down, replaces what lies between the README's two markers
# `<!-- bench.md: begin ... -->` and `<!-- bench.md: end -->`.
#
#   scripts/bench_readme.sh [out-dir] [extra ptswarm bench arguments]
#   scripts/bench_readme.sh --from <bench-dir>     (splice an existing run's bench.md, no bench;
#                                                   its commit is read from <bench-dir>/commit)
#
# Environment:
#   PTSWARM_BIN            the ptswarm binary (default: target/release/ptswarm, built if missing)
#   PTSWARM_BENCH_REPEAT   runs of each lock-step and paced configuration, in rounds; each row
#                          is the run of median figure (`ptswarm bench --repeat`; default 3)
#
# The full bench takes about 7 minutes on 2 vCPUs with one run per configuration, about 15 with
# three, and needs root for the multi-host rows (skipped otherwise, and the README then says
# so) and for installing cyclictest when it is missing. Nothing else should run meanwhile.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
readme=$here/README.md
begin='<!-- bench.md: begin'
end='<!-- bench.md: end -->'

if [ "${1:-}" = "--from" ]; then
  [ $# -eq 2 ] || { echo "usage: $0 --from <bench-dir>" >&2; exit 2; }
  out=$2
else
  out=${1:-runs/bench-readme}
  shift || true
  bin=${PTSWARM_BIN:-$here/target/release/ptswarm}
  if [ ! -x "$bin" ]; then
    (cd "$here" && cargo build --release --quiet --bin ptswarm)
  fi
  # The paced rows compare with cyclictest (Debian package rt-tests): installed if missing.
  "$here/scripts/ensure_cyclictest.sh"
  rev=$(git -C "$here" describe --always --dirty 2>/dev/null || echo unknown)
  "$bin" bench --repeat "${PTSWARM_BENCH_REPEAT:-3}" --out "$out" \
    --topology "$here/topologies/paper.toml" "$@"
  echo "$rev" >"$out/commit"
fi

md=$out/bench.md
[ -f "$md" ] || { echo "$0: $md: no such file (did the bench finish?)" >&2; exit 2; }
grep -q "^$begin" "$readme" && grep -qx "$end" "$readme" || {
  echo "$0: $readme: the markers '$begin ...' and '$end' are missing" >&2
  exit 2
}

# The commit the bench ran (recorded by this script when it ran it).
if [ -f "$out/commit" ]; then
  rev="commit $(cat "$out/commit")"
else
  rev="commit not recorded"
fi
when=$(date -u -r "$md" '+%Y-%m-%d %H:%M UTC')
new=$(mktemp "$readme.XXXXXX")
trap 'rm -f "$new"' EXIT
{
  # Everything up to and including the begin marker.
  sed -n "1,/^$begin/p" "$readme"
  echo
  echo "Written by \`scripts/bench_readme.sh\` from a run that ended $when, $rev."
  echo
  # bench.md, its headings two levels down (its title becomes a level-3 heading).
  sed -e 's/^#/###/' "$md"
  echo
  # The end marker and everything after it.
  sed -n "\|^$end\$|,\$p" "$readme"
} >"$new"
mv "$new" "$readme"
trap - EXIT
echo "README.md: performance section rewritten from $md"
