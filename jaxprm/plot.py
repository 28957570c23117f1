"""Plots of maps, roadmaps and paths in world coordinates (matplotlib).

Everything is drawn in metres, x right and y up: a map image is placed with
``imshow(..., extent=(x0, x0 + W * res, y0, y0 + H * res), origin="upper")``
so that its row 0 (the top row) lies at the top. The functions draw on a
given ``matplotlib.axes.Axes``; `render_map_png` builds its own
``matplotlib.figure.Figure`` (no pyplot global state), so everything works
headless with the Agg canvas.

This and the CLI are the only modules that import matplotlib.

Typical use::

    from matplotlib.figure import Figure
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    plot_map(ax, grid_map)
    plot_roadmap(ax, nodes, neighbors, edge_mask, node_mask)
    plot_path(ax, waypoints)
    plot_start_goal(ax, start, goal)
    fig.savefig("plan.png")
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from .maps import GridMap, check_single_map

# Tallest figure the renderers draw, inches (a 30000 x 1 map would otherwise
# ask for millions of pixels); the map is then drawn narrower.
MAX_FIGURE_INCHES = 40.0


def map_extent(grid_map: GridMap) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) of a map in world metres, for imshow."""
    _single(grid_map)
    h, w = grid_map.shape
    res = float(grid_map.resolution)
    x0, y0 = (float(v) for v in np.asarray(grid_map.origin))
    return (x0, x0 + w * res, y0, y0 + h * res)


def _single(grid_map: GridMap) -> None:
    check_single_map(grid_map, "plotting", "index the batch first")


def plot_map(ax, grid_map: GridMap, *, show_sdf: bool = False):
    """Draws a map's occupancy (or its distance field) in world metres.

    Args:
      ax: a matplotlib Axes.
      grid_map: a single `GridMap`.
      show_sdf: if True, draw the signed distance field (metres) with a
        diverging colour map centred on 0 and a colorbar, and outline the
        obstacles; otherwise draw obstacles black on white.

    Returns:
      The AxesImage drawn.
    """
    _single(grid_map)
    extent = map_extent(grid_map)
    occ = np.asarray(grid_map.occupancy)
    if show_sdf:
        sdf = np.asarray(grid_map.sdf, np.float64)
        lo, hi = float(sdf.min()), float(sdf.max())
        norm = TwoSlopeNorm(
            vcenter=0.0, vmin=min(lo, -1e-6), vmax=max(hi, 1e-6)
        )
        image = ax.imshow(
            sdf,
            cmap="RdBu",
            norm=norm,
            extent=extent,
            origin="upper",
            interpolation="nearest",
        )
        ax.figure.colorbar(image, ax=ax, label="signed distance (m)")
        # contour needs a grid of at least 2 x 2 cells.
        if occ.any() and not occ.all() and min(occ.shape) >= 2:
            ax.contour(
                occ.astype(float),
                levels=[0.5],
                colors="k",
                linewidths=0.5,
                extent=extent,
                origin="upper",
            )
    else:
        image = ax.imshow(
            occ,
            cmap="gray_r",
            vmin=0,
            vmax=1,
            extent=extent,
            origin="upper",
            interpolation="nearest",
        )
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return image


def plot_roadmap(ax, nodes, neighbors, edge_mask, node_mask, **style):
    """Draws a roadmap's valid edges as faint lines.

    Args:
      ax: a matplotlib Axes.
      nodes: [N, 2] world (x, y) metres.
      neighbors: [N, K] int neighbour indices; the sentinel N (or any index
        outside [0, N)) means no edge.
      edge_mask: [N, K] bool, True for valid edges.
      node_mask: [N] bool, True for valid nodes; an edge is drawn only if
        both its ends are valid.
      **style: LineCollection keyword arguments (default: thin grey lines
        with alpha 0.3).

    Returns:
      The LineCollection added (with 0 segments for an empty roadmap).
    """
    nodes = np.asarray(nodes, np.float64)
    neighbors = np.asarray(neighbors)
    edge_mask = np.asarray(edge_mask, bool)
    node_mask = np.asarray(node_mask, bool)
    if nodes.ndim != 2 or nodes.shape[1] != 2:
        raise ValueError(f"nodes must be [N, 2], got shape {nodes.shape}")
    n = nodes.shape[0]
    if not np.issubdtype(neighbors.dtype, np.integer):
        raise ValueError(
            f"neighbors must be integer node indices, got {neighbors.dtype}"
        )
    if neighbors.shape != edge_mask.shape or neighbors.shape[:1] != (n,):
        raise ValueError(
            f"neighbors {neighbors.shape} and edge_mask {edge_mask.shape} "
            f"must both be [N={n}, K]"
        )
    if node_mask.shape != (n,):
        raise ValueError(f"node_mask must be [{n}], got {node_mask.shape}")
    valid = edge_mask & (neighbors >= 0) & (neighbors < n)
    src, k = np.nonzero(valid)
    dst = neighbors[src, k]
    keep = node_mask[src] & node_mask[dst]
    segments = np.stack([nodes[src[keep]], nodes[dst[keep]]], axis=1)
    kwargs = {"colors": "0.5", "linewidths": 0.4, "alpha": 0.3}
    kwargs.update(style)
    lines = LineCollection(segments.reshape(-1, 2, 2), **kwargs)
    ax.add_collection(lines)
    return lines


def plot_path(ax, waypoints, **style):
    """Draws a path through waypoints.

    Args:
      ax: a matplotlib Axes.
      waypoints: [n, 2] world (x, y) metres (only the valid ones; slice a
        padded path to its length first).
      **style: `Axes.plot` keyword arguments (default: a red line 2
        points wide).

    Returns:
      The list of Line2D drawn.
    """
    pts = np.asarray(waypoints, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"waypoints must be [n, 2], got shape {pts.shape}")
    kwargs = {"color": "tab:red", "linewidth": 2.0}
    kwargs.update(style)
    return ax.plot(pts[:, 0], pts[:, 1], **kwargs)


def plot_start_goal(ax, start, goal):
    """Marks a start (green circle) and goal (red star) in world metres.

    Args:
      ax: a matplotlib Axes.
      start: [2] world (x, y) metres.
      goal: [2] world (x, y) metres.

    Returns:
      The two Line2D markers (start, goal).
    """
    s = np.asarray(start, np.float64)
    g = np.asarray(goal, np.float64)
    for name, point in (("start", s), ("goal", g)):
        if point.shape != (2,):
            raise ValueError(f"{name} must be (x, y), got shape {point.shape}")
    (ms,) = ax.plot(
        s[0], s[1], "o", color="tab:green", markersize=8, label="start"
    )
    (mg,) = ax.plot(
        g[0], g[1], "*", color="tab:red", markersize=12, label="goal"
    )
    return ms, mg


def render_map_png(grid_map: GridMap, path, title: str | None = None):
    """Writes a two-panel figure of a map: occupancy and distance field.

    Args:
      grid_map: a single `GridMap`.
      path: output file (PNG, or any format matplotlib infers from the
        extension).
      title: optional figure title.

    Returns:
      The path written, as given.
    """
    _single(grid_map)
    h, w = grid_map.shape
    aspect = h / max(w, 1)
    fig = Figure(
        figsize=(12.0, min(max(3.0, 5.5 * aspect + 1.0), MAX_FIGURE_INCHES)),
        layout="constrained",
    )
    FigureCanvasAgg(fig)
    ax_occ, ax_sdf = fig.subplots(1, 2)
    plot_map(ax_occ, grid_map)
    ax_occ.set_title(f"occupancy ({w} x {h} cells)")
    plot_map(ax_sdf, grid_map, show_sdf=True)
    ax_sdf.set_title("signed distance field")
    if title:
        fig.suptitle(title)
    fig.savefig(os.fspath(path), dpi=110)
    return path


def render_plan_png(
    grid_map: GridMap, result, start, goal, path, title: str | None = None
):
    """Writes a plan: map, roadmap edges (faint), raw and final path.

    Args:
      grid_map: the single map that was planned on.
      result: an unbatched `PlanResult` (with its roadmap when the planner
        kept it).
      start: (x, y) world metres.
      goal: (x, y) world metres.
      path: output file.
      title: optional figure title.

    Returns:
      The path written, as given.
    """
    _single(grid_map)
    h, w = grid_map.shape
    height = min(max(3.0, 11.0 * h / max(w, 1)), MAX_FIGURE_INCHES)
    fig = Figure(figsize=(11.0, height))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    plot_map(ax, grid_map)
    rm = getattr(result, "roadmap", None)
    if rm is not None:
        plot_roadmap(
            ax,
            np.asarray(rm.nodes),
            np.asarray(rm.nbr),
            np.isfinite(np.asarray(rm.weight)),
            np.asarray(rm.node_valid),
        )
    raw = result.raw_waypoints()
    final = result.waypoints()
    if len(raw):
        plot_path(
            ax, raw, color="tab:orange", linewidth=1.2, label="roadmap path"
        )
    if len(final):
        plot_path(
            ax, final, color="tab:blue", linewidth=2.0, label="final path"
        )
    plot_start_goal(ax, start, goal)
    if len(raw) or len(final):
        ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title)
    fig.savefig(os.fspath(path), dpi=110, bbox_inches="tight")
    return path
