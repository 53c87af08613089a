"""Measurements behind `swarmctl bench sim`: real-time capacity and MAVSDK upload times.

A run keeps real time when every vehicle delivers at least 95 % of the GLOBAL_POSITION_INT
messages its rate asks for: the stream schedule skips slots the loop is late for, so a loop
that cannot keep up shows up as missing positions. CPU is the swarm thread's own CPU time.
"""

from __future__ import annotations

import asyncio
import math
import socket
import statistics
import threading
import time
from collections import Counter
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.groundstation import GroundStation
from vehicles_sim.mission import MissionItem
from vehicles_sim.ports import free_udp_port_block
from vehicles_sim.swarm import Swarm, SwarmConfig

REAL_TIME_RATIO = 0.95
GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


@dataclass(frozen=True)
class LoadResult:
    """One run of `vehicles` at 1x with `rate_hz` positions, uploads answered meanwhile."""

    vehicles: int
    rate_hz: float
    seconds: float
    cpu_s: float
    worst_count: int
    expected_count: float
    uploads_ok: int
    upload_median_s: float

    @property
    def cpu_per_vehicle_pct(self) -> float:
        return 100.0 * self.cpu_s / self.seconds / self.vehicles

    @property
    def worst_delivery(self) -> float:
        return self.worst_count / self.expected_count

    @property
    def real_time(self) -> bool:
        """Counting windows cut one message either way, so one missing is not lateness."""
        enough = self.worst_count >= REAL_TIME_RATIO * self.expected_count - 1
        return enough and self.uploads_ok == self.vehicles


def survey_mission(frame_lat: float, frame_lon: float, count: int) -> list[MissionItem]:
    """A `count`-item mission (home slot, takeoff, waypoints) around (lat, lon)."""
    lat, lon = round(frame_lat * 1e7), round(frame_lon * 1e7)
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon),
             MissionItem(1, rel, mavlink.MAV_CMD_NAV_TAKEOFF, z=20.0)]
    items += [MissionItem(seq, rel, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat + 900 * (seq % 7),
                          y=lon + 1300 * (seq // 7), z=20.0) for seq in range(2, count)]
    return items


class _PositionCounter:
    """Counts GLOBAL_POSITION_INT datagrams per sysid on the ground-station port."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.counts: Counter[int] = Counter()
        self.counting = False
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while self._running:
            try:
                data = self.sock.recv(512)
            except TimeoutError:
                continue
            if self.counting and len(data) > 10 and data[0] == 0xFD:
                msg_id = data[7] | data[8] << 8 | data[9] << 16
                if msg_id == GPI:
                    self.counts[data[5]] += 1

    def close(self) -> None:
        self._running = False
        self._thread.join()
        self.sock.close()


def run_load(vehicles: int, seconds: float = 5.0, rate_hz: float = 10.0,
             mission_items: int = 50) -> LoadResult:
    """`vehicles` at 1x: count positions for `seconds`, uploading to each vehicle meanwhile."""
    counter = _PositionCounter()
    config = SwarmConfig(vehicles=vehicles, listen_base_port=0, offboard_base_port=None,
                         gcs_port=counter.port, rates_hz={GPI: rate_hz})
    try:
        with Swarm(config) as swarm:
            time.sleep(1.0)
            cpu0 = swarm.thread_cpu_s()
            counter.counting = True
            start = time.monotonic()
            durations = _upload_to_each(swarm, mission_items, start + seconds)
            time.sleep(max(0.0, start + seconds - time.monotonic()))
            counter.counting = False
            elapsed = time.monotonic() - start
            cpu = swarm.thread_cpu_s() - cpu0
    finally:
        counter.close()
    worst = min(counter.counts.get(sysid, 0) for sysid in range(1, vehicles + 1))
    ok = [d for d in durations if d is not None]
    return LoadResult(vehicles, rate_hz, elapsed, cpu, worst, rate_hz * elapsed, len(ok),
                      statistics.median(ok) if ok else math.nan)


def _upload_to_each(swarm: Swarm, count: int, deadline: float) -> list[float | None]:
    durations: list[float | None] = []
    for vehicle, address in zip(swarm.vehicles, swarm.addresses, strict=True):
        frame = vehicle.model.frame
        items = survey_mission(frame.lat0, frame.lon0, count)
        with GroundStation(address, target_system=vehicle.sysid) as gcs:
            begin = time.monotonic()
            result = gcs.upload(items, timeout_s=max(1.0, deadline - begin), retry_s=0.5)
            ok = result == mavlink.MAV_MISSION_ACCEPTED
            durations.append(time.monotonic() - begin if ok else None)
    return durations


def largest_real_time(start: int, limit: int, seconds: float = 4.0,
                      rate_hz: float = 10.0) -> tuple[int, list[LoadResult]]:
    """Grow N by half each step from `start` to `limit`; the largest N that kept real time."""
    results, best, n = [], 0, start
    while True:
        result = run_load(n, seconds, rate_hz)
        results.append(result)
        if not result.real_time:
            break
        best = n
        if n >= limit:
            break
        n = min(limit, math.ceil(n * 1.5))
    return best, results


async def mavsdk_uploads(vehicles: int = 10, rounds: int = 5, items: int = 50
                         ) -> list[float]:
    """Seconds per 50-item MAVSDK upload, `vehicles` uploads at once, `rounds` times."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    base = free_udp_port_block(vehicles)
    config = SwarmConfig(vehicles=vehicles, listen_base_port=0, offboard_base_port=base,
                         gcs_port=None)
    instances = []
    with Swarm(config) as swarm:
        plugins = []
        for i, vehicle in enumerate(swarm.vehicles):
            mavsdk = Mavsdk(Configuration.create_with_component_type(
                ComponentType.GROUND_STATION))
            instances.append(mavsdk)
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{base + i}")
            system = await mavsdk.first_autopilot(timeout_s=10)
            if system is None:
                raise RuntimeError(f"MAVSDK found no vehicle on port {base + i}")
            frame = vehicle.model.frame
            mission = [RawItem(it.seq, it.frame, it.command, int(it.seq == 0), 1, it.param1,
                               it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
                       for it in survey_mission(frame.lat0, frame.lon0, items)]
            plugins.append((MissionRawAsync(system), mission))

        async def timed(plugin: MissionRawAsync, mission: list[RawItem]) -> float:
            begin = time.perf_counter()
            await plugin.upload_mission(mission)
            return time.perf_counter() - begin

        times: list[float] = []
        for _ in range(rounds):
            times += await asyncio.gather(*(timed(p, m) for p, m in plugins))
    for mavsdk in instances:
        mavsdk.destroy()
    return times
