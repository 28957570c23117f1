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

Speed on CPU. Points are handled as separate u (column) and v (row) arrays:
XLA vectorises [E] arrays well and [E, 2] ones badly. The window test needs
the occupancy of the (2w + 1)^2 cells around a point; `collision_field`
packs it, once per map, into one bit mask per cell, so the test is a single
lookup plus arithmetic (the bits are tested against fixed offsets). Calls
without a field read the cells one by one; both give the same bits. The
exact stage runs in chunks, only as many as there are buffered segments.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .maps import GridMap, check_points, check_single_map, concrete_array
from .search import _compact

_HALF_DIAGONAL = math.sqrt(2.0) / 2.0
# Clearance that must be left over beyond r, in cells, so rounding in float32
# cannot turn "D > r" into a false acceptance.
_CELL_EPS = 1e-3
# Cell coordinates u = (x - origin) / res - 0.5 carry float32 rounding of
# about 2^-23 u cells (1.5e-3 cells seen at u = 16000): on maps wider than
# 1048 cells the margin grows to 8 times that.
_EPS_PER_SIDE_CELL = 8.0 * 2.0**-23


def cell_margin(shape) -> float:
    """The clearance (cells) a certificate keeps beyond the radius on a map
    of `shape` (..., H, W): 1e-3, or more on maps over 1048 cells a side,
    where float32 cell coordinates round by more."""
    return max(_CELL_EPS, _EPS_PER_SIDE_CELL * max(shape[-2:]))


# The packed window mask holds (2w + 1)^2 bits in an int32.
_MAX_MASK_WINDOW = 2
# Segments per chunk of the exact stage (at most; fewer for small buffers).
_EXACT_CHUNK = 512
# The same for checks of one path's segments (shortcuts, a smoothed path):
# few of them reach the exact stage, and a chunk costs dense_samples lookups
# per segment whether its segments need them or not.
PATH_EXACT_CHUNK = 16
# Points of the probe of a segment's untraced middle part. A probe point in
# an occupied cell refutes the segment before the exact stage; 17 points
# send 58% fewer of the reference problem's candidate segments to it than
# 5 did (9 points: 54% fewer), for a dozen one-cell lookups per segment.
_PROBES = 17


class SegmentCheck(NamedTuple):
    """Result of `certify_segments`."""

    free: jax.Array  # [E] bool, True where the segment is certified free
    buffered: jax.Array  # [] int32, segments that needed the exact stage
    overflow: jax.Array  # [] bool, some segment did not fit the buffer


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CollisionField:
    """Per-map lookup tables of the collision checks (`collision_field`).

    Attributes:
      sdf_cells: [H, W] float32, the signed distance field in cells.
      mask: [H, W] int32, bit (dr + w) * (2w + 1) + (dc + w) set where the
        cell at row offset dr, column offset dc is occupied or off the map.
      window: static half-width w of the mask, in cells.
    """

    sdf_cells: jax.Array
    mask: jax.Array
    window: int = dataclasses.field(metadata=dict(static=True), default=1)


def collision_field(grid_map: GridMap, window: int = 1) -> CollisionField:
    """Precomputes the lookup tables of the checks for one map.

    Build it once per map (or plan) and pass it as `field=` to
    `certify_segments`, `clearance_lower_bound` or `points_free`; results
    are the same as without it, only faster for many points. Costs a few
    passes over the map.

    Args:
      grid_map: a single map.
      window: static half-width of the exact window, in cells (<= 2).

    Returns:
      A `CollisionField`.

    Raises:
      ValueError: for a window outside [1, 2].
    """
    if not 1 <= window <= _MAX_MASK_WINDOW:
        raise ValueError(
            f"window={window} must be in [1, {_MAX_MASK_WINDOW}] for a "
            "collision field"
        )
    occ = grid_map.sdf < 0
    h, w = occ.shape
    padded = jnp.pad(occ, window, constant_values=True)
    mask = jnp.zeros((h, w), jnp.int32)
    bit = 0
    for dr in range(-window, window + 1):
        for dc in range(-window, window + 1):
            shifted = jax.lax.slice(
                padded,
                (window + dr, window + dc),
                (window + dr + h, window + dc + w),
            )
            mask = mask | (shifted.astype(jnp.int32) << bit)
            bit += 1
    return CollisionField(
        sdf_cells=grid_map.sdf / grid_map.resolution, mask=mask, window=window
    )


def field_if_supported(grid_map: GridMap, window: int):
    """`collision_field(grid_map, window)`, or None for a window above 2.

    The checks read the map cell by cell without a field and give the same
    results; with one, each point costs one mask lookup instead of one per
    window cell.
    """
    if window > _MAX_MASK_WINDOW:
        return None
    return collision_field(grid_map, window)


@functools.cache
def _fractions(num: int) -> np.ndarray:
    """`jnp.linspace(0, 1, num)` as a constant: the same float32 values."""
    if num < 2:
        return np.zeros((num,), np.float32)
    # XLA evaluates iota / (num - 1) as iota * (1 / (num - 1)).
    inv = np.float32(1.0) / np.float32(num - 1)
    step = np.arange(num - 1, dtype=np.float32) * inv
    return np.concatenate([step, np.ones((1,), np.float32)])


def _field_for(field, window):
    """The field if it serves this window, else None (read cell by cell)."""
    if field is not None and field.window == window:
        return field
    return None


def _uv(grid_map: GridMap, xy: jax.Array):
    """Continuous (column, row) with cell centres at integers, as two arrays.

    The arithmetic of `maps.world_to_pixel`, without the [..., 2] stack.
    """
    xy = jnp.asarray(xy)
    xy = xy.astype(jnp.promote_types(xy.dtype, jnp.float32))
    h = grid_map.sdf.shape[-2]
    res = grid_map.resolution
    u = (xy[..., 0] - grid_map.origin[0]) / res - 0.5
    v = h - 0.5 - (xy[..., 1] - grid_map.origin[1]) / res
    return u, v


def _sdf_cells_at(grid_map, field, row, col):
    """Distance field in cells at in-range integer cells."""
    if field is not None:
        return field.sdf_cells[row, col]
    return grid_map.sdf[row, col] / grid_map.resolution


def _sdf_bound_cells(grid_map, field, u, v):
    """Distance-field lower bound on D, in cells, at pixel coordinates."""
    h, w = grid_map.sdf.shape
    col = jnp.clip(jnp.round(u), 0, w - 1)
    row = jnp.clip(jnp.round(v), 0, h - 1)
    du, dv = u - col, v - row
    dist_to_centre = jnp.sqrt(du * du + dv * dv)
    s = _sdf_cells_at(
        grid_map, field, row.astype(jnp.int32), col.astype(jnp.int32)
    )
    return s - _HALF_DIAGONAL - dist_to_centre


def _occupied_at(grid_map, row, col):
    """True where an integer cell is occupied or off the map."""
    h, w = grid_map.sdf.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    value = grid_map.sdf[jnp.clip(row, 0, h - 1), jnp.clip(col, 0, w - 1)]
    return ~inside | (value < 0)


def _window_bound_cells(grid_map, field, u, v, window):
    """min(exact distance to occupied squares near (u, v), window), in cells.

    The squared gap to each square of the window is masked by its occupancy
    bit; one square root of the minimum (sqrt is monotone, so this equals
    the minimum of the distances).
    """
    h, w = grid_map.sdf.shape
    cu = jnp.round(u).astype(jnp.int32)
    cv = jnp.round(v).astype(jnp.int32)
    offsets = range(-window, window + 1)
    gap_u = [jnp.maximum(jnp.abs(u - (cu + dc)) - 0.5, 0.0) for dc in offsets]
    gap_v = [jnp.maximum(jnp.abs(v - (cv + dr)) - 0.5, 0.0) for dr in offsets]
    if field is not None:
        inside = (cv >= 0) & (cv < h) & (cu >= 0) & (cu < w)
        bits = field.mask[jnp.clip(cv, 0, h - 1), jnp.clip(cu, 0, w - 1)]
        # Outside the map the cell itself is an obstacle (all bits set).
        bits = jnp.where(inside, bits, -1)
    best = jnp.full(u.shape, jnp.float32(window * window))
    bit = 0
    for i, dr in enumerate(offsets):
        for j, dc in enumerate(offsets):
            if field is not None:
                occupied = ((bits >> bit) & 1) == 1
            else:
                occupied = _occupied_at(grid_map, cv + dr, cu + dc)
            d2 = gap_u[j] * gap_u[j] + gap_v[i] * gap_v[i]
            best = jnp.where(occupied, jnp.minimum(best, d2), best)
            bit += 1
    return jnp.sqrt(best)


def _bound_cells(grid_map, field, u, v, window):
    """The better of the two lower bounds, in cells (may be negative)."""
    return jnp.maximum(
        _sdf_bound_cells(grid_map, field, u, v),
        _window_bound_cells(grid_map, field, u, v, window),
    )


def check_radius(radius) -> None:
    """Raises ValueError for a concrete radius that is negative or not
    finite; a traced one is the caller's to validate."""
    value = concrete_array(radius)
    if value is None:
        return
    good = np.isfinite(value) & (value >= 0)
    if not np.all(good):
        shown = value.reshape(-1)[np.argmin(good.reshape(-1))]
        raise ValueError(f"radius={shown:g} must be finite and >= 0")


def _check_query(api: str, grid_map, window, radius=None) -> None:
    """Raises ValueError for a batched map, a window below 1 or a concrete
    radius that is negative or not finite."""
    check_single_map(grid_map, api)
    if not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window={window!r} must be an int >= 1")
    if radius is not None:
        check_radius(radius)


def clearance_lower_bound(
    grid_map: GridMap,
    xy: jax.Array,
    window: int = 1,
    *,
    field: CollisionField | None = None,
) -> jax.Array:
    """A certified lower bound on the distance from points to obstacles.

    Exact (up to float32) wherever the true distance is below `window`
    cells; elsewhere within sqrt(2) cells of the truth.

    Args:
      grid_map: a single map.
      xy: [..., 2] world points, metres.
      window: static half-width of the exact window, in cells.
      field: optional `collision_field(grid_map, window)`, for speed.

    Returns:
      [...] float32 metres, at most the true distance (0 inside obstacles
      or off the map, never above the truth).

    Raises:
      ValueError: for a batched map, xy not [..., 2] or a window below 1.
    """
    _check_query("clearance_lower_bound", grid_map, window)
    check_points(xy, "xy")
    u, v = _uv(grid_map, xy)
    bound = _bound_cells(grid_map, _field_for(field, window), u, v, window)
    return jnp.maximum(bound, 0.0) * grid_map.resolution


def points_free(
    grid_map: GridMap,
    xy: jax.Array,
    radius,
    window: int = 1,
    *,
    field: CollisionField | None = None,
) -> jax.Array:
    """True where a disk of `radius` (metres) at xy is certified free.

    Args:
      grid_map: a single map.
      xy: [..., 2] world points, metres.
      radius: [] robot radius in metres (traced).
      window: static half-width of the exact window, in cells.
      field: optional `collision_field(grid_map, window)`, for speed.

    Returns:
      [...] bool.

    Raises:
      ValueError: for a batched map, xy not [..., 2], a window below 1 or
        a concrete radius that is negative or not finite (a traced
        negative radius counts as 0; a traced NaN certifies nothing).
    """
    _check_query("points_free", grid_map, window, radius)
    bound = clearance_lower_bound(grid_map, xy, window, field=field)
    margin = cell_margin(grid_map.sdf.shape) * grid_map.resolution
    radius = jnp.maximum(jnp.asarray(radius, jnp.float32), 0.0)
    return jnp.isfinite(xy).all(-1) & (bound > radius + margin)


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
    field: CollisionField | None = None,
    exact_chunk: int = _EXACT_CHUNK,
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
      field: optional `collision_field(grid_map, window)`; the same result,
        faster when many segments are checked.
      exact_chunk: static segments per chunk of the exact stage, which runs
        as many chunks as segments need it (the same result for any value;
        small chunks suit calls where few segments reach it).

    Returns:
      A `SegmentCheck`. `free` is never True for a segment whose swept disk
      touches an obstacle or leaves the map.

    Raises:
      ValueError: for a batched map, starts and ends not both [E, 2] with
        E >= 1, a window below 1 or a concrete radius that is negative or
        not finite (a traced negative radius counts as 0; a traced NaN
        certifies nothing).
    """
    _check_query("certify_segments", grid_map, window, radius)
    if np.ndim(starts) != 2 or np.shape(starts) != np.shape(ends):
        raise ValueError(
            f"starts and ends must both be [E, 2], got {np.shape(starts)} "
            f"and {np.shape(ends)}"
        )
    check_points(starts, "starts")
    if np.shape(starts)[0] < 1:
        raise ValueError("certify_segments needs at least one segment")
    starts, ends = jnp.asarray(starts), jnp.asarray(ends)
    e = starts.shape[0]
    if buffer_size is None:
        buffer_size = e
    buffer_size = max(1, min(buffer_size, e))
    if active is None:
        active = jnp.ones((e,), bool)
    field = _field_for(field, window)
    r = jnp.maximum(jnp.asarray(radius, jnp.float32), 0.0)
    r = r / grid_map.resolution
    eps = cell_margin(grid_map.sdf.shape)
    # Both ends at once: row 0 the starts, row 1 the ends.
    u, v = _uv(grid_map, jnp.stack([starts, ends]))
    d_u, d_v = u[1] - u[0], v[1] - v[0]
    length = jnp.sqrt(d_u * d_u + d_v * d_v)
    inv = jnp.maximum(length, 1e-12)
    dir_u, dir_v = d_u / inv, d_v / inv
    finite = jnp.all(jnp.isfinite(u) & jnp.isfinite(v), axis=0)
    active = active & finite
    length = jnp.where(active, length, 0.0)

    # Sphere tracing in from both ends: all points at arc length in
    # [0, t[0]) from the start and in [0, t[1]) from the end are free.
    sign = jnp.array([[1.0], [-1.0]], jnp.float32)
    step_u, step_v = sign * dir_u[None], sign * dir_v[None]

    def advance(_, t):
        p_u = u + step_u * t
        p_v = v + step_v * t
        spare = _sdf_bound_cells(grid_map, field, p_u, p_v) - r - eps
        return jnp.minimum(t + jnp.maximum(spare, 0.0), length[None])

    t = jax.lax.fori_loop(0, trace_steps, advance, jnp.zeros_like(u))
    traced = t[0] + t[1] > length
    # The uncovered middle part [lo, hi] = [t[0], length - t[1]].
    lo = jnp.minimum(t[0], length)
    hi = jnp.maximum(length - t[1], lo)
    # A probe of the middle part refutes segments that cross an occupied
    # cell, so they take no buffer space.
    probe_t = lo[:, None] + (hi - lo)[:, None] * _fractions(_PROBES)[None]
    hits = _occupied_at(
        grid_map,
        jnp.round(v[0][:, None] + dir_v[:, None] * probe_t).astype(jnp.int32),
        jnp.round(u[0][:, None] + dir_u[:, None] * probe_t).astype(jnp.int32),
    )
    refuted = hits.any(-1)

    certified = active & traced
    need_exact = active & ~traced & ~refuted
    n_exact = jnp.sum(need_exact, dtype=jnp.int32)
    fractions = _fractions(dense_samples)
    chunk = max(1, min(buffer_size, exact_chunk))
    n_chunks = -(-buffer_size // chunk)
    # The buffer: the first buffer_size segments that need the exact stage
    # (padded with e to whole chunks).
    idx = _compact(need_exact, buffer_size, e)
    idx = jnp.concatenate(
        [idx, jnp.full((n_chunks * chunk - buffer_size,), e, jnp.int32)]
    )
    seg = jnp.stack([lo, hi, u[0], v[0], dir_u, dir_v])  # [6, E]

    def exact_chunk(i, certified):
        sel = jax.lax.dynamic_slice(idx, (i * chunk,), (chunk,))
        s_lo, s_hi, s_u, s_v, s_du, s_dv = seg[:, jnp.minimum(sel, e - 1)]
        ts = s_lo[:, None] + (s_hi - s_lo)[:, None] * fractions[None]
        p_u = s_u[:, None] + s_du[:, None] * ts
        p_v = s_v[:, None] + s_dv[:, None] * ts
        spacing = (s_hi - s_lo) / max(dense_samples - 1, 1)
        need = r + 0.5 * spacing + eps
        bound = _bound_cells(grid_map, field, p_u, p_v, window)
        ok = jnp.all(bound >= need[:, None], axis=-1)
        return certified.at[sel].set(ok, mode="drop")

    # Only the chunks that hold buffered segments are checked.
    used = jnp.minimum(n_exact, buffer_size)
    certified = jax.lax.fori_loop(
        0, (used + chunk - 1) // chunk, exact_chunk, certified
    )
    return SegmentCheck(
        free=certified,
        buffered=n_exact,
        overflow=n_exact > buffer_size,
    )
