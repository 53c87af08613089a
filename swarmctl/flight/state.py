"""What the ground station knows of each vehicle, built only from received MAVLink (pure).

Fed with pymavlink messages and their wall receive time, it keeps per sysid: mode, armed,
the ground track in the mission's east/north frame, battery, mission progress with the
simulated time of every item reached, and failsafes. The report is computed from this alone,
so it holds for vehicles we did not start (`--attach`) and agrees with the tlog.

The horizontal distance flown is the `Odometer`'s: position samples joined along the
uploaded plan's legs, so it stays right when corner messages are lost.

Take-off and landing are dated by the position samples: take-off at the last sample on the
ground before the first in the air, landing at the first on the ground after (so to within
one sample, 1/20 s of wall time); heartbeats, at 1 Hz, would be 100 s late at speed-up 100.
Simulated time comes from the vehicles' time_boot_ms stamps; a message without a stamp
(MISSION_ITEM_REACHED) is dated by extrapolating the latest stamp at the observed rate of
simulated over wall time. Under packet loss a lost MISSION_ITEM_REACHED is recovered from
MISSION_CURRENT: once the vehicle works on item c, every flown item before c was reached.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.odometer import Odometer
from swarmctl.mission.geo import geodetic_to_enu

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MISSION_STATE_COMPLETE = 5
COPTER_MODES = mavutil.mode_mapping_bynumber(mavlink.MAV_TYPE_QUADROTOR)
RTL_MODE = 6
HDG_UNKNOWN = 65535
"""GLOBAL_POSITION_INT.hdg when the sender does not know its heading."""
GROUND_M = 0.3
"""Below this height above home a vehicle counts as on the ground."""
MIN_RATE_WINDOW_S = 0.2
STAMP_WINDOW = 40
"""Recent vehicle-stamped messages (about 2 s at 20 Hz) that `sim_now` extrapolates from."""
"""Wall seconds of stamps needed before the sim/wall rate is estimated from them."""


@dataclass(frozen=True)
class Reached:
    """Item `seq` of vehicle `sysid` was reached at simulated time `sim_s`."""

    sysid: int
    seq: int
    sim_s: float
    inferred: bool = False
    """True when recovered from MISSION_CURRENT because MISSION_ITEM_REACHED was lost."""


@dataclass(frozen=True)
class TrackPoint:
    sim_s: float
    east_m: float
    north_m: float
    up_m: float


@dataclass
class VehicleState:
    """One vehicle as seen from the ground; `flown_seqs` are the items that report reaching."""

    sysid: int
    origin: tuple[float, float, float]
    flown_seqs: tuple[int, ...] = ()
    waypoints: dict[int, tuple[float, float]] = field(default_factory=dict)
    mode: str = "?"
    custom_mode: int = -1
    armed: bool = False
    battery_pct: float | None = None
    gps_fix: int | None = None
    """GPS_RAW_INT.fix_type, last heard."""
    energy_j: float | None = None
    heading_deg: float | None = None
    """GLOBAL_POSITION_INT.hdg, last heard (None until one carries it: 65535 is unknown)."""
    current_seq: int = 0
    mission_complete: bool = False
    reached: dict[int, Reached] = field(default_factory=dict)
    track: list[TrackPoint] = field(default_factory=list)
    battery_track: list[tuple[float, float]] = field(default_factory=list)
    """(simulated s, remaining %) of each SYS_STATUS once the clock is known: flight.png's
    battery panel."""
    ground_distance_m: float = 0.0
    failsafe: str | None = None
    took_off_s: float | None = None
    landed_s: float | None = None
    landed_wall: float | None = None
    battery_wall: float | None = None
    """Wall receive time of the latest BATTERY_STATUS (the report waits for one after landing)."""
    current_wall: float | None = None
    """Wall receive time of the latest MISSION_CURRENT: one after landing has shown every
    item the vehicle reached, even when their MISSION_ITEM_REACHED were lost."""
    last_heard_wall: float | None = None
    started: bool = False
    """Set by the controller once the mission was started; progress counts from then on."""
    rtl_commanded: bool = False
    """Set by the controller when it sends the vehicle home itself (not a failsafe)."""
    _on_ground_s: float | None = None
    _first_stamp: tuple[float, float] | None = None
    _recent_stamps: deque[tuple[float, float]] = field(
        default_factory=lambda: deque(maxlen=STAMP_WINDOW))
    _speedup: float | None = None
    _odometer: Odometer | None = None

    @property
    def items_reached(self) -> int:
        return len(self.reached)

    @property
    def battery_read_after_landing(self) -> bool:
        return self._after_landing(self.battery_wall)

    @property
    def progress_read_after_landing(self) -> bool:
        return self._after_landing(self.current_wall)

    def _after_landing(self, wall: float | None) -> bool:
        return self.landed_wall is not None and wall is not None and wall > self.landed_wall

    @property
    def position(self) -> TrackPoint | None:
        return self.track[-1] if self.track else None

    @property
    def clock_known(self) -> bool:
        """Stamps have been heard long enough (MIN_RATE_WINDOW_S) to know the clock's rate."""
        return self._speedup is not None

    def sim_now(self, wall: float) -> float | None:
        """Simulated time at wall time `wall`, extrapolated from the recent stamps.

        A packet is only ever read late (a busy loop leaves it in the socket buffer), never
        early, so each stamp's (sim, wall) pair under-reads the clock by its delay; the
        least-delayed recent one (the largest extrapolation) is the best estimate.
        """
        if not self._recent_stamps:
            return None
        rate = self._speedup or 1.0
        return max(sim + max(0.0, wall - at) * rate for sim, at in self._recent_stamps)

    def feed(self, msg: mavlink.MAVLink_message, wall: float) -> list[Reached]:
        """Update from one message; return the items it shows reached (in order)."""
        self.last_heard_wall = wall
        kind = msg.get_type()
        stamp = getattr(msg, "time_boot_ms", None)
        if stamp is not None and kind in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            self._stamp(stamp / 1000.0, wall)
        if kind == "HEARTBEAT":
            self._heartbeat(msg, wall)
        elif kind == "GLOBAL_POSITION_INT":
            self._position(msg)
        elif kind == "GPS_RAW_INT":
            self.gps_fix = int(msg.fix_type)
        elif kind == "SYS_STATUS" and msg.battery_remaining >= 0:
            self.battery_pct = float(msg.battery_remaining)
            if (sim := self.sim_now(wall)) is not None:
                self.battery_track.append((sim, self.battery_pct))
        elif kind == "BATTERY_STATUS" and msg.energy_consumed >= 0:
            self.energy_j = msg.energy_consumed * 100.0
            self.battery_wall = wall
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            if "failsafe" in text.lower() and self.failsafe is None:
                self.failsafe = text.rstrip("\x00").strip()
        elif kind == "MISSION_ITEM_REACHED":
            return self._reach(msg.seq, wall, inferred=False)
        elif kind == "MISSION_CURRENT":
            return self._current(msg, wall)
        return []

    def _stamp(self, sim: float, wall: float) -> None:
        if self._first_stamp is None or sim < self._first_stamp[0]:
            self._first_stamp = (sim, wall)
        first_sim, first_wall = self._first_stamp
        if wall - first_wall >= MIN_RATE_WINDOW_S and sim > first_sim:
            self._speedup = (sim - first_sim) / (wall - first_wall)
        self._recent_stamps.append((sim, wall))

    def _heartbeat(self, msg: mavlink.MAVLink_message, wall: float) -> None:
        self.custom_mode = msg.custom_mode
        self.mode = COPTER_MODES.get(msg.custom_mode, str(msg.custom_mode))
        armed = bool(msg.base_mode & ARMED)
        if self.armed and not armed:
            self._landed(wall)
        self.armed = armed
        if (self.started and armed and msg.custom_mode == RTL_MODE and self.failsafe is None
                and not self.rtl_commanded and not self._on_last_item()):
            self.failsafe = f"RTL at item {self.current_seq} that was not commanded"

    def _landed(self, wall: float) -> None:
        """A disarm after take-off: landed now, unless a position sample showed it first."""
        if self.started and self.took_off_s is not None and self.landed_s is None:
            self.landed_s, self.landed_wall = self.sim_now(wall), wall

    def _on_last_item(self) -> bool:
        return bool(self.flown_seqs) and self.current_seq >= self.flown_seqs[-1]

    def _position(self, msg: mavlink.MAVLink_message) -> None:
        lat0, lon0, alt0 = self.origin
        e, n, _ = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, alt0, lat0, lon0, alt0)
        sim, up = msg.time_boot_ms / 1000.0, msg.relative_alt / 1000.0
        self.track.append(TrackPoint(sim, e, n, up))
        if msg.hdg != HDG_UNKNOWN:
            self.heading_deg = msg.hdg / 100.0
        if self._odometer is None:  # first heard on the ground, where it will return to
            self._odometer = Odometer((e, n), [self.waypoints[s] for s in sorted(self.waypoints)])
        if self.started:
            self.ground_distance_m = self._odometer.add(e, n)
        if self.took_off_s is None:
            if up <= GROUND_M:
                self._on_ground_s = sim
            elif self.started:
                self.took_off_s = self._on_ground_s if self._on_ground_s is not None else sim
        elif self.landed_s is None and up <= GROUND_M:
            self.landed_s, self.landed_wall = sim, self.last_heard_wall

    def _reach(self, seq: int, wall: float, inferred: bool) -> list[Reached]:
        """Mark `seq` reached, and first every flown item before it that was not yet."""
        if not self.started or seq in self.reached or seq not in self.flown_seqs:
            return []
        before = [s for s in self.flown_seqs if s < seq and s not in self.reached]
        return [*(self._mark(s, wall, True) for s in before), self._mark(seq, wall, inferred)]

    def _mark(self, seq: int, wall: float, inferred: bool) -> Reached:
        """Record the event. A waypoint reported in order joins the drawn track (its exact
        corner); an inferred one arrives behind later positions, so it stays out."""
        r = Reached(self.sysid, seq, self.sim_now(wall) or 0.0, inferred)
        self.reached[seq] = r
        if seq in self.waypoints and not inferred:
            e, n = self.waypoints[seq]
            self.track.append(TrackPoint(r.sim_s, e, n, self.track[-1].up_m if self.track else 0.0))
        return r

    def _current(self, msg: mavlink.MAVLink_message, wall: float) -> list[Reached]:
        if not self.started:
            return []
        self.current_wall = wall
        self.current_seq = msg.seq
        complete = getattr(msg, "mission_state", 0) == MISSION_STATE_COMPLETE
        self.mission_complete = self.mission_complete or complete
        if complete and self.flown_seqs:
            return self._reach(self.flown_seqs[-1], wall, inferred=True)
        missed = [s for s in self.flown_seqs if s < msg.seq and s not in self.reached]
        return self._reach(missed[-1], wall, inferred=True) if missed else []
