"""route.png: the planned route beside the plain greedy one (as the paper's Fig. 5a/5b).

A reader should see at a glance which way the tour runs and in which order the targets
come: every leg carries an arrowhead at its middle, every target its visit number, and the
legend sits below the panels, off the data. Markers shrink as W grows, so at W = 50 the
path still shows between them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from swarmctl.mission.route import Route

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

MARKER_AREA_PER_GB = 6.0
"""Marker area (points^2) per GB of task at W <= `FULL_SIZE_W`, so a target's size reads
off the plot."""
FULL_SIZE_W = 10
"""Up to this many targets markers keep their full size; beyond, their area falls as
FULL_SIZE_W / W, so the markers cover about the same share of the plot at any W."""
KEY_GB = (10.0, 40.0, 80.0)
"""Task sizes shown in the legend's size key."""
PATH_COLOUR = "tab:blue"
TARGET_COLOUR = "tab:orange"


def marker_scale(targets: int) -> float:
    """Factor on marker area: 1 up to FULL_SIZE_W targets, FULL_SIZE_W / W beyond."""
    return min(1.0, FULL_SIZE_W / max(targets, 1))


def marker_area(task_gb: float, scale: float) -> float:
    return (10.0 + MARKER_AREA_PER_GB * task_gb) * scale


def tour_km(route: Route) -> list[tuple[float, float]]:
    """Home, the stops in visit order, home again: (east, north) in km."""
    stops = [(s.east_m / 1000, s.north_m / 1000) for s in route.stops]
    return [(0.0, 0.0), *stops, (0.0, 0.0)]


def _arrows(ax: Axes, points: list[tuple[float, float]], size: float) -> None:
    """An arrowhead at the middle of every leg, pointing the way it is flown."""
    for (x0, y0), (x1, y1) in zip(points, points[1:], strict=False):
        length = math.hypot(x1 - x0, y1 - y0)
        if length == 0.0:
            continue
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        dx, dy = (x1 - x0) / length * 1e-3, (y1 - y0) / length * 1e-3
        ax.annotate("", xy=(mx + dx, my + dy), xytext=(mx - dx, my - dy),
                    arrowprops={"arrowstyle": "-|>", "color": PATH_COLOUR, "lw": 0,
                                "mutation_scale": size}, zorder=3)


def _draw(ax: Axes, route: Route, title: str) -> None:
    points = tour_km(route)
    w = len(route.stops)
    scale = marker_scale(w)
    ax.scatter([p[0] for p in points[1:-1]], [p[1] for p in points[1:-1]],
               s=[marker_area(s.task_gb, scale) for s in route.stops], color=TARGET_COLOUR,
               edgecolor="black", linewidth=0.4, alpha=0.55, zorder=1)
    ax.plot([p[0] for p in points], [p[1] for p in points], "-", color=PATH_COLOUR,
            lw=1.4 if w <= FULL_SIZE_W else 0.9, zorder=2)
    _arrows(ax, points, 12.0 if w <= FULL_SIZE_W else 8.0)
    font = 8 if w <= 20 else 6
    for i, (x, y) in enumerate(points[1:-1], start=1):
        ax.annotate(str(i), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=font,
                    zorder=4)
    ax.scatter([0], [0], marker="*", s=220 if w <= FULL_SIZE_W else 140, color="tab:red",
               edgecolor="black", zorder=5)
    ax.set_title(f"{title}\nF = {route.cost:,.0f}, distance = {route.distance_m / 1000:.2f} km",
                 fontsize=10)
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_aspect("equal", adjustable="box")
    ax.margins(0.06)
    ax.grid(True, lw=0.3)


def _legend(fig: Figure, targets: int) -> None:
    """One legend for both panels, below them: home, the route's direction, what a
    target's number and size mean (a size key at this W's scale)."""
    from matplotlib.lines import Line2D

    scale = marker_scale(targets)
    handles = [
        Line2D([], [], marker="*", ls="", ms=13, color="tab:red", mec="black",
               label="home (start and end)"),
        Line2D([], [], color=PATH_COLOUR, marker=">", ms=6, label="route, arrow = direction"),
        Line2D([], [], ls="", label="number = visit order"),
        *(Line2D([], [], ls="", marker="o", ms=math.sqrt(marker_area(gb, scale)),
                 color=TARGET_COLOUR, mec="black", alpha=0.55, label=f"{gb:g} GB task")
          for gb in KEY_GB),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False, handlelength=2.6, handletextpad=0.6, columnspacing=1.4)


def _aspect(route: Route) -> float:
    """Height over width of the tour's extent (within 0.5..1.5), so the figure is as tall as
    its equal-aspect panels need and no taller."""
    points = tour_km(route)
    width = max(p[0] for p in points) - min(p[0] for p in points)
    height = max(p[1] for p in points) - min(p[1] for p in points)
    return min(1.5, max(0.5, height / width)) if width > 0 else 1.0


def route_figure(planned: Route, greedy: Route) -> Figure:
    """Two panels, planned (left) and greedy (right), the legend below them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.0 * _aspect(planned) + 1.9), sharex=True,
                             sharey=True)
    _draw(axes[0], planned, f"(a) {planned.method}")
    _draw(axes[1], greedy, "(b) greedy (nearest neighbour)")
    fig.suptitle(f"{planned.mission}: {len(planned.stops)} targets in visit order",
                 fontsize=11, parse_math=False)  # a mission name is user text, not mathtext
    _legend(fig, len(planned.stops))
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def write_route_png(path: Path, planned: Route, greedy: Route) -> None:
    """route.png: `route_figure`, saved."""
    import matplotlib.pyplot as plt

    fig = route_figure(planned, greedy)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
