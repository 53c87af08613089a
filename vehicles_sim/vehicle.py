"""The simulated multicopter: modes, mission execution, energy and failsafes, with no I/O.

`VehicleModel.advance(dt)` flies the vehicle forward in simulated time; commands are plain
method calls that return whether they were accepted; what a ground station should hear about
(item reached, current item, mode changes, messages) is queued as `Event`s for the MAVLink
endpoint to send. Each activity (a mission item, RTL, a landing) is a short plan of primitive
actions, so a step of any length is flown exactly (see `kinematics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

from policies.system_model import RotorcraftParams
from vehicles_sim import mission as mi
from vehicles_sim.energy import Battery, flight_power
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.kinematics import Limits, Vec3, move_toward
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import Params


class MissionState(IntEnum):
    """MAVLink MISSION_STATE, as MISSION_CURRENT reports it."""

    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class LandedState(IntEnum):
    """MAVLink MAV_LANDED_STATE, as EXTENDED_SYS_STATE reports it."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class Event:
    """Something the ground station should be told: kind is current/reached/mode/text."""

    kind: str
    value: object


@dataclass
class _Goto:
    """Fly straight to `target`; None for east/north means "stay over the current point"."""

    east: float | None
    north: float | None
    up: float
    radius: float = 0.0
    takeoff: bool = False


@dataclass
class _Hold:
    seconds: float


@dataclass
class _Descend:
    """Land where we are, then disarm (ArduPilot disarms after touchdown)."""


@dataclass
class _Reached:
    seq: int


@dataclass
class _Velocity:
    """GUIDED velocity control: fly at (east, north, up) m/s, within the speed limits, for
    `seconds`, then hold (ArduCopter's GUID_TIMEOUT when no new setpoint comes)."""

    east: float
    north: float
    up: float
    seconds: float


_Action = _Goto | _Hold | _Descend | _Reached | _Velocity

GUIDED_TIMEOUT_S = 3.0
"""ArduCopter's GUID_TIMEOUT default: a velocity setpoint lasts this long (vehicle time)."""
MAX_SETPOINT_RANGE_M = 100_000.0
MAX_ALT_M = 10_000.0
"""Highest altitude above home a command or setpoint may ask for (ArduPilot's fences are far
below)."""


@dataclass
class VehicleModel:
    """One multicopter flying in the ENU frame of its home (position up = above home)."""

    frame: LocalFrame
    params: Params = field(default_factory=Params)
    rotor: RotorcraftParams = field(default_factory=RotorcraftParams)
    position: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    armed: bool = False
    landed: bool = True
    mode: CopterMode = CopterMode.STABILIZE
    mission: list[mi.MissionItem] = field(default_factory=list)
    current_seq: int = 0
    sim_time: float = 0.0
    distance_m: float = 0.0
    failsafe: str | None = None
    speed_override: float | None = None
    battery: Battery = field(init=False)
    events: list[Event] = field(default_factory=list)
    _plan: list[_Action] = field(default_factory=list)
    _plan_item: int | None = None
    _mission_started: bool = False
    _mission_complete: bool = False

    def __post_init__(self) -> None:
        self.battery = Battery(self.params["BATT_CAP_WH"])

    @property
    def limits(self) -> Limits:
        speed = self.speed_override or self.params["WP_SPEED"]
        return Limits(speed, self.params["WP_SPEED_UP"], self.params["WP_SPEED_DN"])

    @property
    def energy_j(self) -> float:
        return self.battery.used_j

    @property
    def home_distance_m(self) -> float:
        return math.hypot(self.position[0], self.position[1])

    @property
    def battery_low(self) -> bool:
        """At or below the failsafe level FS_BATT_PCT (0 = failsafe off): the battery
        failsafe, the pre-arm check and BATTERY_STATUS's LOW all read this."""
        low = self.params["FS_BATT_PCT"]
        return low > 0 and self.battery.remaining_pct <= low

    @property
    def outside_fence(self) -> bool:
        """Beyond FENCE_RADIUS from home (0 = no fence): the fence failsafe, the pre-arm
        check and SYS_STATUS's fence health all read this."""
        fence = self.params["FENCE_RADIUS"]
        return fence > 0 and self.home_distance_m > fence

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        head = self._plan[0] if self._plan else None
        if isinstance(head, _Descend):
            return LandedState.LANDING
        if isinstance(head, _Goto) and head.takeoff:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    @property
    def mission_state(self) -> MissionState:
        if len(self.mission) <= 1:
            return MissionState.NO_MISSION
        if self._mission_complete:
            return MissionState.COMPLETE
        if not self._mission_started:
            return MissionState.NOT_STARTED
        return MissionState.ACTIVE if self.mode == CopterMode.AUTO else MissionState.PAUSED

    def arm(self) -> bool:
        """Arm on the ground once the pre-arm checks pass (a failing one is said in a
        "PreArm: ..." text, as ArduCopter says it); arming in AUTO starts the mission, as
        ArduPilot's auto-takeoff."""
        if not self.landed:
            return self.armed
        why = self.prearm_failure()
        if why is not None:
            self.events.append(Event("text", f"PreArm: {why}"))
            return False
        self.armed = True
        if self.mode == CopterMode.AUTO:
            self._resume_mission()
        return True

    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm (None: it may), unless ARMING_CHECK is 0."""
        if self.params["ARMING_CHECK"] == 0:
            return None
        if self.battery_low:
            return (f"Battery {self.battery.remaining_pct:.0f}% at or below failsafe "
                    f"{self.params['FS_BATT_PCT']:g}%")
        if self.outside_fence:
            return (f"Vehicle outside fence ({self.home_distance_m:.0f} m > "
                    f"{self.params['FENCE_RADIUS']:g} m)")
        return None

    def disarm(self, force: bool = False) -> bool:
        if not self.landed and not force:
            return False
        self.armed = False
        self._clear_plan()
        return True

    def takeoff(self, altitude: float) -> bool:
        """GUIDED takeoff to `altitude` m above home (TKOFF_ALT when not positive)."""
        if not (self.armed and self.landed and self.mode == CopterMode.GUIDED):
            return False
        alt = altitude if altitude > 0 else self.params["TKOFF_ALT"]
        self._set_plan([_Goto(None, None, alt, takeoff=True)])
        return True

    def set_mode(self, mode: CopterMode) -> bool:
        if mode == CopterMode.AUTO and len(self.mission) <= 1:
            return False
        self.mode = mode
        self._clear_plan()
        self.events.append(Event("mode", mode))
        if mode == CopterMode.AUTO:
            if self.armed:
                self._resume_mission()
        elif mode == CopterMode.RTL:
            self._set_plan(self._rtl_plan())
        elif mode == CopterMode.LAND:
            self._set_plan([_Descend()])
        return True

    def start_mission(self, first_item: int = 0) -> bool:
        """MAV_CMD_MISSION_START: fly the mission in AUTO from `first_item` (0: resume)."""
        if not self.armed or len(self.mission) <= 1 or first_item >= len(self.mission):
            return False
        if first_item > 0:
            self._set_current(first_item)
        return self.set_mode(CopterMode.AUTO)

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: make `seq` the next item (and fly to it at once in AUTO)."""
        if not 0 <= seq < len(self.mission):
            return False
        self._set_current(max(seq, 1) if len(self.mission) > 1 else seq)
        self._mission_complete = False
        if self.mode == CopterMode.AUTO and self.armed:
            self._load_item(self.current_seq)
        return True

    def reposition(self, lat: float, lon: float, alt_rel: float) -> bool:
        """MAV_CMD_DO_REPOSITION in GUIDED: fly to a point and hold there."""
        if self.mode != CopterMode.GUIDED or self.landed or not self.armed:
            return False
        east, north, _ = self.frame.to_enu(lat, lon, self.frame.alt0)
        self._set_plan([_Goto(east, north, alt_rel)])
        return True

    def guided_setpoint(self, position: tuple[float, float, float] | None,
                        velocity: tuple[float, float, float] | None) -> bool:
        """SET_POSITION_TARGET_* in GUIDED (`vehicles_sim.setpoints`): fly to `position`
        (ENU above home) and hold, or at `velocity` for `GUIDED_TIMEOUT_S`."""
        if self.mode != CopterMode.GUIDED or self.landed or not self.armed:
            return False
        if position is not None:
            east, north, up = position
            if (math.hypot(east, north) > MAX_SETPOINT_RANGE_M
                    or not 0.0 <= up <= MAX_ALT_M):
                return False
            self._set_plan([_Goto(east, north, up)])
        elif velocity is not None:
            self._set_plan([_Velocity(*velocity, GUIDED_TIMEOUT_S)])
        else:
            return False
        return True

    def set_speed(self, speed: float) -> bool:
        if not 0.0 < speed <= 30.0:
            return False
        self.speed_override = speed
        return True

    def replace_mission(self, items: list[mi.MissionItem]) -> None:
        """A completed upload (or a clear, with no items): current goes back to item 1."""
        self.mission = list(items)
        self._mission_started = False
        self._mission_complete = False
        self._set_current(1 if len(items) > 1 else 0)
        if self.mode == CopterMode.AUTO:
            self._clear_plan()
            if self.armed and len(items) > 1:
                self._resume_mission()

    def trigger_failsafe(self, reason: str) -> bool:
        """Return to launch because of `reason` (battery, gcs, fence) unless already going."""
        if self.landed or not self.armed or self.mode in (CopterMode.RTL, CopterMode.LAND):
            return False
        self.failsafe = reason
        self.events.append(Event("text", f"Failsafe: {reason}, returning to launch"))
        return self.set_mode(CopterMode.RTL)

    def advance(self, dt: float) -> None:
        """Fly `dt` simulated seconds: follow the plan, drain the battery, check failsafes."""
        self.battery.capacity_wh = self.params["BATT_CAP_WH"]
        remaining = dt
        while remaining > 1e-9:
            if not self.armed or (self.landed and not self._plan):
                self.velocity = (0.0, 0.0, 0.0)
                break
            if not self._plan:
                self.velocity = (0.0, 0.0, 0.0)
                self.battery.drain(flight_power(0.0, self.rotor), remaining)
                self._check_failsafes()
                break
            remaining -= self._step(self._plan[0], remaining)
            self._check_failsafes()
        self.sim_time += dt

    def _step(self, action: _Action, dt: float) -> float:
        """Run the head action for up to `dt`; return the simulated time it used."""
        if isinstance(action, _Reached):
            self.events.append(Event("reached", action.seq))
            self._pop()
            return 0.0
        if isinstance(action, _Hold):
            used = min(dt, action.seconds)
            action.seconds -= used
            self.velocity = (0.0, 0.0, 0.0)
            self.battery.drain(flight_power(0.0, self.rotor), used)
            if action.seconds <= 1e-9:
                self._pop()
            return used
        if isinstance(action, _Velocity):
            return self._fly_velocity(action, dt)
        if isinstance(action, _Descend):
            target: Vec3 = (self.position[0], self.position[1], 0.0)
            radius = 0.0
        else:
            east = self.position[0] if action.east is None else action.east
            north = self.position[1] if action.north is None else action.north
            target, radius = (east, north, action.up), action.radius
        step = move_toward(self.position, target, dt, self.limits, radius)
        self.distance_m += math.dist(self.position, step.position)
        if step.elapsed > 0:
            self.landed = False
        self.battery.drain(flight_power(step.horizontal_speed, self.rotor), step.elapsed)
        self.position, self.velocity = step.position, step.velocity
        if step.arrived:
            self.velocity = (0.0, 0.0, 0.0)
            if isinstance(action, _Descend):
                self.landed = True
                self.armed = False
                self.events.append(Event("text", "Landed, disarmed"))
            self._pop()
        return step.elapsed

    def _fly_velocity(self, action: _Velocity, dt: float) -> float:
        used = min(dt, action.seconds)
        lim = self.limits
        horizontal = math.hypot(action.east, action.north)
        scale = min(1.0, lim.speed / horizontal) if horizontal > 0 else 0.0
        ve, vn = action.east * scale, action.north * scale
        vu = min(max(action.up, -lim.descent), lim.climb)
        x, y, z = self.position
        up = max(z + vu * used, 0.0)  # velocity control does not land: it stops at the ground
        new = (x + ve * used, y + vn * used, up)
        self.distance_m += math.dist(self.position, new)
        self.battery.drain(flight_power(math.hypot(ve, vn), self.rotor), used)
        self.position, self.velocity = new, (ve, vn, (up - z) / used if used > 0 else 0.0)
        action.seconds -= used
        if action.seconds <= 1e-9:
            self.velocity = (0.0, 0.0, 0.0)
            self._pop()
        return used

    def _check_failsafes(self) -> None:
        if self.landed or not self.armed:
            return
        if self.battery_low:
            self.trigger_failsafe("battery")
        if self.outside_fence:
            self.trigger_failsafe("fence")

    def _rtl_plan(self) -> list[_Action]:
        if self.landed:
            return []
        alt = max(self.position[2], self.params["RTL_ALT_M"])
        return [_Goto(None, None, alt), _Goto(0.0, 0.0, alt), _Descend()]

    def _set_plan(self, plan: list[_Action], item: int | None = None) -> None:
        self._plan = plan
        self._plan_item = item

    def _clear_plan(self) -> None:
        self._set_plan([])

    def _pop(self) -> None:
        self._plan.pop(0)
        if not self._plan and self._plan_item is not None:
            self._item_done(self._plan_item)

    def _set_current(self, seq: int) -> None:
        self.current_seq = seq
        self.events.append(Event("current", seq))

    def _resume_mission(self) -> None:
        if self._mission_complete or self.current_seq < 1:
            self._mission_complete = False
            self._set_current(1)
        self._mission_started = True
        self._load_item(self.current_seq)

    def _item_done(self, seq: int) -> None:
        self._plan_item = None
        if seq + 1 < len(self.mission):
            self._set_current(seq + 1)
            if self.mode == CopterMode.AUTO and self.armed:
                self._load_item(seq + 1)
        else:
            self._mission_complete = True
            self.events.append(Event("text", "Mission complete"))
            self.events.append(Event("current", seq))

    def _load_item(self, seq: int) -> None:
        """Turn mission item `seq` into a plan; zero-time items finish at once."""
        item = self.mission[seq]
        plan = self._item_plan(item)
        self._set_plan(plan, seq)
        if not plan:
            self._item_done(seq)

    def _item_plan(self, item: mi.MissionItem) -> list[_Action]:
        here_up = self.position[2]
        home_alt = self.frame.alt0
        if item.command == mi.DO_CHANGE_SPEED:
            if item.param2 > 0:
                self.set_speed(item.param2)
            return []
        if item.command not in mi.FLOWN_NAV_COMMANDS:
            return []
        if item.command == mi.NAV_RETURN_TO_LAUNCH:
            return [*self._rtl_plan()[:2], _Reached(item.seq), _Descend()]
        alt = mi.relative_alt(item, home_alt)
        if item.command == mi.NAV_TAKEOFF:
            return [_Goto(None, None, max(alt, here_up), takeoff=self.landed),
                    _Reached(item.seq)]
        east = north = None
        if item.has_position:
            east, north, _ = self.frame.to_enu(item.lat, item.lon, home_alt)
        if item.command == mi.NAV_LAND:
            return [_Goto(east, north, here_up), _Descend(), _Reached(item.seq)]
        radius = self.params["WP_RADIUS"]
        if item.command == mi.NAV_WAYPOINT and item.param2 > 0:
            radius = item.param2
        plan: list[_Action] = [_Goto(east, north, alt, radius), _Reached(item.seq)]
        if item.param1 > 0:
            plan.append(_Hold(item.param1))
        return plan
