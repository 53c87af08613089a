"""flight.png: where every vehicle flew, and how its altitude and battery went over time.

Three panels share one colour per vehicle: the ground tracks over the planned route (the
route a wide pale band beneath, so no track hides under it, the leader drawn last and
thickest), altitude against simulated time with the leader's arrival at each target
marked, and the battery each vehicle reported against the same time. Time is minutes of
simulated time from the leader's start, every vehicle read on the leader's clock.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from swarmctl.flight.controller import FlightRecord
from swarmctl.flight.state import VehicleState
from swarmctl.mission.route_plot import tour_km

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

LABELLED_TARGETS = 20
"""Up to this many targets each arrival line carries its visit number."""


def _zero(record: FlightRecord) -> float:
    """Time 0 on the leader's clock: its accepted start, else its first sample."""
    if record.start_sim_s is not None:
        return record.start_sim_s
    track = record.states[record.leader].track
    return track[0].sim_s if track else 0.0


def _minutes(record: FlightRecord, sysid: int, sim_s: float, zero: float) -> float:
    """A vehicle's simulated time as minutes from `zero` (`_zero`) on the leader's clock."""
    return (sim_s + record.clock_offsets_s.get(sysid, 0.0) - zero) / 60.0


def _label(record: FlightRecord, sysid: int, state: VehicleState) -> str:
    outcome = record.outcomes.get(sysid)
    role = "leader" if sysid == record.leader else "follower"
    return (f"{role} {sysid}: {state.ground_distance_m / 1000:.2f} km, "
            f"{outcome.status if outcome else '?'}")


def _order(record: FlightRecord) -> list[int]:
    """Followers first, the leader last, so the leader is drawn on top."""
    return sorted(record.states, key=lambda s: (s == record.leader, s))


def _map(ax: Axes, record: FlightRecord, colours: dict[int, str]) -> None:
    route = record.route
    east, north = (list(axis) for axis in zip(*tour_km(route), strict=True))
    ax.plot(east, north, "-", color="0.6", lw=6, alpha=0.35, solid_capstyle="round",
            zorder=1, label=f"planned route ({route.distance_m / 1000:.2f} km)")
    for sysid in _order(record):
        state = record.states[sysid]
        pts = [p for p in state.track if state.took_off_s is None or p.sim_s >= state.took_off_s]
        leader = sysid == record.leader
        ax.plot([p.east_m / 1000 for p in pts], [p.north_m / 1000 for p in pts], "-",
                color=colours[sysid], lw=1.6 if leader else 0.9, zorder=3 if leader else 2,
                label=_label(record, sysid, state))
    w = len(route.stops)
    ax.scatter(east[1:-1], north[1:-1], s=40 if w <= LABELLED_TARGETS else 14,
               facecolor="none", edgecolor="black", linewidth=0.7, zorder=4,
               label="target (number = visit order)")
    for i, (x, y) in enumerate(zip(east[1:-1], north[1:-1], strict=True), start=1):
        ax.annotate(str(i), (x, y), textcoords="offset points", xytext=(4, 4),
                    fontsize=8 if w <= LABELLED_TARGETS else 6, zorder=5)
    ax.scatter([0], [0], marker="*", s=200, color="tab:red", edgecolor="black", zorder=5,
               label="home")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)


def _altitude(ax: Axes, record: FlightRecord, colours: dict[int, str]) -> None:
    zero = _zero(record)
    for sysid in _order(record):
        pts = record.states[sysid].track
        ax.plot([_minutes(record, sysid, p.sim_s, zero) for p in pts], [p.up_m for p in pts], "-",
                color=colours[sysid], lw=1.4 if sysid == record.leader else 0.8)
    labelled = len(record.targets) <= LABELLED_TARGETS
    visit = {s.id: i for i, s in enumerate(record.route.stops, start=1)}
    for target in record.targets:
        t = _minutes(record, record.leader, target.sim_s, zero)
        ax.axvline(t, color="0.5", lw=0.5, ls=":", zorder=0)
        if labelled:
            ax.annotate(str(visit.get(target.target_id, "?")), (t, 1.0),
                        xycoords=("data", "axes fraction"), xytext=(0, 2),
                        textcoords="offset points", ha="center", va="bottom", fontsize=7)
    ax.set_ylabel("altitude above home (m)")
    ax.set_title("altitude; dotted: the leader reaches target n", fontsize=9, pad=12)
    ax.grid(True, lw=0.3)


def _battery(ax: Axes, record: FlightRecord, colours: dict[int, str]) -> None:
    zero = _zero(record)
    for sysid in _order(record):
        samples = record.states[sysid].battery_track
        ax.plot([_minutes(record, sysid, t, zero) for t, _ in samples], [pct for _, pct in samples],
                "-", color=colours[sysid], lw=1.4 if sysid == record.leader else 0.8)
    ax.set_ylabel("battery (%)")
    ax.set_xlabel("simulated time from the start (min)")
    ax.set_title("battery as each vehicle reports it (SYS_STATUS)", fontsize=9)
    ax.grid(True, lw=0.3)


def flight_figure(record: FlightRecord) -> Figure:
    """The track map (left) beside altitude and battery against time (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(14, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.15, 1.0))
    track_ax = fig.add_subplot(grid[:, 0])
    alt_ax = fig.add_subplot(grid[0, 1])
    bat_ax = fig.add_subplot(grid[1, 1], sharex=alt_ax)
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {s: cycle[i % len(cycle)] for i, s in enumerate(sorted(record.states))}
    _map(track_ax, record, colours)
    _altitude(alt_ax, record, colours)
    _battery(bat_ax, record, colours)
    handles, labels = track_ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8,
               frameon=False)
    fig.suptitle(f"{record.mission.name}: planned route and what the vehicles flew",
                 fontsize=11, parse_math=False)  # user text: a "$" must not start mathtext
    rows = -(-len(labels) // 4)
    fig.tight_layout(rect=(0, 0.035 * rows, 1, 1))
    return fig


def write_flight_png(path: Path, record: FlightRecord) -> None:
    """flight.png: `flight_figure`, saved."""
    import matplotlib.pyplot as plt

    fig = flight_figure(record)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
