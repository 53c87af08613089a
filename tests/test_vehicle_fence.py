"""Fence and rally plans as ArduCopter keeps them (issue 16, item 2): the geometry by hand,
the breach and its RTL on the model, and real clients: MAVSDK's Geofence plugin, pymavlink
for rally and fence transfers and their refusals, MAVProxy's fence module."""

from __future__ import annotations

import asyncio
import math
import subprocess
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.geofence import (
    Circle,
    FenceType,
    GeofenceAsync,
    GeofenceData,
    Point,
    Polygon,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import free_udp_port_block
from tests.test_mavproxy import mavproxy
from tests.test_vehicle_mavlink import config, take_off
from tests.test_vehicle_model import (
    HOME,
    flying,
    home_item,
    point,
    run,
    takeoff_item,
    waypoint,
)
from vehicles_sim import fence as fz
from vehicles_sim.fence import Fence, Zones, check_fence_item, fence_names, fence_problem
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.mission import MissionItem
from vehicles_sim.mission_transfer import item_to_message
from vehicles_sim.modes import CopterMode
from vehicles_sim.rally import check_rally_item, return_target
from vehicles_sim.swarm import Swarm, SwarmConfig
from vehicles_sim.vehicle import VehicleModel

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))


def fence_item(seq: int, command: int, east: float, north: float, param1: float = 0.0,
               frame: int = mavlink.MAV_FRAME_GLOBAL) -> MissionItem:
    x, y = point(east, north)
    return MissionItem(seq, frame, command, param1=param1, x=x, y=y, mission_type=FENCE)


def polygon_items(corners: tuple[tuple[float, float], ...], inclusion: bool = True,
                  first: int = 0) -> list[MissionItem]:
    command = fz.POLYGON_INCLUSION if inclusion else fz.POLYGON_EXCLUSION
    return [fence_item(first + i, command, e, n, len(corners)) for i, (e, n) in
            enumerate(corners)]


def rally_item(seq: int, east: float, north: float, alt: float, frame: int = REL
               ) -> MissionItem:
    x, y = point(east, north)
    return MissionItem(seq, frame, mavlink.MAV_CMD_NAV_RALLY_POINT, x=x, y=y, z=alt,
                       mission_type=RALLY)


# --- geometry, by hand ---------------------------------------------------------------------

def test_a_polygon_contains_and_measures_as_drawn() -> None:
    square = fz.Polygon(SQUARE, inclusion=True)
    assert square.contains((50.0, 50.0)) and not square.contains((150.0, 50.0))
    assert square.distance((150.0, 50.0)) == pytest.approx(50.0)
    assert square.distance((50.0, 30.0)) == pytest.approx(30.0)
    assert square.distance((110.0, 120.0)) == pytest.approx(math.hypot(10.0, 20.0))
    ell = fz.Polygon(((0, 0), (100, 0), (100, 40), (40, 40), (40, 100), (0, 100)), True)
    assert ell.contains((20.0, 80.0)) and not ell.contains((70.0, 70.0))  # the notch
    assert ell.distance((70.0, 70.0)) == pytest.approx(30.0)


def test_inclusion_zones_intersect_and_exclusions_cut_holes() -> None:
    """ArduCopter (FENCE_OPTIONS 0): inside every inclusion zone, outside every exclusion."""
    a = fz.Polygon(SQUARE, True)
    b = fz.Polygon(((50.0, 0.0), (150.0, 0.0), (150.0, 100.0), (50.0, 100.0)), True)
    hole = fz.Circle((75.0, 50.0), 10.0, inclusion=False)
    zones = Zones((a, b), (hole,))
    assert zones.outside_by((60.0, 50.0)) is None  # in both squares, beside the hole
    assert zones.outside_by((25.0, 50.0)) == pytest.approx(25.0)  # in a only: 25 m from b
    assert zones.outside_by((75.0, 44.0)) == pytest.approx(4.0)  # 6 m from the hole's centre
    assert zones.outside_by((200.0, 50.0)) == pytest.approx(100.0)  # the farther square
    ring = Zones((), (fz.Circle((0.0, 0.0), 30.0, True),))
    assert ring.outside_by((0.0, 30.0)) is None and ring.outside_by((0.0, 40.0)) == 10.0


def test_the_fence_types_gate_each_fence() -> None:
    exclusion_at_home = Zones((), (fz.Circle((0.0, 0.0), 5.0, False),))
    fence = Fence(7, radius=300.0, alt_max=100.0, zones=exclusion_at_home)
    assert fence.breaches((0.0, 0.0, 100.0)) == {1: 0.0, 4: 5.0}
    assert fence.breaches((0.0, 310.0, 10.0)) == {2: pytest.approx(10.0)}
    assert fence.breaches((200.0, 0.0, 50.0)) == {}
    assert Fence(3, 300.0, 100.0, exclusion_at_home).breaches((0.0, 0.0, 10.0)) == {}
    assert Fence(0, 300.0, 100.0, exclusion_at_home).breaches((0.0, 0.0, 500.0)) == {}
    assert fence_names(4) == "Polygon fence"
    assert fence_names(3) == "Max Alt and Circle fences"
    assert fence_names(7) == "Max Alt, Circle and Polygon fences"


def test_zones_are_built_in_the_local_frame() -> None:
    items = [*polygon_items(SQUARE), fence_item(4, fz.CIRCLE_EXCLUSION, 50.0, 50.0, 12.5),
             fence_item(5, fz.RETURN_POINT, 20.0, 30.0)]
    zones = fz.zones_from_items(items, HOME)
    assert len(zones.polygons) == 1 and zones.polygons[0].inclusion
    for got, want in zip(zones.polygons[0].vertices, SQUARE, strict=True):
        assert got == pytest.approx(want, abs=0.02)  # degE7 is about a centimetre
    assert zones.circles[0].center == pytest.approx((50.0, 50.0), abs=0.02)
    assert zones.circles[0].radius == 12.5 and not zones.circles[0].inclusion
    assert len(zones.circles) == 1  # the return point is no zone


@pytest.mark.parametrize(("item", "result"), [
    (fence_item(0, fz.CIRCLE_INCLUSION, 0, 0, 10.0, frame=mavlink.MAV_FRAME_MISSION),
     mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (fence_item(0, fz.CIRCLE_INCLUSION, 0, 0, math.nan), mavlink.MAV_MISSION_INVALID_PARAM1),
    (fence_item(0, fz.POLYGON_INCLUSION, 0, 0, math.inf), mavlink.MAV_MISSION_INVALID_PARAM1),
    (fence_item(0, fz.POLYGON_EXCLUSION, 0, 0, 256.0), mavlink.MAV_MISSION_INVALID_PARAM1),
    (fence_item(0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0), mavlink.MAV_MISSION_UNSUPPORTED),
    (fence_item(0, fz.RETURN_POINT, 0, 0, frame=mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT),
     mavlink.MAV_MISSION_ACCEPTED),
])
def test_each_fence_item_is_checked_as_ardupilot_converts_it(item: MissionItem,
                                                             result: int) -> None:
    assert check_fence_item(item) == result


def test_a_fence_is_checked_whole_as_ardupilot_validates_it() -> None:
    square, triangle = polygon_items(SQUARE), polygon_items(SQUARE[:3])
    assert fence_problem([*square, *triangle, *polygon_items(SQUARE, False)]) is None
    assert fence_problem(polygon_items(SQUARE[:2])) == "Invalid vertex count (2)"
    assert fence_problem(square[:3]) == "Incorrect item count"
    assert fence_problem([*square[:2], *triangle]) == "Unexpected vertex count want=4 got=3"
    assert fence_problem([*square[:2], *polygon_items(SQUARE, False)[2:]]) == \
        "Received incorrect vertex type"
    circle = fence_item(0, fz.CIRCLE_INCLUSION, 0, 0, 30.0)
    assert fence_problem([*square[:2], circle, *square[2:]]) == "Received incorrect type"
    assert fence_problem([fence_item(0, fz.CIRCLE_EXCLUSION, 0, 0, 0.0)]) == \
        "Non-positive circle radius"
    point = fence_item(0, fz.RETURN_POINT, 0, 0)
    assert fence_problem([point, point]) == "Multiple return points"
    off_globe = MissionItem(0, 0, fz.CIRCLE_INCLUSION, param1=5.0, x=int(91e7))
    assert fence_problem([off_globe]) == "Bad lat or lon"


@pytest.mark.parametrize(("item", "result"), [
    (rally_item(0, 10, 10, 20), mavlink.MAV_MISSION_ACCEPTED),
    (rally_item(0, 10, 10, 20, frame=mavlink.MAV_FRAME_GLOBAL_INT),
     mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (MissionItem(0, REL, mavlink.MAV_CMD_NAV_WAYPOINT), mavlink.MAV_MISSION_UNSUPPORTED),
    (MissionItem(0, REL, mavlink.MAV_CMD_NAV_RALLY_POINT, x=int(-91e7)),
     mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (MissionItem(0, REL, mavlink.MAV_CMD_NAV_RALLY_POINT, y=int(181e7)),
     mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    (rally_item(0, 0, 0, math.nan), mavlink.MAV_MISSION_INVALID_PARAM7),
    (rally_item(0, 0, 0, 40000.0), mavlink.MAV_MISSION_INVALID_PARAM7),
])
def test_each_rally_item_is_checked_as_ardupilot_converts_it(item: MissionItem,
                                                             result: int) -> None:
    assert check_rally_item(item) == result


def test_rtl_picks_the_nearest_rally_point_closer_than_home_within_300_m() -> None:
    points = [(100.0, 0.0, 20.0), (0.0, 400.0, 30.0)]
    assert return_target((90.0, 0.0, 10.0), points) == (100.0, 0.0, 20.0)
    assert return_target((40.0, 0.0, 10.0), points) == (0.0, 0.0, 0.0)  # home is closer
    assert return_target((0.0, 750.0, 10.0), points) == (0.0, 0.0, 0.0)  # 350 m: too far
    assert return_target((0.0, 650.0, 10.0), points) == (0.0, 400.0, 30.0)
    assert return_target((90.0, 0.0, 10.0), []) == (0.0, 0.0, 0.0)


# --- the model ---------------------------------------------------------------------------

def texts(model: VehicleModel) -> list[str]:
    said = [str(e.value) for e in model.events if e.kind == "text"]
    model.events.clear()
    return said


def fenced(params: dict[str, float] | None = None) -> VehicleModel:
    """A vehicle with polygon fences on and the 100 m square east-north of home as its only
    allowed area, widened to take home in (x, y from -10)."""
    model = flying({"FENCE_ENABLE": 1.0, "FENCE_TYPE": 4.0, **(params or {})})
    model.replace_fence(polygon_items(((-10.0, -10.0), (100.0, -10.0), (100.0, 100.0),
                                       (-10.0, 100.0))))
    return model


def test_flying_out_of_a_polygon_fence_rtls_and_says_so() -> None:
    model = fenced()
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 200.0, 50.0, 10.0)])
    model.arm()
    model.start_mission()
    run(model, 4.0 + 11.0, step=0.1)  # the east edge is 103 m along the leg
    assert model.mode == CopterMode.RTL and model.failsafe == "fence"
    assert 100.0 <= model.position[0] < 101.1
    assert "Polygon fence breached" in texts(model)
    assert model.fence_breach_count == 1
    run(model, 30.0, step=0.5)
    assert "Fence breach cleared" in texts(model)
    assert not model.armed and model.home_distance_m < 1e-6  # landed at home
    assert model.fence_breach_count == 1


def test_report_only_says_the_breach_and_flies_on() -> None:
    model = fenced({"FENCE_ACTION": 0.0})
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 150.0, 50.0, 10.0)])
    model.arm()
    model.start_mission()
    run(model, 4.0 + 16.0, step=0.5)
    assert model.mode == CopterMode.AUTO and model.failsafe is None
    assert "Polygon fence breached" in texts(model)
    assert model.position[0] > 140.0


def test_far_past_the_fence_lands_and_in_rtl_a_breach_stays_rtl() -> None:
    model = fenced()
    model.set_mode(CopterMode.GUIDED)
    model.arm()
    model.takeoff(10.0)
    run(model, 4.0)
    model.position = (250.0, 50.0, 10.0)  # 150 m past the east edge: ArduCopter gives up
    run(model, 0.5)
    assert model.mode == CopterMode.LAND
    model = fenced()
    model.replace_fence([*model.fence_items,
                         fence_item(4, fz.CIRCLE_EXCLUSION, 40.0, 0.0, 10.0)])
    model.set_mode(CopterMode.GUIDED)
    model.arm()
    model.takeoff(10.0)
    run(model, 4.0)
    for target in ((80.0, 60.0, 10.0), (80.0, 0.0, 10.0)):  # round the hole, not through it
        assert model.guided_setpoint(target, None)
        run(model, 11.0)
    model.set_mode(CopterMode.RTL)
    assert texts(model) == []
    run(model, 12.0, step=0.1)  # home lies through the hole: breached, and still RTL
    assert "Polygon fence breached" in texts(model) and model.mode == CopterMode.RTL


def test_guided_targets_past_the_fence_are_refused() -> None:
    model = fenced()
    model.set_mode(CopterMode.GUIDED)
    model.arm()
    model.takeoff(10.0)
    run(model, 4.0)
    assert not model.guided_setpoint((150.0, 50.0, 10.0), None)
    lat, lon, _ = HOME.to_geodetic(150.0, 50.0, 0.0)
    assert not model.reposition(lat, lon, 10.0)
    lat, lon, _ = HOME.to_geodetic(50.0, 50.0, 0.0)
    assert model.reposition(lat, lon, 10.0)
    assert model.guided_setpoint(None, (10.0, 0.0, 0.0))  # velocities are not checked


def test_rtl_lands_at_a_rally_point_closer_than_home() -> None:
    model = flying()
    model.replace_rally([rally_item(0, 60.0, 0.0, 20.0)])
    model.set_mode(CopterMode.GUIDED)
    model.arm()
    model.takeoff(10.0)
    run(model, 4.0)
    assert model.guided_setpoint((80.0, 0.0, 10.0), None)
    run(model, 10.0)
    model.set_mode(CopterMode.RTL)
    run(model, 5.0)
    assert model.position[2] == pytest.approx(20.0)  # the rally point's altitude, > RTL_ALT
    run(model, 30.0)
    assert not model.armed
    assert (model.position[0], model.position[1]) == pytest.approx((60.0, 0.0), abs=0.02)


def test_a_do_fence_enable_item_turns_the_fence_on_in_flight() -> None:
    model = flying({"FENCE_RADIUS": 50.0})
    enable = MissionItem(2, mavlink.MAV_FRAME_MISSION, fz.DO_FENCE_ENABLE, param1=1.0)
    model.replace_mission([home_item(), takeoff_item(10.0), enable,
                           waypoint(3, 100.0, 0.0, 10.0)])
    assert not model.fence_on
    model.arm()
    model.start_mission()
    run(model, 4.0 + 6.0, step=0.1)
    assert model.params["FENCE_ENABLE"] == 1.0
    said = texts(model)
    assert "Max Alt and Circle fences enabled" in said and "Circle fence breached" in said
    assert model.mode == CopterMode.RTL


def test_fence_prearm_checks_say_what_ardupilot_says() -> None:
    model = flying({"FENCE_ENABLE": 1.0, "FENCE_TYPE": 4.0})
    assert model.prearm_failure() == "Fences enabled, but none selected"
    model.replace_fence([fence_item(0, fz.CIRCLE_INCLUSION, 0.0, 0.0, 1.5)])
    assert model.prearm_failure() == \
        "Polygon fence margin is greater than inclusion circle radius"
    model.replace_fence([fence_item(0, fz.CIRCLE_EXCLUSION, 0.0, 0.0, 5.0)])
    assert model.prearm_failure() == "Vehicle breaching Polygon fence"
    assert not model.arm() and texts(model) == ["PreArm: Vehicle breaching Polygon fence"]
    model.replace_fence([])
    assert model.fence_enable(0) and model.prearm_failure() is None
    assert not model.fence_enable(1)  # nothing to enable: FENCE_TYPE 4 and no zones
    assert model.fence_enable(2) and not model.fence_enable(3)


# --- real clients --------------------------------------------------------------------------

def upload_hearing(gcs: GroundStation, items: list[MissionItem], mission_type: int
                   ) -> tuple[int | None, list[str]]:
    """Upload with what the vehicle says on the way: the MISSION_ACK result and the texts."""
    gcs.send(mavlink.MAVLink_mission_count_message(*gcs.target, len(items), mission_type))
    said: list[str] = []
    while (msg := gcs.recv(["MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"])) is not None:
        if msg.get_type() == "STATUSTEXT":
            said.append(msg.text)
        elif msg.get_type() == "MISSION_ACK":
            return msg.type, said
        else:
            gcs.send(item_to_message(items[msg.seq], gcs.target))
    return None, said


def test_pymavlink_round_trips_rally_and_fence_plans_apart_from_the_mission() -> None:
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        model = swarm.vehicles[0].model
        mission = [home_item(), takeoff_item(10.0)]
        rally = [rally_item(0, 60.0, 0.0, 20.0), rally_item(1, -30.0, 40.0, 15.5)]
        fence = [*polygon_items(SQUARE), fence_item(4, fz.CIRCLE_EXCLUSION, 50, 50, 10.0)]
        assert gcs.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
        assert gcs.upload(rally, mission_type=RALLY) == mavlink.MAV_MISSION_ACCEPTED
        assert gcs.upload(fence, mission_type=FENCE) == mavlink.MAV_MISSION_ACCEPTED
        assert gcs.download(mission_type=RALLY) == rally
        assert gcs.download(mission_type=FENCE) == fence
        assert gcs.download() == mission
        assert model.rally_items == rally and len(model.fence_items) == 5
        gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, RALLY))
        assert gcs.download(mission_type=RALLY) == [] and gcs.download() == mission
        gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1,
                                                           mavlink.MAV_MISSION_TYPE_ALL))
        ack = gcs.recv(["MISSION_ACK"], 2.0,
                       lambda m: m.mission_type == mavlink.MAV_MISSION_TYPE_ALL)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
        assert model.mission == model.fence_items == model.rally_items == []


def test_bad_fence_and_rally_uploads_get_ardupilots_answers() -> None:
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        model = swarm.vehicles[0].model
        good = polygon_items(SQUARE)
        assert gcs.upload(good, mission_type=FENCE) == mavlink.MAV_MISSION_ACCEPTED
        assert upload_hearing(gcs, polygon_items(SQUARE[:2]), FENCE) == \
            (mavlink.MAV_MISSION_ERROR, ["Invalid vertex count (2)", "Fence validation failed"])
        nan_radius = [fence_item(0, fz.CIRCLE_INCLUSION, 0, 0, math.nan)]
        assert gcs.upload(nan_radius, mission_type=FENCE) == mavlink.MAV_MISSION_INVALID_PARAM1
        amsl = [rally_item(0, 0, 0, 500.0, frame=mavlink.MAV_FRAME_GLOBAL)]
        assert gcs.upload(amsl, mission_type=RALLY) == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        assert model.fence_items == good and model.rally_items == []  # refused: kept


def test_a_fence_on_shows_in_sys_status_and_fence_status_and_the_command_sets_it() -> None:
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        geofence = mavlink.MAV_SYS_STATUS_GEOFENCE
        status = gcs.recv(["SYS_STATUS"], 3.0)
        assert status.onboard_control_sensors_present & geofence  # FENCE_TYPE 7: present
        assert not status.onboard_control_sensors_enabled & geofence
        assert gcs.recv(["FENCE_STATUS"], 1.5) is None
        assert gcs.command(mavlink.MAV_CMD_DO_FENCE_ENABLE, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert swarm.vehicles[0].model.params["FENCE_ENABLE"] == 1.0
        status = gcs.recv(["SYS_STATUS"], 3.0,
                          lambda m: bool(m.onboard_control_sensors_enabled & geofence))
        assert status is not None and status.onboard_control_sensors_health & geofence
        fence_status = gcs.recv(["FENCE_STATUS"], 3.0)
        assert fence_status is not None and fence_status.breach_status == 0
        assert gcs.command(mavlink.MAV_CMD_DO_FENCE_ENABLE, 3) == mavlink.MAV_RESULT_FAILED
        assert gcs.command(mavlink.MAV_CMD_DO_FENCE_ENABLE, math.nan) == \
            mavlink.MAV_RESULT_DENIED
        assert gcs.command(mavlink.MAV_CMD_DO_FENCE_ENABLE, 0) == mavlink.MAV_RESULT_ACCEPTED
        assert swarm.vehicles[0].model.params["FENCE_ENABLE"] == 0.0
        assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                           mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == \
            mavlink.MAV_RESULT_ACCEPTED
        version = gcs.recv(["AUTOPILOT_VERSION"], 2.0)
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY


def test_a_breach_seen_by_the_client_names_the_fence_and_rtls() -> None:
    params = {"FENCE_ENABLE": 1.0, "FENCE_RADIUS": 30.0}
    with Swarm(config(params=params, speedup=20.0)) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        take_off(gcs)
        model = swarm.vehicles[0].model
        deadline = time.monotonic() + 5.0
        while model.position[2] < 9.9 and time.monotonic() < deadline:
            time.sleep(0.02)
        said = None
        while said is None and time.monotonic() < deadline:  # east at 10 m/s, kept up:
            gcs.send(mavlink.MAVLink_set_position_target_local_ned_message(  # velocities
                0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111000111, 0, 0, 0, 0.0, 10.0,
                0.0, 0, 0, 0, 0, 0))  # are not checked against the fence
            said = gcs.recv(["STATUSTEXT"], 0.1, lambda m: m.text.endswith("breached"))
        assert said is not None and said.text == "Circle fence breached"
        assert said.severity == mavlink.MAV_SEVERITY_NOTICE
        assert gcs.recv(["HEARTBEAT"], 2.0, lambda m: m.custom_mode == CopterMode.RTL)
        fence_status = gcs.recv(["FENCE_STATUS"], 3.0, lambda m: m.breach_count > 0)
        assert fence_status is not None and fence_status.breach_count == 1


async def _mavsdk_geofence(port: int, swarm: Swarm) -> None:
    frame = swarm.vehicles[0].model.frame

    def point(east: float, north: float) -> Point:
        lat, lon, _ = frame.to_geodetic(east, north, 0.0)
        return Point(lat, lon)

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10)
        while getattr(await system.autopilot_type(), "name", "") != "ARDUPILOT":
            await asyncio.sleep(0.05)
        geofence, action = GeofenceAsync(system), ActionAsync(system)
        corners = [point(-100, -100), point(100, -100), point(100, 100), point(-100, 100)]
        await geofence.upload_geofence(GeofenceData(
            [Polygon(corners, FenceType.INCLUSION)],
            [Circle(point(50, 0), 20.0, FenceType.EXCLUSION)]))
        stored = swarm.vehicles[0].model.fence_items
        assert [item.command for item in stored] == [fz.POLYGON_INCLUSION] * 4 + \
            [fz.CIRCLE_EXCLUSION]
        assert stored[0].param1 == 4.0 and stored[4].param1 == 20.0
        back = await geofence.download_geofence()
        assert len(back.polygons) == 1 and len(back.polygons[0].points) == 4
        assert back.circles[0].radius == 20.0
        assert back.circles[0].fence_type == FenceType.EXCLUSION
        await action.arm()
        await action.set_takeoff_altitude(10.0)
        await action.takeoff()
        model = swarm.vehicles[0].model
        while model.position[2] < 9.9:
            await asyncio.sleep(0.05)
        lat, lon, _ = frame.to_geodetic(50.0, 5.0, 0.0)  # inside the exclusion circle
        with pytest.raises(ActionError):
            await action.goto_location(lat, lon, frame.alt0 + 10.0, 0.0)
        lat, lon, _ = frame.to_geodetic(90.0, 0.0, 0.0)  # past it: allowed, the way is not
        await action.goto_location(lat, lon, frame.alt0 + 10.0, 0.0)
        deadline = time.monotonic() + 5.0
        while model.mode != CopterMode.RTL and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert model.mode == CopterMode.RTL and model.failsafe == "fence"
        assert model.position[0] < 31.0  # turned back at the circle (x = 30), or on its way
    finally:
        mavsdk.destroy()


def test_mavsdk_geofence_uploads_and_a_flight_into_the_exclusion_breaches() -> None:
    offboard = free_udp_port_block(1)
    cfg = SwarmConfig(vehicles=1, speedup=20.0, listen_base_port=0,
                      offboard_base_port=offboard, gcs_port=None,
                      params={"FENCE_ENABLE": 1.0, "FENCE_TYPE": 4.0})
    with Swarm(cfg) as swarm:
        asyncio.run(asyncio.wait_for(_mavsdk_geofence(offboard, swarm), 30.0))


FENCE_WPL = """QGC WPL 110
0\t0\t0\t5001\t3.000000\t0.000000\t0.000000\t0.000000\t47.397000\t8.544500\t0.000000\t1
1\t0\t0\t5001\t3.000000\t0.000000\t0.000000\t0.000000\t47.399000\t8.544500\t0.000000\t1
2\t0\t0\t5001\t3.000000\t0.000000\t0.000000\t0.000000\t47.399000\t8.548500\t0.000000\t1
3\t0\t0\t5004\t15.000000\t0.000000\t0.000000\t0.000000\t47.398500\t8.545000\t0.000000\t1
"""


def test_mavproxy_loads_saves_and_enables_the_fence(tmp_path) -> None:
    (tmp_path / "fence.txt").write_text(FENCE_WPL)
    config = SwarmConfig(vehicles=1, listen_base_port=0, offboard_base_port=None,
                         gcs_port=None)
    with Swarm(config) as swarm:
        model = swarm.vehicles[0].model
        proc = subprocess.Popen(
            mavproxy(swarm.addresses[0][1], "fence load fence.txt",
                     "repeat add 2 fence save back.txt", "repeat add 2 fence enable"),
            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        back = tmp_path / "back.txt"
        try:
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and not (
                    model.params["FENCE_ENABLE"] == 1.0 and back.exists()
                    and len(back.read_text().splitlines()) == 5):
                time.sleep(0.2)
            time.sleep(1.5)  # a SYS_STATUS after the enable
        finally:
            proc.terminate()
            out, _ = proc.communicate(timeout=10)
        stored = [(item.command, item.param1) for item in model.fence_items]
    assert stored == [(5001, 3.0)] * 3 + [(5004, 15.0)]
    assert [line.split("\t")[3:5] for line in back.read_text().splitlines()[1:]] == \
        [line.split("\t")[3:5] for line in FENCE_WPL.splitlines()[1:]]
    said = [line for line in out.splitlines() if line.startswith("fence ")]
    assert said[-1] == "fence enabled"
