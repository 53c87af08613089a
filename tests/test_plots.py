"""route.png and flight.png read at a glance: direction, visit order, legend off the data,
markers that shrink with W; the flown tracks above the planned route, with altitude and
battery against time."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.text import Annotation

from swarmctl.flight.controller import FlightRecord
from swarmctl.flight.plot import flight_figure
from swarmctl.flight.state import TrackPoint, VehicleState
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import load_mission
from swarmctl.mission.route_plot import marker_area, marker_scale, route_figure
from swarmctl.mission.upload import upload_plan
from swarmctl.planner.routes import plan

ROOT = Path(__file__).resolve().parents[1]


def _overlaps(fig: Figure, a: Artist, b: Artist) -> bool:
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    return bool(a.get_window_extent(renderer).overlaps(b.get_window_extent(renderer)))


@pytest.mark.parametrize(("name", "targets"), [("demo.yaml", 6), ("paper-w50.yaml", 50)])
def test_route_shows_direction_order_and_keeps_the_legend_off_the_data(
        name: str, targets: int) -> None:
    route = plan(load_mission(ROOT / "missions" / name), "greedy")
    fig = route_figure(route, route)
    try:
        fig.canvas.draw()
        for ax in fig.axes:
            notes = [t for t in ax.texts if isinstance(t, Annotation)]
            assert sum(t.arrow_patch is not None for t in notes) == targets + 1  # every leg
            assert [t.get_text() for t in notes if t.arrow_patch is None] == [
                str(i) for i in range(1, targets + 1)]
            assert ax.get_legend() is None
            assert not _overlaps(fig, fig.legends[0], ax)
            sizes = ax.collections[0].get_sizes()
            assert sizes.max() <= marker_area(80.0, marker_scale(targets)) + 1e-9
    finally:
        plt.close(fig)
    assert marker_scale(50) == pytest.approx(marker_scale(6) / 5)


def _record() -> FlightRecord:
    """The demo as if flown: every vehicle on its planned corners at 60 m, its battery
    falling, the followers' clocks 5 s behind the leader's."""
    mission = load_mission(ROOT / "missions" / "demo.yaml")
    route = plan(mission, "greedy")
    plans = [upload_plan(m, route, mission) for m in build_missions(route, mission)]
    origin = (mission.origin.lat, mission.origin.lon, mission.origin.alt_m)
    states = {}
    for p in plans:
        state = VehicleState(p.sysid, origin)
        corners = [(0.0, 0.0), *((s.east_m, s.north_m) for s in route.stops), (0.0, 0.0)]
        state.track = [TrackPoint(100.0 + 60 * i, e, n, 60.0) for i, (e, n) in
                       enumerate(corners)]
        state.battery_track = [(100.0 + 60 * i, 100.0 - 3 * i) for i in range(len(corners))]
        states[p.sysid] = state
    return FlightRecord(mission, route, plans, states, start_sim_s=100.0,
                        clock_offsets_s={p.sysid: 5.0 for p in plans[1:]})


def test_flight_draws_tracks_above_the_route_and_altitude_and_battery_over_time() -> None:
    record = _record()
    fig = flight_figure(record)
    try:
        track_ax, alt_ax, bat_ax = fig.axes
        planned, *tracks = track_ax.lines
        assert planned.get_label().startswith("planned route")
        assert min(t.get_zorder() for t in tracks) > planned.get_zorder()
        assert tracks[-1].get_label().startswith("leader 1")  # drawn last, on top
        assert len(alt_ax.lines) == len(bat_ax.lines) == len(record.states)
        leader_alt = alt_ax.lines[-1].get_xdata()
        assert list(leader_alt) == pytest.approx([i for i in range(len(leader_alt))])
        follower_battery = bat_ax.lines[0]
        assert follower_battery.get_xdata()[0] == pytest.approx(5.0 / 60)
        assert list(follower_battery.get_ydata())[:2] == [100.0, 97.0]
    finally:
        plt.close(fig)
