"""Quality metrics of one padded path (paper IV.B1 and its constraints).

A padded path is `points` [P, 2] float32 world metres with `count` [] int32
valid vertices; entries at index >= count are padding and are ignored
whatever they hold (NaN included): before anything is computed they are
replaced by the last valid vertex, which turns every padding segment into a
zero-length one. Zero-length segments carry no heading, so the angular
metrics drop them and measure the turn between consecutive segments that
do have a length (a polyline with a repeated vertex has the same
smoothness and curvature as the same polyline without it).

Every function works on one path; `jax.vmap` lifts it to a batch::

    m = jax.vmap(path_metrics, in_axes=(None, 0, 0))(grid_map, paths, counts)
    ok = m.clearance_ok & m.curvature_ok

The paper's constraints (Section III.A) are the defaults of `path_metrics`:
clearance of at least 0.5 m and a maximum curvature below 0.3 1/m.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .collision import CollisionField, clearance_lower_bound
from .maps import GridMap, round_product

# Segments no longer than this (metres) count as zero-length: their heading
# is undefined and they are skipped by the angular metrics.
MIN_SEGMENT_M = 1e-6


class PathMetrics(NamedTuple):
    """Metrics of one path (vmap adds leading axes)."""

    length: jax.Array  # [], float32, metres
    smoothness: jax.Array  # [], float32, degrees of heading change per metre
    # [], float32, metres: the least certified clearance at the sampled
    # points (between samples it can be up to half their spacing lower)
    min_clearance: jax.Array
    max_curvature: jax.Array  # [], float32, 1/m
    clearance_ok: jax.Array  # [], bool, min_clearance >= min_clearance_m
    curvature_ok: jax.Array  # [], bool, max_curvature < max_curvature_per_m


def as_path(points, count) -> jax.Array:
    """`points` as a float array (float32 at least), checked.

    Raises:
      ValueError: for points not [P, 2] with P >= 1 or a count that is
        not a scalar.
    """
    points = jnp.asarray(points)
    points = points.astype(jnp.promote_types(points.dtype, jnp.float32))
    if points.ndim != 2 or points.shape[-1] != 2 or points.shape[0] < 1:
        raise ValueError(
            f"points must have shape [P, 2] with P >= 1, got {points.shape}"
        )
    if jnp.ndim(count) != 0:
        raise ValueError(
            f"count must be a scalar, got shape {jnp.shape(count)}"
        )
    return points


def _clean(points: jax.Array, count) -> tuple[jax.Array, jax.Array]:
    """Padding replaced by the last valid vertex.

    Args:
      points: [P, 2] world metres.
      count: [] int, valid vertices.

    Returns:
      (pts, count): pts [P, 2] with pts[i] = points[count - 1] for
      i >= count (zeros everywhere when count <= 0), count [] int32 clipped
      to [0, P].
    """
    points = as_path(points, count)
    p = points.shape[0]
    count = jnp.clip(jnp.asarray(count, jnp.int32), 0, p)
    last = points[jnp.maximum(count - 1, 0)]
    valid = jnp.arange(p) < count
    pts = jnp.where(valid[:, None], points, last[None, :])
    pts = jnp.where(count > 0, pts, jnp.zeros_like(pts))
    return pts, count


def _ordered_sum(x: jax.Array) -> jax.Array:
    """Sum over the last axis in a fixed pairwise order.

    Only elementwise additions, so the result has the same bits whatever
    the batch shape around it (XLA may order a reduction differently for
    another shape, and a sharded batch has another shape per device).
    """
    n = x.shape[-1]
    size = 1 << max(0, (n - 1).bit_length())
    x = jnp.pad(x, [(0, 0)] * (x.ndim - 1) + [(0, size - n)])
    while x.shape[-1] > 1:
        x = x[..., 0::2] + x[..., 1::2]
    return x[..., 0]


def _norm(delta: jax.Array) -> jax.Array:
    """|delta| of [..., 2], zero gradient at 0, the same bits in any batch;
    NaN for a NaN component (a NaN vertex is never a zero-length segment).

    The squares are rounded before they are added (`maps.round_product`).
    """
    sq = round_product(delta * delta)
    sq = sq[..., 0] + sq[..., 1]
    zero = sq == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, sq)))


def _segments(pts: jax.Array, count: jax.Array):
    """Segment vectors, lengths and validity of a cleaned path.

    Returns:
      delta [P-1, 2], length [P-1] metres, valid [P-1] bool (both ends are
      valid vertices).
    """
    delta = pts[1:] - pts[:-1]
    length = _norm(delta)
    valid = jnp.arange(pts.shape[0] - 1) + 1 < count
    return delta, length, valid


def _turns(pts: jax.Array, count: jax.Array):
    """Turning angles between consecutive non-degenerate segments.

    For every segment j with a length, the previous segment with a length
    is found by a running maximum over segment indices; the turn at the
    vertex between them is the unsigned angle between their directions.

    Returns:
      angle [P-1] radians (turn on arrival at segment j), local [P-1] metres
      (mean length of the two segments), has_turn [P-1] bool.
    """
    delta, length, valid = _segments(pts, count)
    n = delta.shape[0]
    if n == 0:
        empty = jnp.zeros((0,), pts.dtype)
        return empty, empty, jnp.zeros((0,), bool)
    real = valid & (length > MIN_SEGMENT_M)
    idx = jnp.arange(n)
    marked = jnp.where(real, idx, -1)
    # prev[j]: index of the last real segment strictly before j (or -1).
    running = jax.lax.cummax(marked, axis=0)
    prev = jnp.concatenate([jnp.full((1,), -1, running.dtype), running[:-1]])
    has_turn = real & (prev >= 0)
    prev_c = jnp.maximum(prev, 0)
    a = delta[prev_c]
    b = delta
    # Products rounded before they are combined, as in `_norm`.
    ab = round_product(a * b)
    ab_swap = round_product(a * b[:, ::-1])
    cross = ab_swap[:, 0] - ab_swap[:, 1]
    dot = ab[:, 0] + ab[:, 1]
    # Where no turn is measured both may be zero; atan2(0, 0) is 0 anyway,
    # and the value is masked out.
    angle = jnp.abs(jnp.arctan2(cross, dot))
    angle = jnp.where(has_turn, angle, 0.0)
    local = 0.5 * (length[prev_c] + length)
    return angle, local, has_turn


def path_length(points: jax.Array, count) -> jax.Array:
    """Length of a padded polyline.

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, number of valid vertices (static shape, traced value).

    Returns:
      [] float32 metres, the sum of the valid segment lengths (0 for
      count <= 1).

    Examples:
      >>> import jax.numpy as jnp
      >>> pts = jnp.array([[0.0, 0.0], [3.0, 4.0], [jnp.nan, 0.0]])
      >>> float(path_length(pts, 2))
      5.0
    """
    pts, count = _clean(points, count)
    _, length, valid = _segments(pts, count)
    return _ordered_sum(jnp.where(valid, length, 0.0))


def smoothness(points: jax.Array, count) -> jax.Array:
    """The paper's smoothness: total heading change per metre of path.

    The absolute turning angles at the interior vertices, in degrees, summed
    and divided by the path length. Zero-length segments are skipped (the
    turn is measured between consecutive segments that have a length).

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, number of valid vertices.

    Returns:
      [] float32 deg/m; 0 for a straight path, for fewer than 3 vertices and
      for a path of zero length.
    """
    pts, count = _clean(points, count)
    angle, _, _ = _turns(pts, count)
    _, length, valid = _segments(pts, count)
    total = _ordered_sum(jnp.where(valid, length, 0.0))
    turn = jnp.degrees(_ordered_sum(angle))
    return jnp.where(total > 0, turn / jnp.where(total > 0, total, 1.0), 0.0)


def max_curvature(points: jax.Array, count) -> jax.Array:
    """Largest discrete curvature over the interior vertices.

    At a vertex the curvature is the turning angle divided by the mean of
    the lengths of the two adjacent segments (zero-length segments are
    skipped, as in `smoothness`).

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, number of valid vertices.

    Returns:
      [] float32 1/m; 0 when there is no interior vertex.
    """
    pts, count = _clean(points, count)
    angle, local, has_turn = _turns(pts, count)
    kappa = angle / jnp.where(has_turn, local, 1.0)
    return jnp.max(jnp.where(has_turn, kappa, 0.0), initial=0.0)


def min_clearance(
    grid_map: GridMap,
    points: jax.Array,
    count,
    samples_per_segment: int = 8,
    window: int = 2,
    *,
    field: CollisionField | None = None,
) -> jax.Array:
    """Smallest certified clearance at points sampled along the path.

    Each valid segment is split into `samples_per_segment` equal parts and
    `collision.clearance_lower_bound` is evaluated at every division point
    (both vertices included). Every value is a certified lower bound on the
    distance from that point to the obstacles, so the result never exceeds
    the true minimum over the samples. Between two samples the true
    distance can be lower by at most half the sample spacing (the distance
    is 1-Lipschitz); use `collision.certify_segments` for a certificate that
    covers every point of a segment.

    Args:
      grid_map: a single map.
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, number of valid vertices.
      samples_per_segment: static number of parts per segment (>= 1).
      window: static half-width in cells of the exact window of the bound.
      field: optional `collision.collision_field(grid_map, window)` (the
        same result, faster).

    Returns:
      [] float32 metres (0 at or inside obstacles); +inf for count == 0.
    """
    if samples_per_segment < 1:
        raise ValueError(
            f"samples_per_segment={samples_per_segment} must be >= 1"
        )
    pts, count = _clean(points, count)
    p = pts.shape[0]
    queries, ok = pts, jnp.arange(p) < count
    if samples_per_segment > 1 and p > 1:
        delta, _, valid = _segments(pts, count)
        t = jnp.arange(1, samples_per_segment) / samples_per_segment
        samples = pts[:-1, None, :] + t[None, :, None] * delta[:, None, :]
        inner = jnp.broadcast_to(valid[:, None], samples.shape[:2])
        queries = jnp.concatenate([queries, samples.reshape(-1, 2)])
        ok = jnp.concatenate([ok, inner.reshape(-1)])
    # One bound evaluation for the vertices and the samples together.
    d = clearance_lower_bound(grid_map, queries, window, field=field)
    return jnp.min(jnp.where(ok, d, jnp.inf), initial=jnp.inf)


def path_metrics(
    grid_map: GridMap,
    points: jax.Array,
    count,
    *,
    min_clearance_m=0.5,
    max_curvature_per_m=0.3,
    samples_per_segment: int = 8,
    window: int = 2,
) -> PathMetrics:
    """All metrics of one padded path and the paper's constraints.

    Args:
      grid_map: a single map.
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, number of valid vertices.
      min_clearance_m: [] required clearance in metres (paper: 0.5 m;
        traced).
      max_curvature_per_m: [] curvature bound in 1/m, strict (paper: 0.3;
        traced).
      samples_per_segment: static, see `min_clearance`.
      window: static, see `min_clearance`.

    Returns:
      A `PathMetrics` of scalars; every figure is NaN (and both flags
      False) when a valid vertex is not finite.
    """
    clearance = min_clearance(
        grid_map, points, count, samples_per_segment, window
    )
    # The turn figures skip degenerate segments, which would hide a NaN.
    finite = jnp.all(jnp.isfinite(_clean(points, count)[0]))
    nan = jnp.float32(jnp.nan)
    kappa = jnp.where(finite, max_curvature(points, count), nan)
    return PathMetrics(
        length=path_length(points, count),
        smoothness=jnp.where(finite, smoothness(points, count), nan),
        min_clearance=clearance,
        max_curvature=kappa,
        clearance_ok=clearance >= min_clearance_m,
        curvature_ok=kappa < max_curvature_per_m,
    )
