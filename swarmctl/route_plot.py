"""route.png: the planned route beside the plain greedy one (as the paper's Fig. 5a/5b)."""

from __future__ import annotations

from pathlib import Path

from swarmctl.route import Route

MARKER_AREA_PER_GB = 6.0
"""Marker area (points^2) per GB of task, so a target's size reads off the plot."""


def _draw(ax, route: Route, title: str) -> None:  # type: ignore[no-untyped-def]
    east = [0.0, *(s.east_m for s in route.stops), 0.0]
    north = [0.0, *(s.north_m for s in route.stops), 0.0]
    ax.plot([e / 1000 for e in east], [n / 1000 for n in north], "-", color="tab:blue", lw=1.2,
            zorder=1)
    ax.scatter([s.east_m / 1000 for s in route.stops], [s.north_m / 1000 for s in route.stops],
               s=[10 + MARKER_AREA_PER_GB * s.task_gb for s in route.stops], color="tab:orange",
               edgecolor="black", linewidth=0.5, alpha=0.85, zorder=2)
    ax.scatter([0], [0], marker="*", s=220, color="tab:red", edgecolor="black", zorder=3,
               label="origin (home)")
    if len(route.stops) <= 30:
        for i, s in enumerate(route.stops, start=1):
            ax.annotate(str(i), (s.east_m / 1000, s.north_m / 1000), textcoords="offset points",
                        xytext=(5, 5), fontsize=7)
    ax.set_title(f"{title}\nF = {route.cost:,.0f}, distance = {route.distance_m / 1000:.2f} km",
                 fontsize=10)
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower right", fontsize=7)


def write_route_png(path: Path, planned: Route, greedy: Route) -> None:
    """Two panels, planned (left) and greedy (right); marker area grows with task size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.8), sharex=True, sharey=True)
    _draw(axes[0], planned, f"(a) {planned.method}")
    _draw(axes[1], greedy, "(b) greedy (nearest neighbour)")
    fig.suptitle(f"{planned.mission}: {len(planned.stops)} targets, marker area ~ task size",
                 fontsize=11, parse_math=False)  # a mission name is user text, not mathtext
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
