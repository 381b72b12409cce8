#!/usr/bin/env python3
"""Read the live telemetry of a running ptswarm swarm from Python.

Usage: scripts/telemetry_reader.py <run-id> [--count N]

The plant of a run publishes a `TelemetryMsg` every `telemetry_every` ticks on the iceoryx2
publish-subscribe service `ptswarm/<run-id>/telemetry` (type name `ptswarm::v1::TelemetryMsg`).
This program opens that service (it never creates it), subscribes, and prints N snapshots
(default 5): tick, simulation time, real-time factor, round-trip p99 and, per vehicle, the
formation error and status. It exits 0 after N snapshots, or 1 with a message when no snapshot
arrives for 10 s (including while it waits for the run to create the service).

Needs the iceoryx2 Python binding 0.10 (`pip install iceoryx2`). The payload is mirrored below
from crates/msgs/src/lib.rs; keep the two in step (`LAYOUT_VERSION`).
"""

import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2

LAYOUT_VERSION = 1  # ptswarm_msgs::LAYOUT_VERSION
MAX_TELEMETRY_VEHICLES = 128  # ptswarm_msgs::MAX_TELEMETRY_VEHICLES
TIMEOUT_S = 10.0
STATUS = {0: "active", 1: "LOST", 2: "CUT-OFF"}  # ptswarm_msgs::vehicle_status


class TelemetryMsg(ctypes.Structure):
    """Byte-exact mirror of the Rust `#[repr(C)] ptswarm_msgs::TelemetryMsg` (4272 bytes, align 8)."""

    M = MAX_TELEMETRY_VEHICLES
    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # offset 0
        ("n", ctypes.c_uint32),  # 4: valid vehicle entries
        ("run_tag", ctypes.c_uint64),  # 8: FNV-1a 64 of the run id
        ("tick", ctypes.c_uint64),  # 16
        ("t", ctypes.c_double),  # 24: simulation time, s
        ("real_time_factor", ctypes.c_double),  # 32
        ("round_p99_us", ctypes.c_double),  # 40
        ("p", (ctypes.c_double * 3) * M),  # 48: positions, m
        ("formation_error", ctypes.c_double * M),  # 3120: m
        ("status", ctypes.c_uint8 * M),  # 4144: vehicle_status
    ]

    @classmethod
    def type_name(cls) -> str:
        """The Rust `#[type_name]`; iceoryx2 matches services on it, with size and alignment."""
        return "ptswarm::v1::TelemetryMsg"


assert ctypes.sizeof(TelemetryMsg) == 4272, ctypes.sizeof(TelemetryMsg)
assert ctypes.alignment(TelemetryMsg) == 8
assert TelemetryMsg.formation_error.offset == 3120 and TelemetryMsg.status.offset == 4144


def run_tag(run_id: str) -> int:
    """FNV-1a 64-bit hash of the run id, as `ptswarm_msgs::run_tag`."""
    h = 0xCBF29CE484222325
    for b in run_id.encode():
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def open_service(node, run_id: str, deadline: float):
    """Opens `ptswarm/<run-id>/telemetry`, retrying until `deadline` while it does not exist yet.

    Only requirements the run's service meets are stated (`SwarmServiceSettings::for_swarm`:
    4 publishers, 16 subscribers, buffer 4, history 1, safe overflow); `max_nodes` (n + 4) is
    left unstated because it depends on the swarm size.
    """
    name = iox2.ServiceName.new(f"ptswarm/{run_id}/telemetry")
    while True:
        try:
            return (
                node.service_builder(name)
                .publish_subscribe(TelemetryMsg)
                .max_publishers(1)
                .max_subscribers(1)
                .subscriber_max_buffer_size(4)
                .history_size(1)
                .enable_safe_overflow(True)
                .open()
            )
        except iox2.PublishSubscribeOpenError as e:
            # DoesNotExist / InitializationNotYetFinalized heal when the run starts; anything
            # else (incompatible type or settings, version mismatch) never does.
            healing = str(e.args[0]) in ("DoesNotExist", "InitializationNotYetFinalized")
            if not healing or time.monotonic() >= deadline:
                raise
            time.sleep(0.05)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_id", help="run id of the swarm (ptswarm launch --run-id)")
    ap.add_argument("--count", type=int, default=5, help="snapshots to print (default 5)")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    deadline = time.monotonic() + TIMEOUT_S
    try:
        service = open_service(node, args.run_id, deadline)
    except iox2.PublishSubscribeOpenError as e:
        print(f"error: cannot open ptswarm/{args.run_id}/telemetry: {e.args[0]} "
              f"(is a swarm with run id '{args.run_id}' running?)", file=sys.stderr)
        return 1
    subscriber = service.subscriber_builder().create()

    tag, printed, last_tick, bad_layout = run_tag(args.run_id), 0, None, 0
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while printed < args.count:
            sample = subscriber.receive()
            if sample is None:
                if time.monotonic() >= deadline:
                    why = f" ({bad_layout} dropped: layout_version != {LAYOUT_VERSION})" if bad_layout else ""
                    print(f"error: no telemetry from run '{args.run_id}' for {TIMEOUT_S:.0f} s{why}",
                          file=sys.stderr)
                    return 1
                node.wait(iox2.Duration.from_millis(5))
                continue
            m = TelemetryMsg.from_buffer_copy(sample.payload().contents)  # copy, free the sample
            sample.delete()
            if m.layout_version != LAYOUT_VERSION:
                bad_layout += 1  # a layout this mirror does not know: never misread it
                continue
            if m.run_tag != tag or m.tick == last_tick:
                continue  # another run's sample, or the history sample re-delivered
            deadline, last_tick, printed = time.monotonic() + TIMEOUT_S, m.tick, printed + 1
            n = min(m.n, MAX_TELEMETRY_VEHICLES)
            print(f"tick {m.tick:>6}  t {m.t:7.3f} s  rtf {m.real_time_factor:6.3f}  "
                  f"round p99 {m.round_p99_us:8.1f} us  vehicles {n}")
            for i in range(n):
                print(f"    F{i + 1}: formation error {m.formation_error[i]:9.4f} m  "
                      f"{STATUS.get(m.status[i], f'status {m.status[i]}')}")
            sys.stdout.flush()
    except (iox2.NodeWaitFailure, KeyboardInterrupt):
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
