#!/usr/bin/env bash
# Test "hosts" on one Linux machine (root): one network namespace per host, joined by veth
# pairs to a bridge that lives in a namespace of its own, addresses 10.77.0.0/24 inside the
# namespaces only (nothing is added to the machine's own namespace), and one persistent mount
# namespace per host with private tmpfs mounts on /dev/shm and /tmp/iceoryx2, so that two
# hosts cannot reach each other through shared memory.
#
#   testhosts.sh up   NAME HOST...      hosts NAME-HOST at 10.77.0.1, .2, ... in host order
#   testhosts.sh exec NAME HOST CMD...  runs CMD on that host (network + mount namespace)
#   testhosts.sh link NAME HOST up|down cuts or restores the host's link (a partition)
#   testhosts.sh down NAME              removes everything of NAME (idempotent)
#
# `up` exits 3 (reason on stderr) when test hosts cannot be made here at all: not root, no
# network namespaces (a container without CAP_SYS_ADMIN), tools missing and not installable
# (scripts/ensure_testhosts.sh installs them).
#
# NAME must be short (interface names are at most 15 bytes: NAME-HOST-v must fit). Every
# piece carries NAME, so concurrent test runs with distinct names do not collide, and `down`
# finds every piece even after a failed `up`.
set -euo pipefail

MNT_ROOT=/run/ptswarm-testhosts

die() { echo "testhosts: $*" >&2; exit 2; }
cannot() { echo "testhosts: cannot make test hosts here: $*" >&2; exit 3; }
here=$(cd "$(dirname "$0")/../.." && pwd)

ns() { echo "$1-$2"; }
mnt() { echo "$MNT_ROOT/$1-$2.mnt"; }

up() {
  local name=$1; shift
  [ $# -ge 1 ] || die "up NAME HOST..."
  [ ${#name} -le 8 ] || die "NAME must be at most 8 characters"
  [ "$(id -u)" -eq 0 ] || cannot "not root (network and mount namespaces need it)"
  "$here/scripts/ensure_testhosts.sh" || cannot "tools missing (see above)"
  # Can this machine make network namespaces at all?
  ip netns add "$name-probe" 2>/dev/null || cannot "ip netns add refused (no CAP_SYS_ADMIN?)"
  ip netns del "$name-probe"
  mkdir -p "$MNT_ROOT"
  # A persistent mount namespace is bound to a file on a private mount.
  if ! mountpoint -q "$MNT_ROOT"; then
    mount --bind "$MNT_ROOT" "$MNT_ROOT"
    mount --make-private "$MNT_ROOT"
  fi
  local sw; sw=$(ns "$name" sw)
  ip netns add "$sw"
  ip -n "$sw" link add br0 type bridge
  ip -n "$sw" link set br0 up
  local i=0 h
  for h in "$@"; do
    i=$((i + 1))
    local hn; hn=$(ns "$name" "$h")
    ip netns add "$hn"
    ip -n "$hn" link set lo up
    # The pair is created inside the host's namespace, one end moved to the switch.
    ip -n "$hn" link add eth0 type veth peer name "$name-$h"
    ip -n "$hn" link set "$name-$h" netns "$sw"
    ip -n "$sw" link set "$name-$h" master br0 up
    ip -n "$hn" addr add "10.77.0.$i/24" dev eth0
    ip -n "$hn" link set eth0 up
    local m; m=$(mnt "$name" "$h")
    touch "$m"
    unshare --mount="$m" --propagation private sh -c \
      'mount -t tmpfs -o mode=1777 tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2'
  done
}

exec_on() {
  local name=$1 h=$2; shift 2
  exec nsenter --net="/run/netns/$(ns "$name" "$h")" --mount="$(mnt "$name" "$h")" "$@"
}

link() {
  local name=$1 h=$2 state=$3
  ip -n "$(ns "$name" sw)" link set "$name-$h" "$state"
}

down() {
  local name=$1 n m
  for n in $(ip netns list | awk '{print $1}' | grep -E "^$name-" || true); do
    # Processes still inside (a failed test) are killed by PID, host by host.
    local pids; pids=$(ip netns pids "$n" 2>/dev/null || true)
    [ -n "$pids" ] && kill -9 $pids 2>/dev/null || true
    ip netns del "$n" 2>/dev/null || true
  done
  for m in "$MNT_ROOT/$name"-*.mnt; do
    [ -e "$m" ] || continue
    umount "$m" 2>/dev/null || umount -l "$m" 2>/dev/null || true
    rm -f "$m"
  done
  if [ -d "$MNT_ROOT" ] && [ -z "$(ls -A "$MNT_ROOT")" ]; then
    umount "$MNT_ROOT" 2>/dev/null || true
    rmdir "$MNT_ROOT" 2>/dev/null || true
  fi
}

cmd=${1:-}; shift || true
case "$cmd" in
  up) up "$@" ;;
  exec) exec_on "$@" ;;
  link) link "$@" ;;
  down) down "$@" ;;
  *) die "usage: testhosts.sh up|exec|link|down NAME ..." ;;
esac
