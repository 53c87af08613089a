"""Read a simulated vehicle's telemetry with pymavlink, as a ground station would.

    .venv/bin/swarmctl sim --vehicles 4 --speedup 10        # in one terminal, then:
    .venv/bin/python examples/sim_telemetry.py udpout:127.0.0.1:14580

Vehicle i listens on 127.0.0.1:14580+i and answers whoever sends to it. Without an address
the script starts a one-vehicle `swarmctl sim --json` on a free port, reads the port from
its first JSON line, and stops it at the end.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from pymavlink import mavutil

SWARMCTL = str(Path(sys.executable).with_name("swarmctl"))
WANTED = ("GLOBAL_POSITION_INT", "SYS_STATUS", "BATTERY_STATUS")


def read_telemetry(address: str) -> None:
    """Say hello with a heartbeat (the vehicle then streams to us), print one of each."""
    link = mavutil.mavlink_connection(address, source_system=255)
    link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                            0, 0, 0)
    beat = link.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    if beat is None:
        raise SystemExit(f"no heartbeat from {address}")
    print(f"vehicle {link.target_system}: mode {link.flightmode}")
    seen: dict[str, Any] = {}
    while len(seen) < len(WANTED):
        msg = link.recv_match(type=list(WANTED), blocking=True, timeout=10)
        if msg is None:
            raise SystemExit(f"no telemetry from {address}")
        seen.setdefault(msg.get_type(), msg)
    pos, status, battery = (seen[k] for k in WANTED)
    print(f"position {pos.lat / 1e7:.6f}, {pos.lon / 1e7:.6f}, "
          f"{pos.relative_alt / 1000:.1f} m above home")
    print(f"battery {status.battery_remaining} %, "
          f"{status.voltage_battery / 1000:.2f} V, "
          f"{battery.energy_consumed * 100} J used")
    link.close()


def with_own_vehicle() -> None:
    """Start one vehicle on a free loopback port, read it, stop it."""
    sim = subprocess.Popen([SWARMCTL, "sim", "--vehicles", "1", "--json", "--listen-port", "0",
                            "--offboard-port", "0", "--gcs-port", "0"],
                           stdout=subprocess.PIPE, text=True)
    try:
        assert sim.stdout is not None
        ready = json.loads(sim.stdout.readline())
        read_telemetry(f"udpout:{ready['vehicles'][0]['listen']}")
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=10)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        read_telemetry(sys.argv[1])
    else:
        with_own_vehicle()
