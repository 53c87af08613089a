"""The simulated multicopter: modes, mission execution, energy and failsafes, with no I/O.

`VehicleModel.advance(dt)` flies the vehicle forward in simulated time; commands are plain
method calls that return whether they were accepted; what a ground station should hear about
(item reached, current item, mode changes, messages) is queued as `Event`s for the MAVLink
endpoint to send. Each activity (a mission item, RTL, a landing) is a short plan of primitive
actions, so a step of any length is flown exactly (see `kinematics`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import IntEnum

from policies.system_model import RotorcraftParams
from vehicles_sim import mission as mi
from vehicles_sim.clock import seconds_until
from vehicles_sim.energy import Battery, flight_power
from vehicles_sim.fence import DO_FENCE_ENABLE, Fence, Zones, fence_names, zones_from_items
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.kinematics import Limits, Vec3, move_toward
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import (
    AUTO_ALLOW_ARMING,
    AUTO_TAKEOFF_WITHOUT_THROTTLE,
    FENCE_ALT_MAX_BIT,
    FENCE_CIRCLE_BIT,
    FENCE_POLYGON_BIT,
    MAH_TO_WH,
    Params,
    battery_pct,
)
from vehicles_sim.rally import return_target
from vehicles_sim.yaw import Turn, course_deg, start_turn, turn_for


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
    """Something the ground station should be told: kind is current/reached/mode/text/home."""

    kind: str
    value: int | str | None
    """The item's seq (current, reached), the CopterMode (mode), the text, or None (home)."""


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
FAILSAFE_ACTIONS = (None, CopterMode.LAND, CopterMode.RTL)
"""BATT_FS_LOW_ACT's values 0, 1, 2."""
FENCE_GIVE_UP_M = 100.0
"""ArduCopter's AC_FENCE_GIVE_UP_DISTANCE: a breach this far past the fence lands, not RTLs."""
MAX_ALT_M = 10_000.0
"""Highest altitude above home a command or setpoint may ask for (ArduPilot's fences are far
below)."""
EKF_ORIGIN_MAX_DIST_M = 50_000.0
"""ArduCopter refuses a home further than this from its EKF origin (here the first home)."""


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
    fence_items: list[mi.MissionItem] = field(default_factory=list)
    rally_items: list[mi.MissionItem] = field(default_factory=list)
    fence_breach_count: int = 0
    fence_breach_time: float = 0.0
    """Sim time of the latest breach that began with no fence breached (FENCE_STATUS)."""
    current_seq: int = 0
    sim_time: float = 0.0
    distance_m: float = 0.0
    failsafe: str | None = None
    speed_override: float | None = None
    heading_deg: float = 0.0
    """Yaw, degrees clockwise from north: the course while flying horizontally, else the last
    course or where a CONDITION_YAW turned it."""
    utc_at_boot: float = field(default_factory=time.time)
    """Unix time at sim_time 0: the vehicle's UTC clock runs with simulated time, as SITL's."""
    origin: LocalFrame = field(init=False)
    """The first home, ArduPilot's EKF origin: the ground is flat at its altitude, and a new
    home must lie within EKF_ORIGIN_MAX_DIST_M of it."""
    battery: Battery = field(init=False)
    events: list[Event] = field(default_factory=list)
    _plan: list[_Action] = field(default_factory=list)
    _plan_item: int | None = None
    _mission_started: bool = False
    _mission_complete: bool = False
    _zones: Zones = field(default_factory=Zones)
    _rally_points: list[Vec3] = field(default_factory=list)
    _fence_breached: int = 0
    _turn: Turn | None = None
    """A CONDITION_YAW turn under way, beside the plan, while not moving horizontally."""

    def __post_init__(self) -> None:
        self.battery = Battery(self.capacity_wh)
        self.origin = self.frame

    @property
    def limits(self) -> Limits:
        speed = self.speed_override or self.params.si("WPNAV_SPEED")
        return Limits(speed, self.params.si("WPNAV_SPEED_UP"), self.params.si("WPNAV_SPEED_DN"))

    @property
    def capacity_wh(self) -> float:
        return self.params["BATT_CAPACITY"] * MAH_TO_WH

    @property
    def low_battery_pct(self) -> float:
        """The low-battery failsafe level as a % of the pack (0: no failsafe)."""
        return battery_pct(self.params["BATT_LOW_MAH"], self.params["BATT_CAPACITY"])

    @property
    def energy_j(self) -> float:
        return self.battery.used_j

    @property
    def home_distance_m(self) -> float:
        return math.hypot(self.position[0], self.position[1])

    @property
    def ground_up(self) -> float:
        """The ground's height in the home frame (0 until a home is set off the ground)."""
        return self.origin.alt0 - self.frame.alt0

    @property
    def utc_s(self) -> float:
        """The vehicle's UTC clock, Unix seconds."""
        return self.utc_at_boot + self.sim_time

    @property
    def battery_low(self) -> bool:
        """At or below the failsafe level BATT_LOW_MAH (0 = failsafe off): the battery
        failsafe, the pre-arm check and BATTERY_STATUS's LOW all read this."""
        low = self.low_battery_pct
        return low > 0 and self.battery.remaining_pct <= low

    @property
    def fences_present(self) -> int:
        """FENCE_TYPE's bits with something to enforce (the polygon bit only with zones
        uploaded), ArduCopter's AC_Fence::present(): SYS_STATUS's GEOFENCE present bit."""
        zones = 0 if self._zones.empty else FENCE_POLYGON_BIT
        return int(self.params["FENCE_TYPE"]) & (FENCE_ALT_MAX_BIT | FENCE_CIRCLE_BIT | zones)

    @property
    def fence_on(self) -> bool:
        """FENCE_ENABLE with a fence present: the fences are enforced."""
        return self.params["FENCE_ENABLE"] == 1 and self.fences_present != 0

    @property
    def fence(self) -> Fence:
        """The fences in force now (none while FENCE_ENABLE is 0)."""
        kinds = self.fences_present if self.params["FENCE_ENABLE"] == 1 else 0
        p = self.params
        return Fence(kinds, p["FENCE_RADIUS"], p["FENCE_ALT_MAX"], self._zones)

    @property
    def fence_breaches(self) -> int:
        """The FENCE_TYPE bits of the enabled fences the vehicle is past now."""
        return sum(self.fence.breaches(self.position))

    @property
    def outside_fence(self) -> bool:
        """Past an enabled fence: the fence failsafe, the pre-arm check, SYS_STATUS's fence
        health and FENCE_STATUS all read this."""
        return self.fence_breaches != 0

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
        "PreArm: ..." text, as ArduCopter says it). As on ArduCopter, AUTO is not an arming
        mode unless AUTO_OPTIONS allows it, and an armed AUTO vehicle on the ground waits
        for MAV_CMD_MISSION_START unless AUTO_OPTIONS lets it take off by itself."""
        if not self.landed:
            return self.armed
        options = int(self.params["AUTO_OPTIONS"])
        if self.mode == CopterMode.AUTO and not options & AUTO_ALLOW_ARMING:
            self.events.append(Event("text", "Arm: Mode not armable"))
            return False
        why = self.prearm_failure()
        if why is not None:
            self.events.append(Event("text", f"PreArm: {why}"))
            return False
        self.armed = True
        if self.mode == CopterMode.AUTO and options & AUTO_TAKEOFF_WITHOUT_THROTTLE:
            self._resume_mission()
        return True

    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm (None: it may), unless ARMING_CHECK is 0."""
        if self.params["ARMING_CHECK"] == 0:
            return None
        if self.battery_low:
            return (f"Battery {self.battery.remaining_pct:.0f}% at or below failsafe "
                    f"{self.low_battery_pct:.0f}%")
        return self._fence_prearm_failure()

    def _fence_prearm_failure(self) -> str | None:
        """AC_Fence's pre-arm checks that apply here, in its words."""
        if self.params["FENCE_ENABLE"] != 1:
            return None
        if not self.fence_on:
            return "Fences enabled, but none selected"
        smallest = self._zones.smallest_inclusion_circle()
        if (int(self.params["FENCE_TYPE"]) & FENCE_POLYGON_BIT and smallest is not None
                and smallest < self.params["FENCE_MARGIN"]):
            return "Polygon fence margin is greater than inclusion circle radius"
        breached = self.fence_breaches
        return f"Vehicle breaching {fence_names(breached)}" if breached else None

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
        alt = altitude if altitude > 0 else self.params.si("PILOT_TKOFF_ALT")
        self._set_plan([_Goto(None, None, alt, takeoff=True)])
        return True

    def set_mode(self, mode: CopterMode) -> bool:
        if mode == CopterMode.AUTO and len(self.mission) <= 1:
            return False
        self.mode = mode
        self._clear_plan()
        self._turn = None  # the new mode steers the yaw its own way, as in ArduCopter
        self.events.append(Event("mode", mode))
        if mode == CopterMode.AUTO:
            takes_off = int(self.params["AUTO_OPTIONS"]) & AUTO_TAKEOFF_WITHOUT_THROTTLE
            if self.armed and (not self.landed or takes_off):
                self._resume_mission()
        elif mode == CopterMode.RTL:
            self._set_plan(self._rtl_plan())
        elif mode == CopterMode.LAND:
            self._set_plan([_Descend()])
        return True

    def start_mission(self, first_item: int = 0) -> bool:
        """MAV_CMD_MISSION_START: fly the mission in AUTO from `first_item` (0: start or
        resume); a ground station's start takes off from the ground, as on ArduCopter."""
        if not self.armed or len(self.mission) <= 1 or first_item >= len(self.mission):
            return False
        if self.mode != CopterMode.AUTO and not self.set_mode(CopterMode.AUTO):
            return False
        if first_item > 0:
            self._mission_complete = False
            self._set_current(first_item)
            self._resume_mission()
        elif self._plan_item is None:
            self._resume_mission()
        return True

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
        """MAV_CMD_DO_REPOSITION in GUIDED: fly to a point and hold there (not past the
        fence, as ArduCopter's GUIDED refuses such a destination)."""
        if self.mode != CopterMode.GUIDED or self.landed or not self.armed:
            return False
        east, north, _ = self.frame.to_enu(lat, lon, self.frame.alt0)
        if self.fence.breaches((east, north, alt_rel)):
            return False
        self._set_plan([_Goto(east, north, alt_rel)])
        return True

    def guided_setpoint(self, position: tuple[float, float, float] | None,
                        velocity: tuple[float, float, float] | None) -> bool:
        """SET_POSITION_TARGET_* in GUIDED (`vehicles_sim.setpoints`): fly to `position`
        (ENU above home) and hold, or at `velocity` for `GUIDED_TIMEOUT_S`. A position past
        the fence is refused, as ArduCopter's GUIDED checks each destination against it
        (without FENCE_MARGIN, which ArduCopter's avoidance uses; velocities are not checked)."""
        if self.mode != CopterMode.GUIDED or self.landed or not self.armed:
            return False
        if position is not None:
            east, north, up = position
            if (math.hypot(east, north) > MAX_SETPOINT_RANGE_M
                    or not 0.0 <= up <= MAX_ALT_M or self.fence.breaches(position)):
                return False
            self._set_plan([_Goto(east, north, up)])
        elif velocity is not None:
            self._set_plan([_Velocity(*velocity, GUIDED_TIMEOUT_S)])
        else:
            return False
        return True

    def set_home(self, location: tuple[float, float, float] | None = None) -> bool:
        """MAV_CMD_DO_SET_HOME: home at `location` (lat, lon, alt AMSL), or here when None.
        The vehicle stays where it is in lat/lon/alt: its position, the targets of what it is
        flying now, rally points and fence zones are re-expressed around the new home, whose
        frame every later plan (an RTL, the next item) uses. Refused, as on ArduCopter, more
        than EKF_ORIGIN_MAX_DIST_M from the EKF origin."""
        old = self.frame
        lat, lon, alt = old.to_geodetic(*self.position) if location is None else location
        east, north, _ = self.origin.to_enu(lat, lon, alt)
        if math.hypot(east, north) > EKF_ORIGIN_MAX_DIST_M:
            return False
        new = LocalFrame(lat, lon, alt)
        self.position = new.to_enu(*old.to_geodetic(*self.position))
        for action in self._plan:
            if isinstance(action, _Goto):
                _rebase(action, old, new)
        self.frame = new
        self.replace_fence(self.fence_items)
        self.replace_rally(self.rally_items)
        self.events.append(Event("home", None))
        return True

    def condition_yaw(self, angle: float, rate: float, direction: int, relative: bool) -> bool:
        """MAV_CMD_CONDITION_YAW as a command: in the air, in GUIDED or AUTO (the modes whose
        yaw ArduCopter steers itself; in the others the pilot has it)."""
        if self.landed or not self.armed or self.mode not in (CopterMode.GUIDED,
                                                              CopterMode.AUTO):
            return False
        self._turn = start_turn(self.heading_deg, angle, rate, direction, relative)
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

    def replace_fence(self, items: list[mi.MissionItem]) -> None:
        """A completed fence upload (checked by `vehicles_sim.fence`), or a clear."""
        self.fence_items = list(items)
        self._zones = zones_from_items(items, self.frame)

    def replace_rally(self, items: list[mi.MissionItem]) -> None:
        """A completed rally upload (relative altitudes, checked by `vehicles_sim.rally`)."""
        self.rally_items = list(items)
        self._rally_points = [(*self.frame.to_enu(item.lat, item.lon, self.frame.alt0)[:2],
                               item.z) for item in items]

    def fence_enable(self, action: int) -> bool:
        """MAV_CMD_DO_FENCE_ENABLE's action, as a command or a flown mission item: 0 sets
        FENCE_ENABLE 0, 1 sets it 1 (refused when no fence is present), 2 disables the floor
        fence, which is not modelled (nothing to do); others are refused. The fences that
        change are said as ArduCopter says them ("Max Alt and Circle fences enabled")."""
        if action == 2:
            return True
        if action not in (0, 1) or (action == 1 and not self.fences_present):
            return False
        before = self.fence.kinds
        self.params.set("FENCE_ENABLE", float(action))
        if not action:
            self._fence_breached = 0  # a disabled fence's breach is cleared, not announced
        changed = before ^ self.fence.kinds
        if changed:
            self.events.append(Event("text", f"{fence_names(changed)} "
                                             f"{'enabled' if action else 'disabled'}"))
        return True

    def trigger_failsafe(self, reason: str, action: CopterMode | None = CopterMode.RTL) -> bool:
        """Act on failsafe `reason` (battery, gcs, fence) once: RTL or LAND as `action`
        says, or only a warning when `action` is None; nothing when already going down."""
        if self.landed or not self.armed or self.mode in (CopterMode.RTL, CopterMode.LAND):
            return False
        if self.failsafe == reason and action is None:
            return False
        self.failsafe = reason
        if action is None:
            self.events.append(Event("text", f"Failsafe: {reason}"))
            return True
        doing = "returning to launch" if action == CopterMode.RTL else "landing"
        self.events.append(Event("text", f"Failsafe: {reason}, {doing}"))
        return self.set_mode(action)

    def advance(self, dt: float) -> None:
        """Fly `dt` simulated seconds: follow the plan, drain the battery, check failsafes."""
        self.battery.capacity_wh = self.capacity_wh
        remaining = dt
        while remaining > 1e-9:
            if not self.armed or (self.landed and not self._plan):
                self.velocity = (0.0, 0.0, 0.0)
                break
            if not self._plan:
                self.velocity = (0.0, 0.0, 0.0)
                self.battery.drain(flight_power(0.0, self.rotor), remaining)
                self._turn_for(remaining)
                self._check_failsafes()
                break
            used = self._step(self._plan[0], remaining)
            self._turn_for(used)
            remaining -= used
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
            if not self.landed:  # a NAV_DELAY before takeoff waits on the ground
                self.battery.drain(flight_power(0.0, self.rotor), used)
            if action.seconds <= 1e-9:
                self._pop()
            return used
        if isinstance(action, _Velocity):
            return self._fly_velocity(action, dt)
        if isinstance(action, _Descend):
            target: Vec3 = (self.position[0], self.position[1], self.ground_up)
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
        if step.horizontal_speed > 0:
            self._face(step.velocity)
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
        up = max(z + vu * used, self.ground_up)  # velocity control stops at the ground
        new = (x + ve * used, y + vn * used, up)
        self.distance_m += math.dist(self.position, new)
        self.battery.drain(flight_power(math.hypot(ve, vn), self.rotor), used)
        self.position, self.velocity = new, (ve, vn, (up - z) / used if used > 0 else 0.0)
        if ve or vn:
            self._face(self.velocity)
        action.seconds -= used
        if action.seconds <= 1e-9:
            self.velocity = (0.0, 0.0, 0.0)
            self._pop()
        return used

    def _face(self, velocity: Vec3) -> None:
        """Flying horizontally the vehicle faces its course (ArduCopter's default
        WP_YAW_BEHAVIOR, without the turn rate), which ends a CONDITION_YAW turn."""
        self.heading_deg = course_deg(velocity[0], velocity[1])
        self._turn = None

    def _turn_for(self, seconds: float) -> None:
        """Go on with a CONDITION_YAW turn for `seconds` (in the air only)."""
        if self._turn is None or self.landed or seconds <= 0.0:
            return
        self.heading_deg = turn_for(self._turn, self.heading_deg, seconds)
        if self._turn.left_deg == 0.0:
            self._turn = None

    def _check_failsafes(self) -> None:
        if self.landed or not self.armed:
            return
        if self.battery_low:
            action = FAILSAFE_ACTIONS[int(self.params["BATT_FS_LOW_ACT"])]
            self.trigger_failsafe("battery", action)
        self._check_fence()

    def _check_fence(self) -> None:
        """ArduCopter's fence_check: each fence newly breached is said and acted on once
        (FENCE_ACTION 1: RTL, or LAND when more than FENCE_GIVE_UP_M past it; a vehicle
        already in that mode stays in it, so a breach in RTL goes on home); the end of a
        breach is said too. A fence still breached does not act again."""
        past = self.fence.breaches(self.position)
        breached = sum(past)
        new = breached & ~self._fence_breached
        if not new:
            if self._fence_breached and not breached:
                self.events.append(Event("text", "Fence breach cleared"))
            self._fence_breached = breached
            return
        if not self._fence_breached:
            self.fence_breach_time = self.sim_time
        self.fence_breach_count += bin(new).count("1")
        self._fence_breached = breached
        self.events.append(Event("text", f"{fence_names(new)} breached"))
        if self.params["FENCE_ACTION"] == 0:
            return
        self.failsafe = "fence"
        beyond = max(distance for bit, distance in past.items() if bit & new)
        action = CopterMode.LAND if beyond > FENCE_GIVE_UP_M else CopterMode.RTL
        if self.mode != action:
            self.set_mode(action)

    def _rtl_plan(self) -> list[_Action]:
        """Climb to RTL_ALT (or stay higher), fly to home or the rally point ArduCopter
        would pick (`vehicles_sim.rally`, at least its altitude), land there."""
        if self.landed:
            return []
        east, north, rally_alt = return_target(self.position, self._rally_points)
        alt = max(self.position[2], self.params.si("RTL_ALT"), rally_alt)
        return [_Goto(None, None, alt), _Goto(east, north, alt), _Descend()]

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
        if item.command == DO_FENCE_ENABLE:
            if item.param1 in (0.0, 1.0, 2.0):
                self.fence_enable(int(item.param1))
            return []
        if item.command == mi.DO_SET_HOME:  # ArduCopter: param1 1, or no location, is here
            here = item.param1 == 1.0 or (item.x == 0 and item.y == 0 and item.z == 0.0)
            amsl = home_alt + mi.relative_alt(item, home_alt)
            self.set_home(None if here else (item.lat, item.lon, amsl))
            return []
        if item.command == mi.CONDITION_YAW:  # the mission goes on while the vehicle turns
            self._turn = start_turn(self.heading_deg, item.param1, item.param2,
                                    int(item.param3), item.param4 == 1.0)
            return []
        if item.command not in mi.FLOWN_NAV_COMMANDS:
            return []
        if item.command == mi.NAV_DELAY:  # ArduCopter: param1 > 0 s, else a UTC time of day
            delay = (item.param1 if item.param1 > 0.0
                     else seconds_until(self.utc_s, item.param2, item.param3, item.param4))
            self.events.append(Event("text", f"Delaying {int(delay)} sec"))
            return [_Hold(delay)] if delay > 0.0 else []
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
        if item.command in mi.LOITERS:  # ArduCopter: altitude 0 is the current altitude
            goto = _Goto(east, north, here_up if item.z == 0.0 else alt)
            if item.command == mi.NAV_LOITER_UNLIM:
                return [goto, _Hold(math.inf)]  # until the mode or the current item changes
            return [goto, _Hold(item.param1), _Reached(item.seq)]  # reached after the time
        radius = self.params.si("WPNAV_RADIUS")
        if item.command == mi.NAV_WAYPOINT and item.param2 > 0:
            radius = item.param2
        plan: list[_Action] = [_Goto(east, north, alt, radius), _Reached(item.seq)]
        if item.param1 > 0:
            plan.append(_Hold(item.param1))
        return plan


def _rebase(goto: _Goto, old: LocalFrame, new: LocalFrame) -> None:
    """Re-express `goto`'s target, from `old`'s frame in `new`'s, at the same lat/lon/alt."""
    if goto.east is None or goto.north is None:
        goto.up += old.alt0 - new.alt0
    else:
        goto.east, goto.north, goto.up = new.to_enu(*old.to_geodetic(goto.east, goto.north,
                                                                      goto.up))

