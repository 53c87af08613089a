"""MAVSDK 4 flies three simulated vehicles: upload, download, arm, takeoff, mission, RTL, land."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem
from mavsdk.plugins.telemetry import LandedState
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import free_udp_port, free_udp_port_block
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.swarm import Swarm, SwarmConfig

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def spiral_mission(home: LocalFrame, count: int = 50) -> list[MissionItem]:
    """Home slot, takeoff, then waypoints on a widening spiral, some with a hold."""
    def item(seq: int, frame: int, command: int, east: float, north: float, alt: float,
             hold: float = 0.0) -> MissionItem:
        lat, lon, _ = home.to_geodetic(east, north, 0.0)
        return MissionItem(seq, frame, command, int(seq == 0), 1, hold, 0.0, 0.0, math.nan,
                           round(lat * 1e7), round(lon * 1e7), alt, 0)

    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [item(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0),
             item(1, rel, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 15.0)]
    for seq in range(2, count):
        angle, radius = seq * 0.6, 10.0 + 4.0 * seq
        items.append(item(seq, rel, mavlink.MAV_CMD_NAV_WAYPOINT, radius * math.sin(angle),
                          radius * math.cos(angle), 15.0 + seq % 7, float(seq % 5 == 0)))
    return items


def same_item(a: MissionItem, b: MissionItem) -> bool:
    def equal(x: float, y: float) -> bool:
        return x == y or (math.isnan(x) and math.isnan(y))
    return all(equal(getattr(a, name), getattr(b, name)) for name in FIELDS)


async def fly(port: int, sysid: int, home: LocalFrame) -> dict[str, float]:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10)
        assert system is not None and await system.get_system_id() == sysid
        # Until MAVSDK has read AUTOPILOT_VERSION it treats the vehicle as GENERIC and would
        # start the mission with PX4's mode numbers; a ground station waits for the type.
        while getattr(await system.autopilot_type(), "name", "") != "ARDUPILOT":
            await asyncio.sleep(0.05)
        return await fly_system(system, home)
    finally:
        mavsdk.destroy()


async def fly_system(system, home: LocalFrame) -> dict[str, float]:
    mission, action, telemetry = (MissionRawAsync(system), ActionAsync(system),
                                  TelemetryAsync(system))
    items = spiral_mission(home)
    await mission.upload_mission(items)
    downloaded = await mission.download_mission()
    assert len(downloaded) == len(items)
    for sent, got in zip(items, downloaded, strict=True):
        assert same_item(sent, got), (vars(sent), vars(got))
    await action.arm()
    await action.set_takeoff_altitude(15.0)
    await action.takeoff()
    await mission.start_mission()
    async for progress in mission.subscribe_mission_progress():
        if progress.current == progress.total == len(items):
            break
    await action.return_to_launch()
    async for armed in telemetry.subscribe_armed():
        if not armed:
            break
    # `position()` is MAVSDK's last cached sample, which at speed-up 200 (5 Hz of wall time:
    # one per 40 simulated seconds) can predate the landing (a CI run read one 61 m out):
    # take the second sample of a new stream, sent after the disarm either way.
    fresh = []
    async for sample in telemetry.subscribe_position():
        fresh.append(sample)
        if len(fresh) == 2:
            break
    position = fresh[-1]
    east, north, _ = home.to_enu(position.latitude_deg, position.longitude_deg, home.alt0)
    # MAVSDK refreshes the landed state from EXTENDED_SYS_STATE at 1 Hz, so it may still say
    # IN_AIR just after the disarm: take the first ON_GROUND within a few seconds.
    landed = LandedState.UNKNOWN
    async for landed in telemetry.subscribe_landed_state():
        if landed == LandedState.ON_GROUND:
            break
    return {"from_home_m": math.hypot(east, north), "alt": position.relative_altitude_m,
            "landed": int(landed)}


@pytest.mark.slow
async def test_mavsdk_flies_three_vehicles_through_a_50_item_mission():
    base = free_udp_port_block(3)
    config = SwarmConfig(vehicles=3, speedup=200.0, listen_base_port=0,
                         offboard_base_port=base, gcs_port=free_udp_port(), spacing_m=8.0)
    with Swarm(config) as swarm:
        homes = [v.model.frame for v in swarm.vehicles]
        outcomes = await asyncio.wait_for(asyncio.gather(
            *(fly(base + i, i + 1, homes[i]) for i in range(3))), timeout=60)
        reports = swarm.reports()
    for outcome, report in zip(outcomes, reports, strict=True):
        assert outcome["from_home_m"] < 0.5 and abs(outcome["alt"]) < 0.1
        assert outcome["landed"] == LandedState.ON_GROUND
        assert report.landed and not report.armed and report.mode == "RTL"
        assert report.distance_m > 2000 and report.energy_j > 0
