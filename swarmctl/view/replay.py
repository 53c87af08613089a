"""`swarmctl view REPORT_DIR`: a finished run replayed from the files `swarmctl run` wrote.

`flight.tlog` holds every MAVLink packet the ground heard with its wall receive time, so
feeding it to fresh `VehicleState`s at its own pace rebuilds what the ground saw live.
`mission.plan` gives home and the leader's items as uploaded (less the home slot), so each
vehicle's flown items and target seqs; `plan.json` the route; `report.json` each vehicle's
formation offset, outcome and the DNN stage's task records. What the files do not date is
shown when its moment is known: a target's DNN tasks once the leader reaches it (with their
final figures), the outcomes once the log ends.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from swarmctl.errors import UserError
from swarmctl.flight.controller import VehicleOutcome
from swarmctl.flight.state import VehicleState
from swarmctl.mission.items import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MissionItem
from swarmctl.mission.plan_files import read_qgc_plan
from swarmctl.mission.route import Route, Stop
from swarmctl.mission.upload import UploadPlan
from swarmctl.view.snapshot import RunState, snapshot

AUTOPILOT = 1
"""MAV_COMP_ID_AUTOPILOT1: the controller hears only the vehicles' autopilots."""


@dataclass(frozen=True)
class RunFiles:
    """What a run's directory says, read once."""

    route: Route
    plans: tuple[UploadPlan, ...]
    origin: tuple[float, float, float]
    report: dict[str, Any]
    packets: tuple[tuple[float, Any], ...]
    """(unix receive time, message) of every autopilot packet in the tlog, in order."""


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None


def _plans(directory: Path, route: Route, report: dict[str, Any]
           ) -> tuple[tuple[UploadPlan, ...], tuple[float, float, float]]:
    """Every vehicle's upload layout: the leader's items from `mission.plan` (the followers
    fly the same items at their offsets, so the same seqs), home slot in front."""
    plan = read_qgc_plan(directory / "mission.plan")
    if plan.home is None:
        raise UserError(f"{directory / 'mission.plan'}: no planned home")
    home = MissionItem(seq=0, command=MAV_CMD_NAV_WAYPOINT, frame=MAV_FRAME_GLOBAL, current=1)
    items = (home, *(replace(it, seq=it.seq + 1) for it in plan.items))
    wp_seqs = [it.seq for it in items[1:] if it.command == MAV_CMD_NAV_WAYPOINT]
    if len(wp_seqs) != len(route.stops):
        raise UserError(f"{directory}: mission.plan has {len(wp_seqs)} waypoints, plan.json "
                        f"{len(route.stops)} stops")
    targets = tuple((seq, stop.id) for seq, stop in zip(wp_seqs, route.stops, strict=True))
    plans = []
    for sysid, row in sorted(report["vehicles"].items(), key=lambda kv: int(kv[0])):
        east, north = row["formation_offset_m"]
        plans.append(UploadPlan(int(sysid), items, targets, east, north, tuple(
            (seq, stop.east_m + east, stop.north_m + north)
            for seq, stop in zip(wp_seqs, route.stops, strict=True))))
    return tuple(plans), (plan.home.lat, plan.home.lon, plan.home.alt_m)


def _packets(path: Path) -> tuple[tuple[float, Any], ...]:
    try:
        log = mavutil.mavlink_connection(str(path))
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    packets = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA" and msg.get_srcComponent() == AUTOPILOT:
            packets.append((float(msg._timestamp), msg))
    return tuple(packets)


def read_run(directory: Path) -> RunFiles:
    """The run in `directory` (report.json, plan.json, mission.plan, flight.tlog)."""
    report = _read_json(directory / "report.json")
    plan = _read_json(directory / "plan.json")
    stops = tuple(Stop(s["id"], s["east_m"], s["north_m"], s["task_gb"], s["hover_s"])
                  for s in plan["stops"])
    route = Route(plan["mission"], plan["method"], plan["seed"], stops, (), plan["cost"],
                  plan["distance_m"])
    plans, origin = _plans(directory, route, report)
    return RunFiles(route, plans, origin, report, _packets(directory / "flight.tlog"))


class Replay:
    """The run at `rate` times its own wall pace from the first packet; a snapshot source."""

    def __init__(self, files: RunFiles, rate: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        self.files, self.rate, self.clock = files, rate, clock
        self.states = self._fresh_states()
        self._next = 0
        self._t0: float | None = None
        self.start_sim_s = self._start_sim_s()

    def _fresh_states(self) -> dict[int, VehicleState]:
        interrupted = bool(self.files.report["interrupted"])
        states = {}
        for p in self.files.plans:
            state = VehicleState(p.sysid, self.files.origin, p.flown_seqs,
                                 {seq: (e, n) for seq, e, n in p.waypoints})
            state.started = True
            state.rtl_commanded = interrupted  # a Ctrl-C's return home is no failsafe
            states[p.sysid] = state
        return states

    def _start_sim_s(self) -> float | None:
        """The leader's clock at the report's time 0: its first reached target's simulated
        time, less the report's `reached_s` for it (the whole log is fed once for that)."""
        self._feed(float("inf"))
        leader = self.states[self.files.plans[0].sysid]
        seqs = dict((t, s) for s, t in self.files.plans[0].target_seqs)
        start = next((leader.reached[seqs[t["id"]]].sim_s - t["reached_s"]
                      for t in self.files.report["targets"]
                      if t["reached_s"] is not None and seqs[t["id"]] in leader.reached), None)
        self.states, self._next = self._fresh_states(), 0
        return start

    def _feed(self, until: float) -> None:
        packets = self.files.packets
        while self._next < len(packets) and packets[self._next][0] <= until:
            at, msg = packets[self._next]
            state = self.states.get(msg.get_srcSystem())
            if state is not None:
                state.feed(msg, at)
            self._next += 1

    @property
    def ended(self) -> bool:
        return self._next >= len(self.files.packets)

    def __call__(self) -> dict[str, Any] | None:
        packets = self.files.packets
        if not packets:
            return None
        if self._t0 is None:
            self._t0 = self.clock()
        now = packets[0][0] + (self.clock() - self._t0) * self.rate
        self._feed(now)
        report = self.files.report
        outcomes = {int(s): VehicleOutcome(int(s), row["status"], row["reason"])
                    for s, row in report["vehicles"].items()} if self.ended else {}
        run = RunState(report["mission"], self.files.route, self.files.plans, self.states,
                       outcomes, self.start_sim_s)
        return snapshot(run, self._dnn_so_far(now), min(now, packets[-1][0]), self.ended)

    def _dnn_so_far(self, now: float) -> dict[str, Any] | None:
        """The report's DNN object as far as the replay has come: the tasks of the targets
        the leader has reached, the bus events before `now`."""
        dnn = self.files.report.get("dnn")
        if dnn is None or self.ended:
            return dnn
        lead = self.files.plans[0]
        reached = {lead.target_at(seq) for seq in self.states[lead.sysid].reached}
        return {**dnn, "per_task": [r for r in dnn["per_task"] if r["target"] in reached],
                "vehicle_events": [e for e in dnn["vehicle_events"] if e["at"] <= now]}
