"""The link: missions as uploaded (ArduPilot layout), read-back comparison, and real MAVSDK
uploads addressed to one sysid over UDP loopback."""

from __future__ import annotations

from dataclasses import replace

import pytest
from conftest import free_udp_port, free_udp_port_block

from swarmctl.flight.link import LinkError, SwarmLink
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import parse_mission
from swarmctl.mission.items import MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF
from swarmctl.mission.upload import (
    MAV_CMD_DO_CHANGE_SPEED,
    mission_difference,
    upload_plans,
)
from swarmctl.planner.routes import plan
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.swarm import Swarm, SwarmConfig

MISSION = parse_mission("""
name: link-test
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 15
swarm: {vehicles: 2, formation: line, spacing_m: 10}
targets:
  - {id: A, east_m: 100.0, north_m: 0.0, task_gb: 0.5}
  - {id: B, east_m: 100.0, north_m: 100.0, task_gb: 0.0}
""")


@pytest.fixture(scope="module")
def plans():
    route = plan(MISSION)
    return upload_plans(build_missions(route, MISSION), route, MISSION)


def test_upload_layout_home_takeoff_speed_waypoints_rtl(plans) -> None:
    leader = plans[0]
    commands = [it.command for it in leader.items]
    assert commands == [16, MAV_CMD_NAV_TAKEOFF, MAV_CMD_DO_CHANGE_SPEED, 16, 16,
                        MAV_CMD_NAV_RETURN_TO_LAUNCH]
    assert [it.seq for it in leader.items] == list(range(6))
    assert leader.items[0].current == 1 and leader.items[0].frame == 0
    assert leader.items[2].param2 == 15.0
    assert leader.flown_seqs == (1, 3, 4, 5)
    assert [tid for _, tid in leader.target_seqs] == list(plan(MISSION).sequence)
    follower = plans[1]
    assert (follower.offset_east_m, follower.offset_north_m) == (10.0, 0.0)
    assert [(e - le, n - ln) for (_, e, n), (_, le, ln) in
            zip(follower.waypoints, leader.waypoints, strict=True)] == [(10.0, 0.0)] * 2


def test_mission_difference_names_the_item_and_field(plans) -> None:
    items = list(plans[0].items)
    assert mission_difference(items, list(items)) is None
    home_rewritten = [replace(items[0], x=items[0].x + 123, z=488.0), *items[1:]]
    assert mission_difference(items, home_rewritten) is None
    moved = [*items[:3], replace(items[3], y=items[3].y + 1), *items[4:]]
    assert mission_difference(items, moved) == (
        f"item 3: y is {items[3].y + 1}, uploaded {items[3].y}")
    assert mission_difference(items, items[:-1]) == "read back 5 items, uploaded 6"
    hold = [*items[:3], replace(items[3], param1=items[3].param1 + 1.0), *items[4:]]
    assert "item 3: param1" in mission_difference(items, hold)


@pytest.fixture
def two_vehicles():
    base, gcs = free_udp_port_block(2), free_udp_port()
    config = SwarmConfig(vehicles=2, speedup=50.0, offboard_base_port=base, gcs_port=gcs,
                         listen_base_port=0, capacity=5)
    with Swarm(config) as swarm:
        yield swarm, base


async def test_upload_reaches_only_its_sysid_and_refusal_is_named(plans, two_vehicles) -> None:
    swarm, base = two_vehicles
    link = await SwarmLink.open([base, base + 1])
    try:
        found = await link.discover([1, 2], timeout_s=10.0)
        assert sorted(found) == [1, 2]
        short = plans[1].items[:5]
        elapsed = await link.upload(2, short)
        assert 0 < elapsed < 5
        with pytest.raises(LinkError) as refused:
            await link.upload(1, plans[0].items)
        assert refused.value.sysid == 1
        assert "refused (TOO_MANY_MISSION_ITEMS)" in refused.value.reason
    finally:
        link.close()
    with GroundStation(swarm.addresses[0], 1) as one, GroundStation(swarm.addresses[1], 2) as two:
        assert one.download() == []
        got = two.download()
    assert [(it.seq, it.command, it.x, it.y) for it in got] == [
        (it.seq, it.command, it.x, it.y) for it in short]


async def test_the_ground_port_asks_for_a_receive_buffer_for_the_whole_swarm() -> None:
    """At N = 64 the default buffer lost tens of thousands of telemetry datagrams a flight."""
    import socket
    from pathlib import Path

    from swarmctl.flight.link import GROUND_RCVBUF, UdpTransport

    monitor = await UdpTransport().listen(free_udp_port(), lambda msg, wall: None, None,
                                          "127.0.0.1", None)
    try:
        sock = monitor.transport.get_extra_info("socket")
        granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        cap = int(Path("/proc/sys/net/core/rmem_max").read_text())
        assert granted >= min(GROUND_RCVBUF, cap)  # Linux reports twice what it granted
        assert granted > 2 * 212_992 or cap <= 212_992, "more than the kernel's default"
    finally:
        monitor.close()
