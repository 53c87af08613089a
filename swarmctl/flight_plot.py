"""flight.png: the planned route and the ground track every vehicle actually flew."""

from __future__ import annotations

from pathlib import Path

from swarmctl.controller import FlightRecord


def write_flight_png(path: Path, record: FlightRecord) -> None:
    """One panel in km east/north of home: planned tour dashed, tracks solid, targets marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    route = record.route
    fig, ax = plt.subplots(figsize=(8, 7.5))
    east = [0.0, *(s.east_m for s in route.stops), 0.0]
    north = [0.0, *(s.north_m for s in route.stops), 0.0]
    ax.plot([e / 1000 for e in east], [n / 1000 for n in north], "--", color="black", lw=1.0,
            label=f"planned ({route.distance_m / 1000:.2f} km)", zorder=3)
    for sysid, state in sorted(record.states.items()):
        pts = [p for p in state.track if state.took_off_s is None or p.sim_s >= state.took_off_s]
        if not pts:
            continue
        outcome = record.outcomes.get(sysid)
        status = outcome.status if outcome else "?"
        role = "leader" if sysid == record.leader else "vehicle"
        ax.plot([p.east_m / 1000 for p in pts], [p.north_m / 1000 for p in pts], "-", lw=1.1,
                alpha=0.8, zorder=2, label=f"{role} {sysid}: {state.ground_distance_m / 1000:.2f}"
                f" km, {status}")
    ax.scatter([s.east_m / 1000 for s in route.stops], [s.north_m / 1000 for s in route.stops],
               s=40, color="tab:orange", edgecolor="black", linewidth=0.5, zorder=4)
    if len(route.stops) <= 30:
        for s in route.stops:
            ax.annotate(s.id, (s.east_m / 1000, s.north_m / 1000), textcoords="offset points",
                        xytext=(5, 5), fontsize=7, parse_math=False)
    ax.scatter([0], [0], marker="*", s=200, color="tab:red", edgecolor="black", zorder=5)
    ax.set_title(f"{record.mission.name}: planned route and flown tracks", fontsize=11,
                 parse_math=False)  # user text: a "$" must not start mathtext
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
