"""Time-indexed maps: map sequences, moving obstacles and timed trajectories.

A `TimedMap` defines a distance field Phi(x, t) that changes over time from
two parts:

* a sequence of grid frames over time (a stack of occupancy grids, e.g. the
  pallet layout of a warehouse as pallets come and go): frame i holds the
  obstacles present at any time in [times[i], times[i + 1]] (the first
  frame also before times[0], the last one after times[-1]). For a
  static map it is one frame;
* moving discs and axis-aligned boxes (`MovingObstacles`) whose centres
  move linearly between given knots (held still before the first and after
  the last), handled exactly, without rasterising them.

A path is turned into a trajectory by timing it at a speed
(`time_trajectory`), and `check_timed` certifies that a disk robot of
radius r keeps clear of Phi(tau(t), t) at every instant: each segment is
split at the frame boundaries and certified against each frame it is in
with the planner's segment certificate (`collision.certify_segments`),
and against every moving obstacle it is cut at the obstacle's knots, where
the robot and the obstacle both move linearly, so their relative position
runs along a segment whose distance to the obstacle's shape is computed in
closed form. Nothing is sampled in time: the check holds for every t.

Planning uses a static map of a time window (`window_map`: the frames of
the window plus the region each obstacle sweeps in it, rasterised
conservatively), then the trajectory is timed and checked::

    tm = timed_map(frames, times, obstacles)
    grid = window_map(tm, t, t + horizon)          # sound for [t, t + h]
    out = replan(roadmap, grid, position, goal, key, config)
    times = time_trajectory(out.plan.path, out.plan.path_count, speed, t)
    check_timed(tm, out.plan.path, out.plan.path_count, times, radius).ok

`smooth_timed_path` smooths a path with the Eq. 2 cost whose safety term
reads the time-indexed field at each waypoint's time.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .collision import (
    PATH_EXACT_CHUNK,
    cell_margin,
    certify_segments,
    check_radius,
)
from .maps import (
    GridMap,
    bilinear_cell,
    check_points,
    concrete_array,
    safe_norm,
    signed_distance_field,
)
from .smoothing import (
    DEFAULT_SOFTNESS,
    DEFAULT_TEMPERATURE,
    DEFAULT_WEIGHTS,
    SmoothingWeights,
    SmoothResult,
    _check_waypoints,
    _cost,
    _minimise,
    check_cost_parameters,
    check_optimizer,
    check_steps,
)

# Times are float32 seconds: within +-MAX_TIME_S float32 rounds a time by at
# most 2**-10 s (about 1 ms). Larger ones (an epoch timestamp) are refused
# on the host and never certified by `check_timed`: give times from the
# start of the scenario.
MAX_TIME_S = 2.0**14


def _check_times(name: str, times) -> None:
    """Raises ValueError for times beyond +-MAX_TIME_S (host side)."""
    times = np.asarray(times, np.float64)
    big = np.abs(times) > MAX_TIME_S
    if np.any(big):
        raise ValueError(
            f"{name} {times[big][0]:g} s is beyond "
            f"+-{MAX_TIME_S:g} s: times are float32 seconds, so give them "
            "from the start of the scenario"
        )


class MovingObstacles(NamedTuple):
    """Rounded axis-aligned boxes moving along piecewise-linear paths.

    A disc of radius rho is a box with half extents 0 and rounding rho; a
    box has rounding 0. Knot times of each obstacle are non-decreasing;
    between knots the centre moves linearly, outside them it stays put.
    """

    times: jax.Array  # [O, K] float32 seconds, knot times
    centres: jax.Array  # [O, K, 2] float32 metres, centre at each knot
    half: jax.Array  # [O, 2] float32 metres, box half extents
    rounding: jax.Array  # [O] float32 metres, added around the box


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TimedMap:
    """A time-indexed map: grid frames over time plus moving obstacles.

    Attributes:
      frames: a stacked `GridMap` [T, H, W] (one geometry); frame i holds
        on [times[i], times[i + 1]], the first also before, the last also
        after.
      times: [T] float32 seconds, increasing.
      obstacles: `MovingObstacles` with O >= 0 obstacles.
    """

    frames: GridMap
    times: jax.Array
    obstacles: MovingObstacles

    @property
    def base(self) -> GridMap:
        """Frame 0 as a single map (for its geometry)."""
        return jax.tree.map(lambda x: x[0], self.frames)


class TimedCheck(NamedTuple):
    """Result of `check_timed` (vmap adds leading axes)."""

    free: jax.Array  # [M - 1] bool, segment certified clear at all times
    ok: jax.Array  # [] bool, every valid segment is free
    overflow: jax.Array  # [] bool, the exact-stage buffer overflowed


def moving_obstacles(discs=(), boxes=()) -> MovingObstacles:
    """Builds `MovingObstacles` from discs and boxes (host side).

    Args:
      discs: sequence of (radius, times [K], centres [K, 2]).
      boxes: sequence of ((half_x, half_y), times [K], centres [K, 2]).
      Knot counts may differ; shorter ones are padded by repeating the
      last knot.

    Returns:
      `MovingObstacles` with O = len(discs) + len(boxes).

    Raises:
      ValueError: for shapes that disagree, non-finite values, negative
        sizes or decreasing knot times.
    """
    discs, boxes = list(discs), list(boxes)
    for i, entry in enumerate(discs + boxes):
        if not isinstance(entry, Sequence) or len(entry) != 3:
            kind = "disc" if i < len(discs) else "box"
            shape = "(radius" if kind == "disc" else "((half_x, half_y)"
            raise ValueError(
                f"obstacle {i}: a {kind} must be {shape}, times, centres), "
                f"got {entry!r:.60}"
            )
    items = [(np.zeros(2), r, t, c) for r, t, c in discs]
    items += [(h, 0.0, t, c) for h, t, c in boxes]
    if not items:
        return MovingObstacles(
            times=jnp.zeros((0, 1), jnp.float32),
            centres=jnp.zeros((0, 1, 2), jnp.float32),
            half=jnp.zeros((0, 2), jnp.float32),
            rounding=jnp.zeros((0,), jnp.float32),
        )
    parsed = []
    for i, (half, rounding, t, c) in enumerate(items):
        try:
            t = np.atleast_1d(np.asarray(t, np.float64))
            c = np.asarray(c, np.float64)
            half = np.asarray(half, np.float64)
            rounding = np.asarray(rounding, np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"obstacle {i}: not numbers ({e})") from None
        if t.ndim != 1 or c.shape != (len(t), 2) or len(t) == 0:
            raise ValueError(
                f"obstacle {i}: times {t.shape} and centres {c.shape} must "
                "be [K] and [K, 2] with K >= 1"
            )
        if half.shape != (2,) or rounding.shape != ():
            size = rounding if i < len(discs) else half
            raise ValueError(
                f"obstacle {i}: a disc's radius must be one number and a "
                f"box's half sizes two, got shape {size.shape}"
            )
        rounding = float(rounding)
        if np.any(half < 0) or rounding < 0:
            raise ValueError(f"obstacle {i}: sizes must be >= 0")
        values = np.concatenate([t, c.ravel(), half, [rounding]])
        # Stored as float32: finite there too.
        if not np.all(np.abs(values) <= np.finfo(np.float32).max):
            raise ValueError(f"obstacle {i}: values must be finite in float32")
        if np.any(np.diff(t) < 0):
            raise ValueError(f"obstacle {i}: knot times must not decrease")
        _check_times(f"obstacle {i}: knot time", t)
        parsed.append((half, rounding, t, c))
    k = max(len(p[2]) for p in parsed)

    def pad(x):
        return np.concatenate([x, np.repeat(x[-1:], k - len(x), axis=0)])

    return MovingObstacles(
        times=jnp.asarray(np.stack([pad(p[2]) for p in parsed]), jnp.float32),
        centres=jnp.asarray(np.stack([pad(p[3]) for p in parsed]), jnp.float32),
        half=jnp.asarray(np.stack([p[0] for p in parsed]), jnp.float32),
        rounding=jnp.asarray([p[1] for p in parsed], jnp.float32),
    )


def _frames_from(frames, resolution, origin) -> GridMap:
    if isinstance(frames, GridMap):
        if frames.batch_shape == ():
            return jax.tree.map(lambda x: x[None], frames)
        if len(frames.batch_shape) != 1:
            raise ValueError(
                f"frames must be [T, H, W], got batch {frames.batch_shape}"
            )
        return frames
    if (
        isinstance(frames, Sequence)
        and frames
        and all(isinstance(f, GridMap) for f in frames)
    ):
        shapes = {f.shape for f in frames}
        if len(shapes) != 1 or any(f.batch_shape for f in frames):
            raise ValueError("frames must be single maps of one shape")
        return jax.tree.map(lambda *xs: jnp.stack(xs), *frames)
    occ = np.asarray(frames)
    if occ.ndim == 2:
        occ = occ[None]
    if occ.ndim != 3 or occ.shape[0] < 1:
        raise ValueError(
            f"frames must be a GridMap, a list of them or a [T, H, W] "
            f"occupancy stack, got shape {occ.shape}"
        )
    first = GridMap.from_occupancy(occ[0], resolution, origin)
    if occ.dtype != bool:
        finite = np.isfinite(occ).all(axis=(1, 2))
        if not finite.all():
            raise ValueError(
                f"frame {int(np.argmin(finite))}: occupancy contains NaN or inf"
            )
    occ = jnp.asarray(occ != 0)
    sdf = jax.vmap(signed_distance_field)(occ) * first.resolution
    t = occ.shape[0]
    return GridMap(
        occupancy=occ,
        sdf=sdf,
        resolution=jnp.broadcast_to(first.resolution, (t,)),
        origin=jnp.broadcast_to(first.origin, (t, 2)),
    )


def timed_map(
    frames,
    times=None,
    obstacles: MovingObstacles | None = None,
    *,
    resolution: float = 1.0,
    origin: Sequence[float] = (0.0, 0.0),
) -> TimedMap:
    """Builds a `TimedMap` (host side).

    Args:
      frames: one `GridMap` (static), a list of T maps of one geometry, a
        stacked `GridMap` [T, H, W], or a [T, H, W] occupancy stack (then
        `resolution` and `origin` give the geometry).
      times: [T] increasing start times of the frames, seconds (default 0
        for a single frame).
      obstacles: optional `MovingObstacles` (default none).

    Returns:
      A `TimedMap`.

    Raises:
      ValueError: for times that are not [T], not finite or not
        increasing, or frames of different geometry.
    """
    grid = _frames_from(frames, resolution, origin)
    t = grid.occupancy.shape[0]
    if times is None:
        if t != 1:
            raise ValueError(f"{t} frames need their times")
        times = np.zeros((1,))
    times = np.asarray(times, np.float64).reshape(-1)
    if times.shape != (t,):
        raise ValueError(f"times has shape {times.shape}, expected [{t}]")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise ValueError("times must be finite and increasing")
    _check_times("frame time", times)
    res = np.asarray(grid.resolution)
    org = np.asarray(grid.origin)
    if np.any(res != res[0]) or np.any(org != org[0]):
        raise ValueError("frames must share one resolution and origin")
    if obstacles is None:
        obstacles = moving_obstacles()
    if not isinstance(obstacles, MovingObstacles):
        raise ValueError(
            "obstacles must be MovingObstacles (`moving_obstacles`), got "
            f"{type(obstacles).__name__}"
        )
    return TimedMap(
        frames=grid,
        times=jnp.asarray(times, jnp.float32),
        obstacles=obstacles,
    )


# ----------------------------------------------------------------------------
# Host side: the static map of a time window.


def _box_hits(lo, hi, a, b):
    """Whether segments a-b meet the closed boxes [lo, hi] (slab test).

    All arguments [..., 2] float64 numpy; returns [...] bool.
    """
    d = b - a
    t0 = np.zeros(lo.shape[:-1])
    t1 = np.ones(lo.shape[:-1])
    for ax in range(2):
        small = np.abs(d[..., ax]) < 1e-12
        inside = (a[..., ax] >= lo[..., ax]) & (a[..., ax] <= hi[..., ax])
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo[..., ax] - a[..., ax]) / d[..., ax]
            tb = (hi[..., ax] - a[..., ax]) / d[..., ax]
        ta, tb = np.minimum(ta, tb), np.maximum(ta, tb)
        t0 = np.where(small, np.where(inside, t0, 2.0), np.maximum(t0, ta))
        t1 = np.where(small, np.where(inside, t1, -1.0), np.minimum(t1, tb))
    return t0 <= t1


def _point_segment_distance(p, a, b):
    d = b - a
    dd = np.sum(d * d, axis=-1)
    t = np.where(dd > 0, np.sum((p - a) * d, -1) / np.maximum(dd, 1e-300), 0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * d
    return np.linalg.norm(p - q, axis=-1)


def _rasterise(occ, res, origin, half, rounding, a, b):
    """Marks (in place) the cells whose square meets the swept shape.

    The shape (a box of half extents `half` rounded by `rounding`) is swept
    with its centre along segment a-b; a cell is marked when its closed
    square comes within `rounding` of the box swept along a-b, computed
    exactly (the distance of two convex sets is attained at a vertex of one
    of them), with a 1e-6 m margin.
    """
    h, w = occ.shape
    reach = half + rounding + 1e-6
    x0 = min(a[0], b[0]) - reach[0]
    x1 = max(a[0], b[0]) + reach[0]
    y0 = min(a[1], b[1]) - reach[1]
    y1 = max(a[1], b[1]) + reach[1]
    c0 = max(int(np.floor((x0 - origin[0]) / res)), 0)
    c1 = min(int(np.floor((x1 - origin[0]) / res)), w - 1)
    r_lo = max(int(np.floor((y0 - origin[1]) / res)), 0)  # from the bottom
    r_hi = min(int(np.floor((y1 - origin[1]) / res)), h - 1)
    if c0 > c1 or r_lo > r_hi:
        return
    cols = np.arange(c0, c1 + 1)
    ups = np.arange(r_lo, r_hi + 1)
    cc, uu = np.meshgrid(cols, ups)
    lo = np.stack([origin[0] + cc * res, origin[1] + uu * res], -1)
    hi = lo + res
    # The box swept along a-b meets a cell expanded by the box exactly when
    # the centre path meets the expanded cell; then the distance is 0.
    big_lo, big_hi = lo - half, hi + half
    av = np.broadcast_to(np.asarray(a, float), lo.shape)
    bv = np.broadcast_to(np.asarray(b, float), lo.shape)
    dist = np.where(_box_hits(big_lo, big_hi, av, bv), 0.0, np.inf)
    if rounding > 0:
        # Distance from the centre path to the expanded cell (convex).
        gap = []
        for p in (av, bv):
            g = np.maximum(np.maximum(big_lo - p, p - big_hi), 0.0)
            gap.append(np.linalg.norm(g, axis=-1))
        for cx in (big_lo[..., 0], big_hi[..., 0]):
            for cy in (big_lo[..., 1], big_hi[..., 1]):
                corner = np.stack([cx, cy], -1)
                gap.append(_point_segment_distance(corner, av, bv))
        dist = np.minimum(dist, np.min(gap, axis=0))
    hit = dist <= rounding + 1e-6
    rows = h - 1 - uu
    occ[rows[hit], cc[hit]] = True


def _centre_path(times, centres, t0, t1):
    """Knots of a piecewise-linear centre path restricted to [t0, t1].

    The interpolated centres at t0 and t1 and, between them, every knot of
    the closed window as it is: both centres of a jump (a repeated knot
    time), which interpolation would merge into one.
    """
    inside = (times >= t0) & (times <= t1)
    ends = [
        np.array([np.interp(t, times, centres[:, a]) for a in range(2)])
        for t in (t0, t1)
    ]
    return np.concatenate([ends[0][None], centres[inside], ends[1][None]])


def window_occupancy(timed: TimedMap, t0: float, t1: float) -> np.ndarray:
    """Everything that is an obstacle at some time in [t0, t1] (host side).

    The union of the frames that hold in the window and of the cells each
    moving obstacle sweeps in it (a superset of the true swept shape, so a
    path certified on it is clear at every time of the window).

    Args:
      timed: a `TimedMap`.
      t0, t1: the window, seconds, t0 <= t1.

    Returns:
      [H, W] bool occupancy.
    """
    _check_timed_map(timed)
    if not t0 <= t1:
        raise ValueError(f"window [{t0}, {t1}] is empty")
    _check_times("window time", [t0, t1])
    times = np.asarray(timed.times, np.float64)
    occ_frames = np.asarray(timed.frames.occupancy)
    start = np.concatenate([[-np.inf], times[1:]])
    end = np.concatenate([times[1:], [np.inf]])
    use = (start <= t1) & (end >= t0)
    occ = occ_frames[use].any(axis=0).copy()
    base = timed.base
    res = float(base.resolution)
    origin = np.asarray(base.origin, np.float64)
    obs = jax.tree.map(np.asarray, timed.obstacles)
    for i in range(obs.times.shape[0]):
        path = _centre_path(
            obs.times[i].astype(float), obs.centres[i].astype(float), t0, t1
        )
        for a, b in zip(path[:-1], path[1:], strict=True):
            _rasterise(
                occ,
                res,
                origin,
                obs.half[i].astype(float),
                float(obs.rounding[i]),
                a,
                b,
            )
    return occ


def window_map(timed: TimedMap, t0: float, t1: float) -> GridMap:
    """`window_occupancy` as a `GridMap` with its distance field."""
    occupancy = window_occupancy(timed, t0, t1)
    base = timed.base
    return GridMap.from_occupancy(
        occupancy,
        float(base.resolution),
        tuple(np.asarray(base.origin, np.float64)),
    )


# ----------------------------------------------------------------------------
# Traced: positions, distances, timing and the timed certificate.


def obstacle_centres(obstacles: MovingObstacles, t) -> jax.Array:
    """Centres of the obstacles at time t.

    Args:
      obstacles: `MovingObstacles` [O, K].
      t: [...] seconds.

    Returns:
      [..., O, 2] float32 metres.
    """
    t = jnp.asarray(t, jnp.float32)

    def one(times, centres):
        x = jnp.interp(t, times, centres[:, 0])
        y = jnp.interp(t, times, centres[:, 1])
        return jnp.stack([x, y], axis=-1)

    out = jax.vmap(one, out_axes=-2)(obstacles.times, obstacles.centres)
    return out


def frame_index(timed: TimedMap, t) -> jax.Array:
    """Index of the frame holding at time t ([...] int32)."""
    t = jnp.asarray(t, jnp.float32)
    i = jnp.searchsorted(timed.times, t, side="right") - 1
    return jnp.clip(i, 0, timed.times.shape[0] - 1).astype(jnp.int32)


def _box_distance(p, half, rounding):
    """Signed distance from points p [..., O, 2] (relative to the centres).

    Negative inside (minus the depth), so its gradient pushes out of the
    box as well.
    """
    q = jnp.abs(p) - jnp.broadcast_to(half, p.shape)
    inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
    rounding = jnp.broadcast_to(rounding, p.shape[:-1])
    return safe_norm(jnp.maximum(q, 0.0)) + inside - rounding


def timed_distance(timed: TimedMap, xy, t) -> jax.Array:
    """The time-indexed distance field Phi(xy, t), metres.

    The bilinear distance field of the frame holding at t (as `sdf_at`),
    and the exact distance to each moving obstacle at t; the smaller one.
    Differentiable in xy.

    Args:
      timed: a `TimedMap`.
      xy: [..., 2] world metres.
      t: [...] seconds (broadcast against xy's leading axes).

    Returns:
      [...] float32 metres.

    Raises:
      ValueError: for timed not a `TimedMap` or xy not [..., 2].
    """
    _check_timed_map(timed)
    check_points(xy, "xy")
    xy = jnp.asarray(xy, jnp.float32)
    t = jnp.broadcast_to(jnp.asarray(t, jnp.float32), xy.shape[:-1])
    frame = frame_index(timed, t)
    d = _frame_sdf_at(timed.frames.sdf, timed.base, xy, frame)
    if timed.obstacles.times.shape[0]:
        centres = obstacle_centres(timed.obstacles, t)  # [..., O, 2]
        rel = xy[..., None, :] - centres
        d_obs = _box_distance(
            rel, timed.obstacles.half, timed.obstacles.rounding
        )
        d = jnp.minimum(d, jnp.min(d_obs, axis=-1))
    return d


def _frame_sdf_at(sdf_stack, grid, xy, frame):
    """`sdf_at` reading frame `frame` of a [T, H, W] stack per point.

    The same arithmetic as `maps.sdf_at`, gathering the four corners from
    the point's frame (no [H, W] copy per point).
    """
    flat = xy.reshape(-1, 2)
    f = frame.reshape(-1)
    h, w = grid.shape
    i0, frac, excess = bilinear_cell(grid, flat)
    col0, row0 = i0[:, 0], i0[:, 1]
    col1 = jnp.minimum(col0 + 1, w - 1)
    row1 = jnp.minimum(row0 + 1, h - 1)
    s = sdf_stack
    fx, fy = frac[:, 0], frac[:, 1]
    top = s[f, row0, col0] * (1 - fx) + s[f, row0, col1] * fx
    bottom = s[f, row1, col0] * (1 - fx) + s[f, row1, col1] * fx
    out = top * (1 - fy) + bottom * fy - excess
    return out.reshape(xy.shape[:-1])


def _check_timed_map(timed) -> None:
    if not isinstance(timed, TimedMap):
        raise ValueError(
            "timed must be a TimedMap (jaxprm.timed_map), got "
            f"{type(timed).__name__}"
        )


def _check_start_time(t0) -> None:
    """Raises ValueError for a concrete t0 that is not one finite number
    within +-MAX_TIME_S."""
    start = concrete_array(t0)
    if start is not None:
        if start.shape != () or not math.isfinite(start):
            raise ValueError(f"t0={t0!r} must be one finite number")
        _check_times("t0", start)


def time_trajectory(waypoints: jax.Array, count, speed, t0=0.0) -> jax.Array:
    """Times at which a robot moving at constant speed passes the waypoints.

    Args:
      waypoints: [M, 2] world metres; entries >= count are padding.
      count: [] int32 valid entries.
      speed: [] metres per second, > 0 (a concrete value is checked:
        ValueError otherwise; a traced one that is not gives times that
        `check_timed` never certifies).
      t0: [] start time, seconds from the start of the scenario (times
        are float32; `check_timed` certifies none beyond +-`MAX_TIME_S`;
        a concrete t0 that is not finite or beyond it is a ValueError).

    Returns:
      [M] float32 seconds: t0 + arc length / speed; padding gets the time
      of the last valid waypoint.
    """
    shape = np.shape(waypoints)
    if len(shape) != 2 or shape[1] != 2 or shape[0] < 1:
        raise ValueError(
            f"waypoints must have shape [M, 2] with M >= 1, got {shape}"
        )
    concrete = concrete_array(speed)
    if concrete is not None and not (
        concrete.shape == () and math.isfinite(concrete) and concrete > 0
    ):
        raise ValueError(f"speed={speed!r} must be finite and > 0 (one number)")
    _check_start_time(t0)
    waypoints = jnp.asarray(waypoints)
    m = waypoints.shape[0]
    count = jnp.clip(jnp.asarray(count, jnp.int32), 1, m)
    idx = jnp.arange(m)
    pts = jnp.where(
        (idx < count)[:, None], waypoints, waypoints[count - 1][None, :]
    )
    seg = safe_norm(pts[1:] - pts[:-1])
    arc = jnp.concatenate([jnp.zeros((1,), seg.dtype), jnp.cumsum(seg)])
    return (jnp.asarray(t0, jnp.float32) + arc / speed).astype(jnp.float32)


def _segment_box_distance(a, b, half):
    """Exact distance from segments a-b to boxes [-half, half] (centred).

    a, b [..., 2], half [..., 2]. The minimum over two convex sets is at a
    vertex of one of them: the segment's ends or the box's corners; it is
    0 when the segment meets the box (slab test).
    """
    d = b - a
    t0 = jnp.zeros(a.shape[:-1])
    t1 = jnp.ones(a.shape[:-1])
    for ax in range(2):
        da, aa, hh = d[..., ax], a[..., ax], half[..., ax]
        small = jnp.abs(da) < 1e-12
        inside = jnp.abs(aa) <= hh
        safe = jnp.where(small, 1.0, da)
        ta = (-hh - aa) / safe
        tb = (hh - aa) / safe
        lo, hi = jnp.minimum(ta, tb), jnp.maximum(ta, tb)
        t0 = jnp.where(small, jnp.where(inside, t0, 2.0), jnp.maximum(t0, lo))
        t1 = jnp.where(small, jnp.where(inside, t1, -1.0), jnp.minimum(t1, hi))
    meets = t0 <= t1

    def to_box(p):
        return safe_norm(jnp.maximum(jnp.abs(p) - half, 0.0))

    def to_segment(p):
        dd = jnp.sum(d * d, axis=-1)
        s = jnp.sum((p - a) * d, axis=-1) / jnp.where(dd > 0, dd, 1.0)
        s = jnp.where(dd > 0, jnp.clip(s, 0.0, 1.0), 0.0)
        return safe_norm(p - (a + s[..., None] * d))

    best = jnp.minimum(to_box(a), to_box(b))
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            corner = jnp.stack([sx * half[..., 0], sy * half[..., 1]], -1)
            best = jnp.minimum(best, to_segment(corner))
    return jnp.where(meets, 0.0, best)


def _obstacle_check(obstacles, q0, q1, s0, s1, valid, radius, eps):
    """[M - 1] bool: segments q0-q1 over [s0, s1] clear of every obstacle."""
    times, centres = obstacles.times, obstacles.centres  # [O, K], [O, K, 2]
    o, k = times.shape
    big = jnp.float32(jnp.inf)
    # Pieces j = 0..K: between knots j - 1 and j (outside: held still).
    lo_knot = jnp.concatenate([jnp.full((o, 1), -big), times], axis=1)
    hi_knot = jnp.concatenate([times, jnp.full((o, 1), big)], axis=1)
    lo = jnp.maximum(s0[:, None, None], lo_knot[None])  # [S, O, K + 1]
    hi = jnp.minimum(s1[:, None, None], hi_knot[None])
    active = (lo <= hi) & valid[:, None, None]
    lo = jnp.where(active, lo, s0[:, None, None])
    hi = jnp.where(active, hi, s0[:, None, None])

    dt = (s1 - s0)[:, None, None]

    def robot_at(t, jump_end):
        # A segment of no duration is a jump: its start at the instant's
        # lower end, its end at the upper one, so all of it is checked.
        f = (t - s0[:, None, None]) / jnp.where(dt > 0, dt, 1.0)
        f = jnp.clip(jnp.where(dt > 0, f, jump_end), 0.0, 1.0)
        return q0[:, None, None, :] + f[..., None] * (q1 - q0)[:, None, None]

    def obstacle_at(t):
        # Piece j runs from knot max(j - 1, 0) to knot min(j, K - 1).
        j = jnp.arange(k + 1)
        i0 = jnp.clip(j - 1, 0, k - 1)
        i1 = jnp.clip(j, 0, k - 1)
        ta, tb = times[:, i0], times[:, i1]  # [O, K + 1]
        ca, cb = centres[:, i0], centres[:, i1]  # [O, K + 1, 2]
        span = tb - ta
        f = jnp.where(
            span[None] > 0,
            (t - ta[None]) / jnp.where(span > 0, span, 1.0)[None],
            0.0,
        )
        f = jnp.clip(f, 0.0, 1.0)
        return ca[None] + f[..., None] * (cb - ca)[None]

    rel0 = robot_at(lo, 0.0) - obstacle_at(lo)
    rel1 = robot_at(hi, 1.0) - obstacle_at(hi)
    half = jnp.broadcast_to(obstacles.half[None, :, None, :], rel0.shape)
    dist = _segment_box_distance(rel0, rel1, half)
    dist = dist - obstacles.rounding[None, :, None]
    clear = (dist > radius + eps) | ~active
    return jnp.all(clear, axis=(1, 2))


def check_timed(
    timed: TimedMap,
    waypoints: jax.Array,
    count,
    times: jax.Array,
    radius,
    *,
    trace_steps: int = 8,
    dense_samples: int = 32,
    window: int = 1,
) -> TimedCheck:
    """Certifies a timed trajectory against the time-indexed field.

    The robot moves linearly from waypoint i (at times[i]) to waypoint
    i + 1 (at times[i + 1]). Each segment is certified, for every instant
    of its time span, against the grid frame holding then (the part of the
    segment traversed while a frame holds is certified in that frame, with
    the closed time intervals, so an instant on a boundary is checked in
    both frames) and against each moving obstacle exactly.

    Args:
      timed: a `TimedMap`.
      waypoints: [M, 2] world metres; entries >= count are padding.
      count: [] int32 valid waypoints (>= 2 for `ok`; a robot standing
        still is the same waypoint twice with two times).
      times: [M] non-decreasing seconds (`time_trajectory`), float32,
        within +-`MAX_TIME_S`. Equal times make a jump: the whole segment
        is checked at that instant.
      radius: [] robot radius, metres.
      trace_steps, dense_samples, window: static, the segment certificate
        (as `collision.certify_segments`).

    Returns:
      `TimedCheck`; `ok` is never True for a trajectory that comes within
      `radius` of an obstacle at the moment it passes (nor for one whose
      times decrease, are not finite or lie beyond +-`MAX_TIME_S`).

    Raises:
      ValueError: for a concrete radius that is negative or not finite,
        waypoints not [M, 2] or times not [M].
    """
    waypoints = jnp.asarray(waypoints)
    times = jnp.asarray(times)
    _check_timed_map(timed)
    _check_waypoints(waypoints)
    m = waypoints.shape[0]
    if times.shape != (m,):
        raise ValueError(f"times has shape {times.shape}, expected [{m}]")
    check_radius(radius)
    q = jnp.asarray(waypoints, jnp.float32)
    times = jnp.asarray(times, jnp.float32)
    count = jnp.clip(jnp.asarray(count, jnp.int32), 1, m)
    # A traced negative radius counts as 0 (NaN certifies nothing).
    radius = jnp.maximum(jnp.asarray(radius, jnp.float32), 0.0)
    q0, q1 = q[:-1], q[1:]
    s0, s1 = times[:-1], times[1:]
    valid = jnp.arange(m - 1) < count - 1
    sane = (
        (jnp.abs(s0) <= MAX_TIME_S) & (jnp.abs(s1) <= MAX_TIME_S) & (s1 >= s0)
    )
    base = timed.base
    eps = cell_margin(base.sdf.shape) * base.resolution

    # Grid frames: the part of each segment in each frame's time span.
    t_frames = timed.times
    f_lo = jnp.concatenate([jnp.full((1,), -jnp.inf), t_frames[1:]])
    f_hi = jnp.concatenate([t_frames[1:], jnp.full((1,), jnp.inf)])
    lo = jnp.maximum(s0[None], f_lo[:, None])  # [T, M - 1]
    hi = jnp.minimum(s1[None], f_hi[:, None])
    active = (lo <= hi) & valid[None]
    dt = s1 - s0

    def at(t):
        f = jnp.where(dt > 0, (t - s0) / jnp.where(dt > 0, dt, 1.0), 0.0)
        f = jnp.clip(jnp.where(jnp.isfinite(f), f, 0.0), 0.0, 1.0)
        return q0 + f[..., None] * (q1 - q0)

    # A segment of no duration is a jump: all of it holds at that instant.
    jump = (dt <= 0)[:, None]
    a = jnp.where(jump, q0, jax.vmap(at)(jnp.where(active, lo, s0[None])))
    b = jnp.where(jump, q1, jax.vmap(at)(jnp.where(active, hi, s0[None])))

    def per_frame(frame, a_f, b_f, act):
        return certify_segments(
            frame,
            a_f,
            b_f,
            radius,
            trace_steps=trace_steps,
            dense_samples=dense_samples,
            buffer_size=m - 1,
            window=window,
            active=act,
            exact_chunk=PATH_EXACT_CHUNK,
        )

    checks = jax.vmap(per_frame)(timed.frames, a, b, active)
    # Every instant lies in some frame's closed span, so a sane segment is
    # active in at least one frame.
    frame_ok = jnp.all(checks.free | ~active, axis=0)
    free = frame_ok & sane
    if timed.obstacles.times.shape[0]:
        free = free & _obstacle_check(
            timed.obstacles, q0, q1, s0, s1, valid, radius, eps
        )
    free = free & valid
    ok = jnp.all(free | ~valid) & jnp.all(jnp.isfinite(q[:1]))
    ok = ok & jnp.all(jnp.where(valid, sane, True)) & (count >= 2)
    return TimedCheck(free=free, ok=ok, overflow=jnp.any(checks.overflow))


def timed_trajectory_cost(
    waypoints: jax.Array,
    timed: TimedMap,
    weights: SmoothingWeights = DEFAULT_WEIGHTS,
    *,
    speed,
    t0=0.0,
    radius=0.0,
    temperature=DEFAULT_TEMPERATURE,
    softness=DEFAULT_SOFTNESS,
    lipschitz: bool = True,
) -> jax.Array:
    """Eq. 2's cost with the safety term read from Phi(tau(t), t).

    As `smoothing.trajectory_cost`, but each probe (waypoint or segment
    midpoint) reads `timed_distance` at the time the robot passes it when
    moving at `speed` from t0 along the waypoints (times from the current
    waypoints; no gradient flows through the time).

    Args:
      waypoints: [M, 2] world metres.
      timed: a `TimedMap`.
      weights: `SmoothingWeights`.
      speed: [] metres per second.
      t0: [] start time, seconds.
      radius, temperature, softness, lipschitz: as `trajectory_cost`.

    Returns:
      [] cost in metres.
    """
    _check_waypoints(waypoints)
    _check_timed_map(timed)
    check_cost_parameters(weights, radius, temperature, softness)
    _check_start_time(t0)
    q = jnp.asarray(waypoints, jnp.float32)
    return _cost(
        q,
        _timed_field(timed, q, speed, t0),
        weights,
        radius,
        temperature,
        softness,
        lipschitz,
    )


def _timed_field(timed, q, speed, t0):
    """Distance lookup for `_cost`'s probes: waypoints, then midpoints."""
    m = q.shape[0]
    t = jax.lax.stop_gradient(time_trajectory(q, m, speed, t0))
    probe_t = jnp.concatenate([t, 0.5 * (t[1:] + t[:-1])])

    def field(xy):
        return timed_distance(timed, xy, probe_t)

    return field


def smooth_timed_path(
    waypoints: jax.Array,
    timed: TimedMap,
    *,
    speed,
    t0=0.0,
    optimizer=None,
    steps: int = 200,
    weights: SmoothingWeights = DEFAULT_WEIGHTS,
    radius=0.0,
    temperature=DEFAULT_TEMPERATURE,
    softness=DEFAULT_SOFTNESS,
    lipschitz: bool = True,
) -> SmoothResult:
    """`smoothing.smooth_path` with the time-indexed safety term.

    Minimises `timed_trajectory_cost` over the interior waypoints (the same
    loop: optax inside `lax.scan`, endpoints pinned, best iterate kept).
    The result is not certified: time it and run `check_timed`.

    Args:
      waypoints: [M, 2] world metres.
      timed: a `TimedMap`.
      speed: [] metres per second; t0: [] start time, seconds.
      optimizer, steps, weights, radius, temperature, softness, lipschitz:
        as `smoothing.smooth_path`.

    Returns:
      `SmoothResult`.
    """
    _check_waypoints(waypoints)
    _check_timed_map(timed)
    check_cost_parameters(weights, radius, temperature, softness)
    check_steps(steps)
    check_optimizer(optimizer)
    _check_start_time(t0)
    q = jnp.asarray(waypoints, jnp.float32)

    def cost(p):
        return _cost(
            p,
            _timed_field(timed, p, speed, t0),
            weights,
            radius,
            temperature,
            softness,
            lipschitz,
        )

    return _minimise(q, cost, optimizer, steps)
