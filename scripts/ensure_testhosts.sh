#!/usr/bin/env bash
# Makes sure the tools of the test hosts (scripts/lib/testhosts.sh) are installed: `ip`
# (Debian package iproute2) and `nsenter`, `unshare`, `mountpoint` (util-linux). Installs the
# missing packages with apt-get (as root, or through sudo when that needs no password).
# Exit 0 when every tool is there afterwards, 3 (with the reason on stderr) otherwise.
#
#   scripts/ensure_testhosts.sh
missing=()
command -v ip >/dev/null 2>&1 || missing+=(iproute2)
for t in nsenter unshare mountpoint; do
  command -v "$t" >/dev/null 2>&1 || { missing+=(util-linux); break; }
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "test hosts: installing ${missing[*]}" >&2
if [ "$(id -u)" -eq 0 ]; then
  apt_get=(apt-get)
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  apt_get=(sudo -n apt-get)
else
  apt_get=()
fi
if [ ${#apt_get[@]} -gt 0 ] && command -v apt-get >/dev/null 2>&1; then
  "${apt_get[@]}" install -y "${missing[@]}" >&2 \
    || { "${apt_get[@]}" update >&2 && "${apt_get[@]}" install -y "${missing[@]}" >&2; } || true
fi
for t in ip nsenter unshare mountpoint; do
  if ! command -v "$t" >/dev/null 2>&1; then
    echo "test hosts need $t (apt-get install ${missing[*]}), and it could not be installed" >&2
    exit 3
  fi
done
exit 0
