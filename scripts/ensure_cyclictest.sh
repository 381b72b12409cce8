#!/usr/bin/env bash
# Makes sure cyclictest (Debian package rt-tests) is installed: the jitter benchmarks compare the
# paced swarm's tick-start lateness with it. Installs it with apt-get when missing (as root, or
# through sudo when that needs no password); otherwise says loudly that the comparison will be
# skipped. Never fails: `ptswarm bench` reports "cyclictest not installed" itself.
#
#   scripts/ensure_cyclictest.sh
if command -v cyclictest >/dev/null 2>&1; then
  exit 0
fi
echo "cyclictest not found: installing the Debian package rt-tests" >&2
if [ "$(id -u)" -eq 0 ]; then
  apt_get=(apt-get)
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  apt_get=(sudo -n apt-get)
else
  apt_get=()
fi
if [ ${#apt_get[@]} -gt 0 ] && command -v apt-get >/dev/null 2>&1; then
  "${apt_get[@]}" install -y rt-tests >&2 || { "${apt_get[@]}" update >&2 && "${apt_get[@]}" install -y rt-tests >&2; } || true
fi
if ! command -v cyclictest >/dev/null 2>&1; then
  echo "WARNING: cyclictest is NOT available (install rt-tests: apt-get install rt-tests);" >&2
  echo "WARNING: the bench runs without it and skips the lateness-vs-cyclictest comparison." >&2
fi
exit 0
