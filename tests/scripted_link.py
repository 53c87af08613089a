"""Scripted vehicles behind the controller's `Transport`: its decisions tested without sockets.

A `ScriptedTransport` holds one `ScriptedVehicle` per sysid. Each answers the link's
commands and streams, on a simulated clock `speedup` times the wall's, the MAVLink the
controller reads: HEARTBEAT (mode, armed), GLOBAL_POSITION_INT, GPS_RAW_INT, SYS_STATUS,
BATTERY_STATUS, MISSION_CURRENT (on a change, else at a lower rate), MISSION_ITEM_REACHED and
STATUSTEXT. They are ardupilotmega messages packed by the vehicle and parsed back from the
bytes, as the ground port parses them. A vehicle flies each flown item of its uploaded
mission on a straight line in `item_s` simulated seconds; its `Script` names the faults a
real flight needs a killed process, a lossy link or a drained battery for. Physics, MAVSDK
and the sockets are the real flights' to test (`tests/test_controller.py`).
"""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Collection, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.run import PARKING_SPACING_M
from swarmctl.flight.tlog import TlogWriter
from swarmctl.flight.transport import LinkError, OnMessage
from swarmctl.mission.files import Mission
from swarmctl.mission.flight_energy import DEFAULT_BATTERY_WH
from swarmctl.mission.geo import enu_to_geodetic
from swarmctl.mission.items import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MissionItem,
)
from vehicles_sim.params import battery_params

TICK_S = 0.02
"""Wall seconds between two rounds of messages from every vehicle."""
CURRENT_TICKS = 25
"""MISSION_CURRENT goes out when the current item changes and every this many ticks (0.5 s
wall), positions every tick, as a real vehicle streams them at 1 and 20 Hz: the mission's
end is heard after the landing, not with it."""
FAILSAFE_TEXT = "Failsafe: battery, returning to launch"
STABILIZE, AUTO, RTL = 0, 3, 6
"""ArduCopter's custom modes."""

Point = tuple[float, float, float]
"""Latitude and longitude (degrees) and height above home (m)."""


@dataclass(frozen=True)
class Script:
    """What one vehicle does; by default it answers and flies its mission as uploaded."""

    answers: bool = True
    """False: never heard and never found (switched off, or on another port)."""
    refuse_upload: str | None = None
    """The result name (MAVSDK's) every upload is refused with."""
    refuse_arm: str | None = None
    start_unacked: bool = False
    """Flies when started, but the acknowledgement is lost (a lossy link's retries)."""
    silent_after: int | None = None
    """Flown items reached before it goes silent for good (killed, unplugged)."""
    failsafe_after: int | None = None
    """Flown items reached before a battery failsafe: STATUSTEXT, RTL, land."""
    stuck_after: int | None = None
    """Flown items reached before it holds where it is, never to land."""
    unreported: frozenset[int] = frozenset()
    """Seqs whose MISSION_ITEM_REACHED is lost (MISSION_CURRENT still shows the progress)."""
    battery_pct: float = 100.0
    battery_wh: float = DEFAULT_BATTERY_WH
    """The pack its BATT_CAPACITY and BATT_LOW_MAH describe."""
    clock_s: float = 0.0
    """Its simulated clock when the swarm boots: processes of their own start apart."""
    signs: bool = False
    """Signs every frame (MAVLink 2 signing, with a key of its own)."""


@dataclass
class ScriptedVehicle:
    """One vehicle on the ground at its parking spot, until started."""

    sysid: int
    home: Point
    script: Script
    received: list[str] = field(default_factory=list)
    """The commands it was sent, in order ("upload", "start", "rtl")."""
    heard: bool = False
    """It has sent something: the link can find it."""
    armed: bool = False
    mode: int = STABILIZE
    items: tuple[MissionItem, ...] = ()
    legs: list[tuple[int | None, Point]] = field(default_factory=list)
    """(seq, point) still to fly; seq None on a return the mission did not plan."""
    reached: int = 0
    complete: bool = False
    battery_pct: float = 100.0
    energy_hj: float = 0.0
    """BATTERY_STATUS.energy_consumed: one hJ a tick in the air (no energy model here)."""
    _at: Point = (0.0, 0.0, 0.0)
    _leg_from: Point = (0.0, 0.0, 0.0)
    _leg_t0: float = 0.0
    _current_seq: int = 0
    _sent_seq: int = 0
    _silent: bool = False
    _held: bool = False
    _texts: list[str] = field(default_factory=list)
    _reports: list[int] = field(default_factory=list)
    _mav: mavlink.MAVLink = field(init=False)

    def __post_init__(self) -> None:
        self._at = self.home
        self.battery_pct = self.script.battery_pct
        self._mav = mavlink.MAVLink(None, srcSystem=self.sysid,
                                    srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        if self.script.signs:
            self._mav.signing.secret_key = os.urandom(32)
            self._mav.signing.sign_outgoing = True

    def fly(self, sim_s: float) -> None:
        """Start the uploaded mission: take off where it stands, fly, come home, land."""
        home_lat, home_lon, _ = self.home
        for it in self.items:
            if it.command == MAV_CMD_NAV_TAKEOFF:
                self.legs.append((it.seq, (home_lat, home_lon, it.z)))
            elif it.command == MAV_CMD_NAV_WAYPOINT and it.seq > 0:
                self.legs.append((it.seq, (it.x / 1e7, it.y / 1e7, it.z)))
            elif it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
                self.legs.append((it.seq, self.home))
        self.armed, self.mode = True, AUTO
        self._next_leg(sim_s)

    def go_home(self, sim_s: float, failsafe: bool = False) -> None:
        """RTL, commanded or a failsafe's: straight home from where it is, and land."""
        if failsafe:
            self._texts.append(FAILSAFE_TEXT)
            self.battery_pct = min(self.battery_pct, 15.0)
        self.mode, self.legs, self._held = RTL, [(None, self.home)], False
        self._next_leg(sim_s)

    def _next_leg(self, sim_s: float) -> None:
        self._leg_from, self._leg_t0 = self._at, sim_s
        if self.legs and self.legs[0][0] is not None:
            self._current_seq = self.legs[0][0]

    def frames(self, sim_s: float, tick: int, item_s: float) -> list[bytes]:
        """What it sends this tick, after moving to `sim_s`: the events first, as a vehicle
        sends them when they happen (nothing once silent)."""
        if not self.script.answers or self._silent:
            return []
        if self.armed and not self._held:
            self._advance(sim_s, item_s)
        messages = [mavlink.MAVLink_mission_item_reached_message(s) for s in self._reports]
        messages += [mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING,
                                                        t.encode()) for t in self._texts]
        messages += [self._heartbeat(), self._position(sim_s), *self._status(tick)]
        self._reports, self._texts, self.heard = [], [], True
        return [m.pack(self._mav) for m in messages]

    def _advance(self, sim_s: float, item_s: float) -> None:
        """Fly the legs up to `sim_s`; each ends in `item_s`, then the script may strike."""
        while self.legs and sim_s - self._leg_t0 >= item_s:
            seq, self._at = self.legs.pop(0)
            end = self._leg_t0 + item_s
            if seq is not None:
                self.reached += 1
                if seq not in self.script.unreported:
                    self._reports.append(seq)
            if not self.legs:
                self.armed, self.complete = False, seq is not None
                return
            if self.reached == self.script.silent_after:
                self._silent = True
                return
            if self.reached == self.script.failsafe_after and self.mode == AUTO:
                self.go_home(end, failsafe=True)
            elif self.reached == self.script.stuck_after:
                self._held = True
                return
            else:
                self._next_leg(end)
        if self.legs:
            self._at = _between(self._leg_from, self.legs[0][1], (sim_s - self._leg_t0) / item_s)
        if self.armed:
            self.energy_hj += 1.0

    def _heartbeat(self) -> mavlink.MAVLink_message:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
            mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY, 3)

    def _position(self, sim_s: float) -> mavlink.MAVLink_message:
        lat, lon, up = self._at
        return mavlink.MAVLink_global_position_int_message(
            round(sim_s * 1000), round(lat * 1e7), round(lon * 1e7), round(up * 1000),
            round(up * 1000), 0, 0, 0, 65535)

    def _status(self, tick: int) -> list[mavlink.MAVLink_message]:
        """GPS, battery, and mission progress when it changed or every CURRENT_TICKS."""
        out = [
            mavlink.MAVLink_gps_raw_int_message(0, mavlink.GPS_FIX_TYPE_3D_FIX, 0, 0, 0, 0, 0,
                                                0, 0, 12),
            mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 0, -1, round(self.battery_pct),
                                               0, 0, 0, 0, 0, 0),
            mavlink.MAVLink_battery_status_message(0, 0, 0, 0, [65535] * 10, -1, -1,
                                                   round(self.energy_hj),
                                                   round(self.battery_pct)),
        ]
        if tick % CURRENT_TICKS == 0 or self._current_seq != self._sent_seq:
            self._sent_seq = self._current_seq
            state = (mavlink.MISSION_STATE_COMPLETE if self.complete
                     else mavlink.MISSION_STATE_ACTIVE)
            out.append(mavlink.MAVLink_mission_current_message(
                self._current_seq, max(len(self.items) - 1, 0), state, 0))
        return out


def _between(a: Point, b: Point, share: float) -> Point:
    return (a[0] + (b[0] - a[0]) * share, a[1] + (b[1] - a[1]) * share,
            a[2] + (b[2] - a[2]) * share)


class ScriptedLink:
    """The `CommandLink` to the scripted vehicles: every command answers at once."""

    def __init__(self, air: ScriptedTransport):
        self._air = air

    async def discover(self, sysids: Iterable[int], timeout_s: float) -> Collection[int]:
        """The vehicles heard, waiting for the rest until `timeout_s`, as the real link."""
        wanted = set(sysids)
        deadline = time.monotonic() + timeout_s
        while True:
            found = {s for s in wanted if s in self._air.vehicles
                     and self._air.vehicles[s].heard}
            if found == wanted or time.monotonic() >= deadline:
                return found
            await asyncio.sleep(TICK_S)

    async def upload(self, sysid: int, items: tuple[MissionItem, ...]) -> float:
        vehicle = self._vehicle(sysid, "upload")
        if vehicle.script.refuse_upload:
            raise LinkError(sysid, f"mission refused ({vehicle.script.refuse_upload})")
        t0 = time.perf_counter()
        await asyncio.sleep(TICK_S)
        vehicle.items = items
        return time.perf_counter() - t0

    async def start(self, sysid: int) -> None:
        vehicle = self._vehicle(sysid, "start")
        if vehicle.script.refuse_arm:
            raise LinkError(sysid, f"arming refused ({vehicle.script.refuse_arm})")
        vehicle.fly(self._air.sim_s(vehicle))
        if vehicle.script.start_unacked:
            await asyncio.sleep(3 * TICK_S)  # the retries, while its heartbeats say it flies
            raise LinkError(sysid, "mission start refused (TIMEOUT)")

    async def return_to_launch(self, sysid: int) -> None:
        vehicle = self._vehicle(sysid, "rtl")
        vehicle.go_home(self._air.sim_s(vehicle))

    async def read_floats(self, sysid: int, names: tuple[str, ...]) -> dict[str, float] | None:
        params = battery_params(self._vehicle(sysid).script.battery_wh)
        return {name: float(params[name]) for name in names}

    async def set_rates(self, sysid: int, rate_hz: float) -> None:
        """Scripted vehicles stream at one rate (every tick)."""

    def dropped(self, port: int | None = None) -> int:
        """Nothing is checked here: signing is the real wire's (`tests/test_run_signing.py`)."""
        return 0

    def close(self) -> None:
        """Nothing to release."""

    def _vehicle(self, sysid: int, command: str | None = None) -> ScriptedVehicle:
        vehicle = self._air.vehicles[sysid]
        if command is not None:
            vehicle.received.append(command)
        return vehicle


class ScriptedListener:
    """The `GroundListener`: every tick, each vehicle's frames parsed and handed on."""

    def __init__(self, air: ScriptedTransport, on_message: OnMessage):
        self._air, self._on_message = air, on_message
        self._parser = mavlink.MAVLink(None)
        self._task = asyncio.get_running_loop().create_task(self._stream())

    @property
    def dropped(self) -> int:
        return 0

    async def _stream(self) -> None:
        tick = 0
        while True:
            wall = time.monotonic()
            for vehicle in self._air.vehicles.values():
                for frame in vehicle.frames(self._air.sim_s(vehicle, wall), tick,
                                            self._air.item_s):
                    for msg in self._parser.parse_buffer(frame) or []:
                        self._on_message(msg, wall)
            tick += 1
            await asyncio.sleep(TICK_S)

    def close(self) -> None:
        self._task.cancel()


class ScriptedTransport:
    """The vehicles of `mission` (and any other sysid `scripts` names: an autopilot the
    mission does not fly), sysid i parked 5 m x (i - 1) east of the origin."""

    def __init__(self, mission: Mission, scripts: dict[int, Script] | None = None,
                 speedup: float = 100.0, item_s: float = 5.0):
        scripts = scripts or {}
        o = mission.origin
        self.speedup, self.item_s = speedup, item_s
        self.vehicles = {
            s: ScriptedVehicle(s, (*enu_to_geodetic((s - 1) * PARKING_SPACING_M, 0.0, 0.0,
                                                    o.lat, o.lon, o.alt_m)[:2], 0.0),
                               scripts.get(s, Script()))
            for s in sorted({*range(1, mission.swarm.vehicles + 1), *scripts})}
        self._boot = time.monotonic()

    def sim_s(self, vehicle: ScriptedVehicle, wall: float | None = None) -> float:
        """`vehicle`'s simulated clock at `wall` (default: now)."""
        wall = time.monotonic() if wall is None else wall
        return vehicle.script.clock_s + (wall - self._boot) * self.speedup

    async def listen(self, port: int, on_message: OnMessage, tlog: TlogWriter | None,
                     host: str, signing_key: bytes | None) -> ScriptedListener:
        return ScriptedListener(self, on_message)

    async def connect(self, ports: Iterable[int], host: str,
                      signing_key: bytes | None) -> ScriptedLink:
        return ScriptedLink(self)
