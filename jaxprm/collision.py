"""Certified collision checks of points and segments against a grid map.

Obstacles are the closed occupied squares plus everything outside the map;
the robot is a disk of radius r, free at q iff D(q) = dist(q, obstacles) > r.
D is 1-Lipschitz, so a point whose distance is known to be at least r + delta
proves a whole ball of radius delta free. Two lower bounds on D are used:

* the distance-field bound (one lookup): with c the centre of the cell that
  holds q, D(q) >= sdf(c) - sqrt(2)/2 * res - |q - c|, because the field
  measures centre-to-centre distances and a square reaches sqrt(2)/2 cell
  beyond its centre;
* the exact window bound: the exact distance from q to the occupied squares
  of the (2w + 1)^2 cells around it; every square outside that window is at
  least w cells away, so D(q) >= min(exact window distance, w * res).

A segment is certified in two stages. Sphere tracing with the cheap bound
walks in from both ends, each step as long as the clearance to spare, and
settles edges that keep clear of obstacles. Edges left with an uncovered
middle part go to a fixed-capacity buffer, where that part alone is sampled
densely (spacing s) and each sample must have an exact-window bound of at
least r + s/2. Whatever does not fit the buffer is rejected and flagged. The
check may reject a free segment; it never accepts a colliding one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .maps import GridMap, world_to_pixel

_HALF_DIAGONAL = math.sqrt(2.0) / 2.0
# Clearance that must be left over beyond r, in cells, so rounding in float32
# cannot turn "D > r" into a false acceptance.
_CELL_EPS = 1e-3


class SegmentCheck(NamedTuple):
    """Result of `certify_segments`."""

    free: jax.Array  # [E] bool, True where the segment is certified free
    buffered: jax.Array  # [] int32, segments that needed the exact stage
    overflow: jax.Array  # [] bool, some segment did not fit the buffer


def _cell_coords(grid_map: GridMap, xy: jax.Array) -> jax.Array:
    """Continuous (column, row) with cell centres at integers."""
    return world_to_pixel(grid_map, xy)


def _sdf_cells(grid_map: GridMap) -> jax.Array:
    """Distance field in cells."""
    return grid_map.sdf / grid_map.resolution


def _gather(field: jax.Array, row: jax.Array, col: jax.Array, fill):
    """field[row, col], `fill` where the index is off the map."""
    h, w = field.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    value = field[jnp.clip(row, 0, h - 1), jnp.clip(col, 0, w - 1)]
    return jnp.where(inside, value, fill)


def _sdf_bound_cells(sdf_cells: jax.Array, uv: jax.Array) -> jax.Array:
    """Distance-field lower bound on D, in cells, at pixel coordinates uv."""
    h, w = sdf_cells.shape
    cell = jnp.round(uv)
    col = jnp.clip(cell[..., 0], 0, w - 1)
    row = jnp.clip(cell[..., 1], 0, h - 1)
    offset = jnp.stack([uv[..., 0] - col, uv[..., 1] - row], axis=-1)
    dist_to_centre = jnp.sqrt(jnp.sum(offset * offset, axis=-1))
    s = sdf_cells[row.astype(jnp.int32), col.astype(jnp.int32)]
    return s - _HALF_DIAGONAL - dist_to_centre


def _window_bound_cells(
    sdf_cells: jax.Array, uv: jax.Array, window: int
) -> jax.Array:
    """min(exact distance to occupied squares near uv, window), in cells."""
    cell = jnp.round(uv).astype(jnp.int32)
    best = jnp.full(uv.shape[:-1], jnp.float32(window))
    for dr in range(-window, window + 1):
        for dc in range(-window, window + 1):
            row = cell[..., 1] + dr
            col = cell[..., 0] + dc
            occupied = _gather(sdf_cells, row, col, -1.0) < 0
            gap_x = jnp.maximum(jnp.abs(uv[..., 0] - col) - 0.5, 0.0)
            gap_y = jnp.maximum(jnp.abs(uv[..., 1] - row) - 0.5, 0.0)
            d = jnp.sqrt(gap_x * gap_x + gap_y * gap_y)
            best = jnp.where(occupied, jnp.minimum(best, d), best)
    return best


def clearance_lower_bound(
    grid_map: GridMap, xy: jax.Array, window: int = 1
) -> jax.Array:
    """A certified lower bound on the distance from points to obstacles.

    Exact (up to float32) wherever the true distance is below `window`
    cells; elsewhere within sqrt(2) cells of the truth.

    Args:
      grid_map: a single map.
      xy: [..., 2] world points, metres.
      window: static half-width of the exact window, in cells.

    Returns:
      [...] float32 metres, at most the true distance (0 inside obstacles
      or off the map, never above the truth).
    """
    uv = _cell_coords(grid_map, xy)
    sdf_cells = _sdf_cells(grid_map)
    bound = jnp.maximum(
        _sdf_bound_cells(sdf_cells, uv),
        _window_bound_cells(sdf_cells, uv, window),
    )
    return jnp.maximum(bound, 0.0) * grid_map.resolution


def points_free(
    grid_map: GridMap, xy: jax.Array, radius, window: int = 1
) -> jax.Array:
    """True where a disk of `radius` (metres) at xy is certified free.

    Args:
      grid_map: a single map.
      xy: [..., 2] world points, metres.
      radius: [] robot radius in metres (traced).
      window: static half-width of the exact window, in cells.

    Returns:
      [...] bool.
    """
    bound = clearance_lower_bound(grid_map, xy, window)
    margin = _CELL_EPS * grid_map.resolution
    return jnp.isfinite(xy).all(-1) & (bound > radius + margin)


def _trace(sdf_cells, origin_uv, direction, length, radius_cells, steps):
    """Sphere tracing from origin along direction; returns covered length.

    All points at arc length in [0, t) are certified free, t returned.
    """

    def body(_, t):
        p = origin_uv + direction * t[..., None]
        spare = _sdf_bound_cells(sdf_cells, p) - radius_cells - _CELL_EPS
        return jnp.minimum(t + jnp.maximum(spare, 0.0), length)

    return jax.lax.fori_loop(0, steps, body, jnp.zeros_like(length))


def certify_segments(
    grid_map: GridMap,
    starts: jax.Array,
    ends: jax.Array,
    radius,
    *,
    trace_steps: int = 8,
    dense_samples: int = 32,
    buffer_size: int | None = None,
    window: int = 1,
    active: jax.Array | None = None,
) -> SegmentCheck:
    """Certifies straight segments free for a disk robot.

    Args:
      grid_map: a single map.
      starts: [E, 2] world points, metres.
      ends: [E, 2] world points, metres.
      radius: [] robot radius in metres (traced).
      trace_steps: static sphere-tracing steps from each end.
      dense_samples: static samples of the exact stage, per segment.
      buffer_size: static capacity of the exact stage (default: E).
      window: static half-width of the exact window, in cells.
      active: optional [E] bool; inactive segments are skipped (not free)
        and take no buffer space.

    Returns:
      A `SegmentCheck`. `free` is never True for a segment whose swept disk
      touches an obstacle or leaves the map.
    """
    e = starts.shape[0]
    if buffer_size is None:
        buffer_size = e
    buffer_size = max(1, min(buffer_size, e))
    if active is None:
        active = jnp.ones((e,), bool)
    sdf_cells = _sdf_cells(grid_map)
    r = jnp.asarray(radius, jnp.float32) / grid_map.resolution
    a = _cell_coords(grid_map, starts)
    b = _cell_coords(grid_map, ends)
    delta = b - a
    length = jnp.sqrt(jnp.sum(delta * delta, axis=-1))
    direction = delta / jnp.maximum(length, 1e-12)[..., None]
    finite = jnp.isfinite(a).all(-1) & jnp.isfinite(b).all(-1)
    active = active & finite
    length = jnp.where(active, length, 0.0)
    direction = jnp.where(active[..., None], direction, 0.0)
    a = jnp.where(active[..., None], a, 0.0)
    b = jnp.where(active[..., None], b, 0.0)

    t_fwd = _trace(sdf_cells, a, direction, length, r, trace_steps)
    t_bwd = _trace(sdf_cells, b, -direction, length, r, trace_steps)
    traced = t_fwd + t_bwd > length
    # The uncovered middle part [t_fwd, length - t_bwd].
    lo = jnp.minimum(t_fwd, length)
    hi = jnp.maximum(length - t_bwd, lo)
    # A probe of the middle part refutes segments that cross an occupied
    # cell, so they take no buffer space.
    probe_t = lo[:, None] + (hi - lo)[:, None] * jnp.linspace(0.0, 1.0, 5)[None]
    probe = a[:, None, :] + direction[:, None, :] * probe_t[..., None]
    probe_cell = jnp.round(probe).astype(jnp.int32)
    hits = _gather(sdf_cells, probe_cell[..., 1], probe_cell[..., 0], -1.0) < 0
    refuted = hits.any(-1)

    certified_fast = active & traced
    need_exact = active & ~traced & ~refuted
    n_exact = jnp.sum(need_exact, dtype=jnp.int32)
    (idx,) = jnp.nonzero(need_exact, size=buffer_size, fill_value=e)
    valid_slot = idx < e
    idx_c = jnp.minimum(idx, e - 1)
    s_lo, s_hi = lo[idx_c], hi[idx_c]
    fractions = jnp.linspace(0.0, 1.0, dense_samples)
    ts = s_lo[:, None] + (s_hi - s_lo)[:, None] * fractions[None]
    pts = a[idx_c][:, None, :] + direction[idx_c][:, None, :] * ts[..., None]
    spacing = (s_hi - s_lo) / max(dense_samples - 1, 1)
    need = r + 0.5 * spacing + _CELL_EPS
    bound = jnp.maximum(
        _sdf_bound_cells(sdf_cells, pts),
        _window_bound_cells(sdf_cells, pts, window),
    )
    slot_ok = valid_slot & jnp.all(bound >= need[:, None], axis=-1)
    certified_exact = (
        jnp.zeros((e,), bool).at[idx].set(slot_ok, mode="drop")
    )
    return SegmentCheck(
        free=certified_fast | certified_exact,
        buffered=n_exact,
        overflow=n_exact > buffer_size,
    )
