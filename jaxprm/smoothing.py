"""Path smoothing: the paper's Eq. 2 trajectory cost and its optimisation.

The paper (Eq. 2) scores a trajectory tau by

    w1 * int |tau'(t)| dt  +  w2 * max_t 1 / d(tau(t))  +  w3 * int kappa^2 dt

(path length, safety margin, smoothness), with d the distance to the
obstacles and kappa the curvature. `trajectory_cost` discretises it on a
polyline of M waypoints q_0..q_{M-1} (world metres):

* length: sum_i |q_{i+1} - q_i|, with a norm whose gradient is finite (0) at
  coincident waypoints;
* safety: the distance field (bilinear lookup of `GridMap.sdf`, metres)
  minus the robot `radius` is read at the M waypoints and the M - 1
  segment midpoints (probes h_i = |q_{i+1} - q_i| / 2 apart along the
  path). A maximum over those points alone misses an obstacle corner that
  pokes between two probes, and with M = 128 on a path of several hundred
  metres the probes are metres apart. So by default (`lipschitz=True`)
  each half-segment between probes a and b gets the lower bound that the
  distance's 1-Lipschitz property gives for every point between them,

      d = (d_a + d_b - h) / 2,

  2(M - 1) values that stand for the whole polyline (the probe values
  themselves with `lipschitz=False`). 1/d has a pole at d = 0 and the
  wrong sign below, so d is replaced by the smooth hinge

      d_eff = (d + sqrt(d^2 + 4 s^2)) / 2      (s = `softness`, metres)

  (s times the squareplus of d / s): d_eff = d + O(s^2 / d) for d >> s,
  d_eff = s at d = 0, d_eff ~ s^2 / |d| for d << -s. Hence 1 / d_eff ~ 1 / d
  away from obstacles, 1 / s at the radius, and it keeps growing (linearly,
  with slope 1 / s^2) as a point goes deeper; the value and its gradient
  are finite everywhere and smooth. The maximum is the log-sum-exp smooth
  maximum with temperature T (1/m):

      smax = T * log sum_j exp(phi_j / T),   phi_j = 1 / d_eff_j,

  an upper bound of the true maximum by at most T * log(n) for n values,
  whose gradient is a softmax-weighted mix of the worst values' gradients.
  The field measures distances between cell centres, so near an obstacle
  it reads up to about 0.7 cell more than the true distance; pass a
  `radius` with that margin where the clearance matters, and certify the
  result (`collision.certify_segments`) in any case;
* smoothness: the integral of kappa^2 over arc length, discretised at the
  interior vertices as sum_i (theta_i / l_i)^2 * l_i = sum_i theta_i^2 / l_i,
  with theta_i the signed turning angle at q_i (atan2 of the cross and dot
  products of the adjacent segments) and l_i the mean of their lengths (the
  arc length attributed to q_i). A turn next to a segment no longer than
  `metrics.MIN_SEGMENT_M` (1e-6 m: no heading) counts as 0.

Coincident waypoints, points on or inside obstacles and points off the map
give finite values and gradients. The cost is differentiable in the
waypoints, in the weights (a `SmoothingWeights` pytree of arrays) and in
the distance field `grid_map.sdf`.

`smooth_path` minimises the cost over the interior waypoints with any
`optax.GradientTransformation` inside `lax.scan`, endpoints pinned, and
returns the best iterate. The canonical pipeline for one shortcut path,
vmapped over a batch::

    waypoints = resample_path(points, count, 128)
    result = smooth_path(waypoints, grid_map, radius=r)
    # certify result.waypoints (collision.certify_segments) before use

`certified_bspline` is the alternative, optimisation-free smoother
(`smoothing="bspline"` in the planner): OMPL's B-spline corner cutting on
the shortcut path resampled with its vertices kept
(`resample_keeping_vertices`), each move certified. `bspline_path` is the
global fit without obstacles: a clamped uniform cubic B-spline with the
path's vertices as control points.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .maps import (
    GridMap,
    bilinear_cell,
    check_single_map,
    concrete_array,
    safe_norm,
    sdf_at,
)
from .metrics import MIN_SEGMENT_M, PathMetrics, as_path, path_metrics

# Temperature (1/m) of the log-sum-exp smooth maximum of 1/d_eff.
DEFAULT_TEMPERATURE = 0.1
# Softness s (metres) of the clearance hinge d_eff.
DEFAULT_SOFTNESS = 0.25
# Adam step size, metres per step: a tenth of a cell on 1 m maps, so 200
# steps can move a waypoint 20 m (0.02 leaves the warehouse paths 5 m
# longer after 200 steps, 0.2 gains 1 m more; see DEFAULT_WEIGHTS).
DEFAULT_LEARNING_RATE = 0.1
# The default step is at most this share of the mean waypoint spacing, so
# it scales down with short paths: a 0.1 m step on waypoints under a metre
# apart raises the cost more in its first steps than 200 steps win back
# (the input comes back unchanged). A thirtieth lowered the cost at every
# scale tried (paths of 1.8 m to 1 km); the cap binds from a spacing of
# 3 m, e.g. on every warehouse path longer than 381 m at M = 128.
DEFAULT_STEP_PER_SPACING = 1.0 / 30.0


class SmoothingWeights(NamedTuple):
    """Weights of the Eq. 2 trajectory cost (traced; a pytree of scalars).

    The cost is in metres of path length: `length` is dimensionless,
    `safety` multiplies 1/m (so it is in m^2) and `curvature` multiplies
    rad^2/m (so it is in m^2/rad^2).
    """

    length: Any  # [] w1, float
    safety: Any  # [] w2, float, m^2
    curvature: Any  # [] w3, float, m^2 / rad^2


# Chosen on maps/warehouse.yaml (897 x 550, 1 m cells) with 64 certified
# shortcut PRM paths of about 520 m resampled to 128 waypoints and 200 adam
# steps of 0.1 m (experiments/bench_smoothing.py). w1 = 1 puts the cost in
# metres of path. At a corner hugging an obstacle the length term pulls
# with about 2 sin(theta / 2) <= 2 per corner; the safety term pushes back
# with w2 / d_eff^2, shared by the few corners that tie for the maximum,
# so w2 = 16 m^2 settles the clearance bound d at roughly 1.5-2 m, i.e. a
# true clearance of about 1 m with probes 2 m apart. w3 = 4 m^2 / rad^2
# makes a 90 degree turn taken at one waypoint (4 m spacing) cost about
# 2.5 m, so the optimiser spreads turns over several waypoints. Measured
# there with radius 0 against the resampled input (means over the paths):
# length -3.2 % (519.7 -> 503.3 m), smoothness 0.63 -> 0.48 deg/m, max
# curvature 0.31 -> 0.13 1/m (the paper's bound of 0.3 met by 63 of 64
# paths, was 36), min clearance 1.02 -> 1.33 m, and >= 0.5 m on all 64
# paths (5 resampled inputs touched obstacles). With w2 = 8, 15 paths end below
# 0.5 m; w2 = 24 adds 0.2 m of clearance for 1 m of length; w3 = 2 or 8
# moves the max curvature to 0.16 or 0.10 1/m for +-0.5 m of length.
DEFAULT_WEIGHTS = SmoothingWeights(length=1.0, safety=16.0, curvature=4.0)


class SmoothResult(NamedTuple):
    """Result of `smooth_path` (vmap adds leading axes)."""

    waypoints: jax.Array  # [M, 2], float32, metres; the best iterate
    cost_history: jax.Array  # [steps], float32, cost of iterate k
    cost_before: jax.Array  # [], float32, cost of the input waypoints
    cost_after: jax.Array  # [], float32, cost of `waypoints`
    # `metrics.path_metrics` of `waypoints` on the map (length,
    # smoothness, certified least clearance, max curvature and the paper's
    # two constraints); None from `dynamic.smooth_timed_path`.
    metrics: PathMetrics | None = None


def _check_waypoints(waypoints) -> None:
    shape = np.shape(waypoints)
    if len(shape) != 2 or shape[-1] != 2:
        raise ValueError(f"waypoints must have shape [M, 2], got {shape}")
    if shape[0] < 2:
        raise ValueError(f"waypoints needs M >= 2 points, got M={shape[0]}")


def check_optimizer(optimizer) -> None:
    """Raises ValueError unless `optimizer` is None or an optax
    GradientTransformation (anything with callable init and update)."""
    if optimizer is not None and not (
        callable(getattr(optimizer, "init", None))
        and callable(getattr(optimizer, "update", None))
    ):
        raise ValueError(
            f"optimizer={optimizer!r} must be None or an optax "
            "GradientTransformation, e.g. optax.adam(0.1)"
        )


def check_steps(steps) -> None:
    """Raises ValueError unless `steps` is an int >= 0."""
    if not isinstance(steps, int | np.integer) or isinstance(steps, bool):
        raise ValueError(f"steps={steps!r} must be an int >= 0")
    if steps < 0:
        raise ValueError(f"steps={steps} must be >= 0")


def check_cost_parameters(weights, radius, temperature, softness) -> None:
    """Raises ValueError for a concrete cost parameter out of range.

    Weights and radius must be finite and >= 0, temperature and softness
    finite and > 0. Traced values are not checked (they are the caller's
    to validate, as `plan_batch` does on the host).
    """
    if len(weights) != 3:
        raise ValueError(
            f"weights must be (w1, w2, w3), got {len(weights)} values"
        )
    named = [
        *((f"weights.{n}", w, False) for n, w in zip(
            SmoothingWeights._fields, weights, strict=True
        )),
        ("radius", radius, False),
        ("temperature", temperature, True),
        ("softness", softness, True),
    ]  # fmt: skip
    for name, value, positive in named:
        arr = concrete_array(value)
        if arr is None:
            continue
        bad = ~np.isfinite(arr) | ((arr <= 0) if positive else (arr < 0))
        if np.any(bad):
            shown = arr.reshape(-1)[np.argmax(bad.reshape(-1))]
            raise ValueError(
                f"{name}={shown:g} must be finite and "
                f"{'> 0' if positive else '>= 0'}"
            )


def _corner_table(grid_map: GridMap, dtype) -> jax.Array:
    """The four bilinear corner values of every cell, [H * W, 4].

    Row r * W + c holds the field at (r, c), (r, c + 1), (r + 1, c) and
    (r + 1, c + 1), clamped at the last row and column as `maps.sdf_at`
    clamps them, so a lookup costs one gather of four adjacent values
    instead of four gathers. `smooth_path` builds it once, outside its
    loop; it is differentiable in the field.
    """
    s = jnp.pad(grid_map.sdf.astype(dtype), ((0, 1), (0, 1)), mode="edge")
    corners = [s[:-1, :-1], s[:-1, 1:], s[1:, :-1], s[1:, 1:]]
    return jnp.stack(corners, axis=-1).reshape(-1, 4)


def _field_from_table(
    grid_map: GridMap, table: jax.Array, xy: jax.Array
) -> jax.Array:
    """`maps.sdf_at` through a `_corner_table`: the same arithmetic.

    Tests hold it equal to `sdf_at`.

    Args:
      grid_map: a single map.
      table: [H * W, 4] from `_corner_table`.
      xy: [..., 2] world (x, y) in metres.

    Returns:
      [...] distance-field value in metres.
    """
    _, w = grid_map.shape
    i0, frac, excess = bilinear_cell(grid_map, xy)
    v = table[i0[..., 1] * w + i0[..., 0]]  # [..., 4]
    fx, fy = frac[..., 0], frac[..., 1]
    top = v[..., 0] * (1 - fx) + v[..., 1] * fx
    bottom = v[..., 2] * (1 - fx) + v[..., 3] * fx
    return top * (1 - fy) + bottom * fy - excess


def inverse_clearance(d: jax.Array, softness) -> jax.Array:
    """1 / d_eff with d_eff = (d + sqrt(d^2 + 4 s^2)) / 2, computed stably.

    Args:
      d: [...] clearance beyond the robot radius, metres (any sign).
      softness: [] s > 0, metres.

    Returns:
      [...] 1/m, positive, finite and smooth: about 1/d for d >> s, 1/s at
      d = 0, (|d| + sqrt(d^2 + 4 s^2)) / (2 s^2) ~ |d| / s^2 for d << 0.
    """
    s = jnp.asarray(softness, d.dtype)
    root = jnp.sqrt(d * d + 4.0 * s * s)
    # Two algebraically equal forms, each free of cancellation on its side.
    above = 2.0 / (jnp.maximum(d, 0.0) + root)
    below = (root - jnp.minimum(d, 0.0)) / (2.0 * s * s)
    return jnp.where(d > 0, above, below)


def _turning_angles(waypoints: jax.Array):
    """Signed turning angles and local arc lengths at interior vertices.

    Returns:
      theta [M-2] radians (0 next to a zero-length segment), local [M-2]
      metres (guarded to 1 where theta is forced to 0), seg [M-1] metres.
    """
    delta = waypoints[1:] - waypoints[:-1]
    seg = safe_norm(delta)
    a, b = delta[:-1], delta[1:]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = jnp.sum(a * b, axis=-1)
    degenerate = (seg[:-1] <= MIN_SEGMENT_M) | (seg[1:] <= MIN_SEGMENT_M)
    # atan2 has no gradient at (0, 0): feed it (0, 1) there instead.
    theta = jnp.arctan2(
        jnp.where(degenerate, 0.0, cross), jnp.where(degenerate, 1.0, dot)
    )
    local = jnp.where(degenerate, 1.0, 0.5 * (seg[:-1] + seg[1:]))
    return theta, local, seg


def trajectory_cost(
    waypoints: jax.Array,
    grid_map: GridMap,
    weights: SmoothingWeights = DEFAULT_WEIGHTS,
    *,
    radius=0.0,
    temperature=DEFAULT_TEMPERATURE,
    softness=DEFAULT_SOFTNESS,
    lipschitz: bool = True,
) -> jax.Array:
    """The paper's Eq. 2 cost of a polyline (see the module docstring).

    Args:
      waypoints: [M, 2] world metres, M >= 2 static.
      grid_map: a single map; differentiable in `grid_map.sdf`.
      weights: `SmoothingWeights` (w1, w2, w3), scalars or [] arrays.
      radius: [] robot radius in metres, subtracted from the distance field.
      temperature: [] T > 0 of the smooth maximum, 1/m.
      softness: [] s > 0 of the clearance hinge, metres.
      lipschitz: static; True (default) bounds the distance over each
        half-segment from the probes at its ends, False uses the values at
        the waypoints and midpoints themselves.

    Returns:
      [] cost in metres (dtype of the waypoints, at least float32):
      w1 * length + w2 * smax(1 / d_eff) + w3 * sum(theta^2 / l).

    Raises:
      ValueError: if waypoints is not [M, 2] with M >= 2.

    Examples:
      >>> import numpy as np, jax.numpy as jnp
      >>> m = GridMap.from_occupancy(np.zeros((10, 10), bool))
      >>> q = jnp.array([[2.0, 5.0], [5.0, 5.0], [8.0, 5.0]])
      >>> c = trajectory_cost(q, m, SmoothingWeights(1.0, 0.0, 1.0))
      >>> round(float(c), 4)
      6.0
    """
    _check_waypoints(waypoints)
    check_single_map(grid_map, "trajectory_cost")
    check_cost_parameters(weights, radius, temperature, softness)
    dtype = jnp.result_type(waypoints, grid_map.sdf, jnp.float32)
    q = jnp.asarray(waypoints, dtype)
    return _cost(
        q,
        lambda xy: sdf_at(grid_map, xy),
        weights,
        radius,
        temperature,
        softness,
        lipschitz,
    )


def _cost(q, field, weights, radius, temperature, softness, lipschitz):
    """`trajectory_cost` with the distance lookup `field` (xy -> metres)."""
    dtype = q.dtype
    w1, w2, w3 = (jnp.asarray(w, dtype) for w in weights)
    theta, local, seg = _turning_angles(q)
    length = jnp.sum(seg)

    mid = 0.5 * (q[1:] + q[:-1])
    probe = jnp.concatenate([q, mid], axis=0)  # [2M-1, 2]
    d = field(probe) - jnp.asarray(radius, dtype)
    if lipschitz:
        # Lower bound over each half-segment between two probes a distance
        # h apart: min_t max(d_a - t, d_b - (h - t)) = (d_a + d_b - h) / 2.
        m = q.shape[0]
        d_vertex, d_mid = d[:m], d[m:]
        half = 0.5 * seg
        d = jnp.concatenate(
            [
                0.5 * (d_vertex[:-1] + d_mid - half),
                0.5 * (d_vertex[1:] + d_mid - half),
            ]
        )
    phi = inverse_clearance(d, softness)
    t = jnp.asarray(temperature, dtype)
    safety = t * jax.nn.logsumexp(phi / t)

    bending = jnp.sum(theta * theta / local)
    return w1 * length + w2 * safety + w3 * bending


def smooth_path(
    waypoints: jax.Array,
    grid_map: GridMap,
    *,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 200,
    weights: SmoothingWeights = DEFAULT_WEIGHTS,
    radius=0.0,
    temperature=DEFAULT_TEMPERATURE,
    softness=DEFAULT_SOFTNESS,
    lipschitz: bool = True,
    min_clearance_m=0.5,
    max_curvature_per_m=0.3,
) -> SmoothResult:
    """Minimises `trajectory_cost` over the interior waypoints.

    Calls `optimizer.init` once and runs `optimizer.update` plus
    `optax.apply_updates` for `steps` iterations inside `lax.scan`. The
    optimizer is wrapped in `optax.apply_if_finite`, so a step with a
    non-finite gradient is skipped (and an update that would make the
    waypoints non-finite is dropped). Both endpoints stay bit-exact: the
    objective re-inserts them (so their gradient is exactly 0) and they are
    re-inserted after each update (weight decay and the like cannot move
    them). The best iterate seen, the input included, is returned, so
    `cost_after <= cost_before` whenever the input's cost is finite.

    Every `optax.GradientTransformation` works (adam, sgd with a schedule,
    chains). Optimizers that need the value, the gradient or the objective
    at update time (`optax.lbfgs`, `optax.scale_by_zoom_linesearch`) get
    them as the extra arguments `value`, `grad` and `value_fn`.

    Args:
      waypoints: [M, 2] float32 world metres, M >= 2 static; for instance
        `resample_path(points, count, M)`.
      grid_map: a single map.
      optimizer: static; default `default_optimizer(waypoints)`: Adam
        with a step of 0.1 m, or a thirtieth of the mean waypoint spacing
        where that is smaller (`default_step`).
      steps: static number of iterations (>= 0).
      weights: `SmoothingWeights` (traced).
      radius: [] robot radius in metres (traced).
      temperature: [] see `trajectory_cost` (traced).
      softness: [] see `trajectory_cost` (traced).
      lipschitz: static, see `trajectory_cost`.
      min_clearance_m, max_curvature_per_m: [] the constraints that
        `metrics` checks (the paper's 0.5 m and 0.3 1/m; traced).

    Returns:
      A `SmoothResult`. `cost_history[k]` is the cost of iterate k (k = 0
      the input), before its update; `metrics` are the result's length,
      smoothness, least clearance and curvature and whether the two
      constraints hold. The result is not certified: check it with
      `collision.certify_segments`.

    Raises:
      ValueError: for waypoints that are not [M, 2] with M >= 2, a batched
        map, a concrete cost parameter out of range, `steps` not an int
        >= 0 or an optimizer that is not a GradientTransformation.

    Examples:
      >>> import functools, jax, numpy as np, jax.numpy as jnp
      >>> m = GridMap.from_occupancy(np.zeros((12, 12), bool))
      >>> q = jnp.array([[2.0, 2.0], [4.0, 9.0], [10.0, 10.0]])
      >>> q = resample_path(q, 3, 16)
      >>> run = jax.jit(functools.partial(smooth_path, steps=50))
      >>> out = run(q, m)
      >>> bool(out.cost_after <= out.cost_before)
      True
    """
    _check_waypoints(waypoints)
    check_single_map(grid_map, "smooth_path")
    check_cost_parameters(weights, radius, temperature, softness)
    check_steps(steps)
    check_optimizer(optimizer)
    dtype = jnp.result_type(waypoints, grid_map.sdf, jnp.float32)
    waypoints = jnp.asarray(waypoints, dtype)
    table = _corner_table(grid_map, dtype)

    def field(xy):
        return _field_from_table(grid_map, table, xy)

    def cost(q):
        return _cost(
            q, field, weights, radius, temperature, softness, lipschitz
        )

    out = _minimise(waypoints, cost, optimizer, steps)
    figures = path_metrics(
        grid_map,
        out.waypoints,
        jnp.int32(waypoints.shape[0]),
        min_clearance_m=min_clearance_m,
        max_curvature_per_m=max_curvature_per_m,
    )
    return out._replace(metrics=figures)


def default_step(waypoints: jax.Array) -> jax.Array:
    """The default Adam step (metres) for `waypoints` [M, 2]: the smaller of
    `DEFAULT_LEARNING_RATE` and `DEFAULT_STEP_PER_SPACING` times the mean
    distance between consecutive waypoints (`DEFAULT_LEARNING_RATE` where
    that distance is not finite). Returns a [] array of the waypoints'
    dtype; no gradient flows through it."""
    q = jax.lax.stop_gradient(jnp.asarray(waypoints))
    spacing = jnp.mean(jnp.linalg.norm(q[1:] - q[:-1], axis=-1))
    cap = jnp.asarray(DEFAULT_LEARNING_RATE, q.dtype)
    step = jnp.minimum(cap, DEFAULT_STEP_PER_SPACING * spacing)
    return jnp.where(jnp.isfinite(step), step, cap)


def default_optimizer(waypoints: jax.Array) -> optax.GradientTransformation:
    """`optax.adam(default_step(waypoints))`: the smoother's default."""
    return optax.adam(default_step(waypoints))


def _minimise(waypoints, cost, optimizer, steps: int) -> SmoothResult:
    """The optimisation loop of `smooth_path` for any cost of [M, 2] points.

    Args:
      waypoints: [M, 2] initial waypoints (their dtype is kept).
      cost: waypoints -> [] cost; called with the endpoints pinned.
      optimizer: an `optax.GradientTransformation` or None
        (`default_optimizer(waypoints)`).
      steps: static number of iterations (>= 0).

    Returns:
      `SmoothResult`, as `smooth_path` describes it.
    """
    if optimizer is None:
        optimizer = default_optimizer(waypoints)
    # Never accept a non-finite update: the state would stay non-finite.
    tx = optax.apply_if_finite(optimizer, max_consecutive_errors=steps + 1)
    dtype = waypoints.dtype
    start, goal = waypoints[0], waypoints[-1]

    def pin(q):
        return q.at[0].set(start).at[-1].set(goal)

    def objective(q):
        return cost(pin(q))

    value_and_grad = jax.value_and_grad(objective)

    # steps + 1 evaluations: iterate k is scored at step k, and the last
    # one (the final iterate) is scored without an update. The objective
    # thus appears once in the compiled loop and nowhere outside it.
    def step(carry, k):
        q, opt_state, best_q, best_cost = carry
        value, grad = value_and_grad(q)
        better = (k == 0) | (value < best_cost)  # NaN never wins later
        best_q = jnp.where(better, q, best_q)
        best_cost = jnp.where(better, value, best_cost)
        updates, opt_state = tx.update(
            grad, opt_state, q, value=value, grad=grad, value_fn=objective
        )
        new_q = pin(optax.apply_updates(q, updates))
        keep = (k < steps) & jnp.all(jnp.isfinite(new_q))
        q = jnp.where(keep, new_q, q)
        return (q, opt_state, best_q, best_cost), value

    inf = jnp.asarray(jnp.inf, dtype)
    carry = (waypoints, tx.init(waypoints), waypoints, inf)
    (_, _, best_q, best_cost), values = jax.lax.scan(
        step, carry, jnp.arange(steps + 1)
    )
    return SmoothResult(
        waypoints=pin(best_q),
        cost_history=values[:steps],
        cost_before=values[0],
        cost_after=best_cost,
    )


def _check_path(points, count, num_waypoints: int) -> jax.Array:
    """`metrics.as_path(points, count)`, with M >= 2 checked."""
    if num_waypoints < 2:
        raise ValueError(f"num_waypoints={num_waypoints} must be >= 2")
    return as_path(points, count)


def _clean(points: jax.Array, count):
    """Padding (index >= count) replaced by the last valid vertex."""
    p = points.shape[0]
    count = jnp.clip(jnp.asarray(count, jnp.int32), 1, p)
    last = points[count - 1]
    valid = jnp.arange(p) < count
    return jnp.where(valid[:, None], points, last[None, :]), count


def _arc_lengths(points, count, num_waypoints: int):
    """A checked path with its padding cleaned, and its arc lengths.

    Returns:
      (points [P, 2], count, segment lengths [P - 1] (0 for the padding),
      cumulative arc length at each vertex [P]).
    """
    points = _check_path(points, count, num_waypoints)
    pts, count = _clean(points, count)
    seg = safe_norm(pts[1:] - pts[:-1])
    cum = jnp.concatenate([jnp.zeros((1,), seg.dtype), jnp.cumsum(seg)])
    return pts, count, seg, cum


def resample_path(points: jax.Array, count, num_waypoints: int) -> jax.Array:
    """Points evenly spaced by arc length along a padded polyline.

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored
        (NaN included).
      count: [] int32, valid vertices (>= 1; values below are read as 1).
      num_waypoints: static M >= 2.

    Returns:
      [M, 2] float32: point k at arc length k / (M - 1) of the valid part;
      the first and last are exactly points[0] and points[count - 1]. With
      count == 1 or a zero-length path every point is points[0].

    Raises:
      ValueError: for points that are not [P, 2] or M < 2.

    Examples:
      >>> import jax.numpy as jnp
      >>> pts = jnp.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
      >>> resample_path(pts, 3, 5)[:, 0].tolist()
      [0.0, 1.0, 2.0, 2.0, 2.0]
    """
    pts, count, seg, cum = _arc_lengths(points, count, num_waypoints)
    p = pts.shape[0]
    first, last = pts[0], pts[count - 1]
    if p == 1:
        return jnp.broadcast_to(first, (num_waypoints, 2))
    total = cum[-1]
    target = total * jnp.linspace(0.0, 1.0, num_waypoints, dtype=seg.dtype)
    i = jnp.searchsorted(cum, target, side="right") - 1
    i = jnp.clip(i, 0, p - 2)
    has_length = seg[i] > 0
    t = (target - cum[i]) / jnp.where(has_length, seg[i], 1.0)
    t = jnp.where(has_length, jnp.clip(t, 0.0, 1.0), 0.0)
    out = pts[i] + t[:, None] * (pts[i + 1] - pts[i])
    return out.at[0].set(first).at[-1].set(last)


def resample_keeping_vertices(
    points: jax.Array, count, num_waypoints: int
) -> jax.Array:
    """M points along a padded polyline, its vertices among them.

    Vertex j (arc length s_j of the total L) goes to index j + round((M -
    count) s_j / L), and the points between two vertices are evenly spaced
    on their segment: every point lies on the polyline, each new segment
    is part of an old one, so a certified free path stays free. With count
    > M the vertices do not fit and the points are `resample_path`'s,
    which cut the corners.

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, valid vertices (>= 1).
      num_waypoints: static M >= 2.

    Returns:
      [M, 2] float32; the vertices (count <= M) and both ends exact.

    Examples:
      >>> import jax.numpy as jnp
      >>> pts = jnp.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]])
      >>> resample_keeping_vertices(pts, 3, 5).tolist()
      [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0]]
    """
    pts, count, seg, cum = _arc_lengths(points, count, num_waypoints)
    p, m = pts.shape[0], num_waypoints
    first, last = pts[0], pts[count - 1]
    if p == 1:
        return jnp.broadcast_to(first, (m, 2))
    total = cum[-1]
    j = jnp.arange(p, dtype=jnp.int32)
    by_index = j.astype(seg.dtype) / jnp.maximum(count - 1, 1)
    share = jnp.where(
        total > 0, cum / jnp.where(total > 0, total, 1.0), by_index
    )
    spare = jnp.maximum(m - count, 0).astype(seg.dtype)
    at = j + jnp.round(spare * share).astype(jnp.int32)
    at = jnp.where(j < count, at, m + j)  # padding: never a segment start
    k = jnp.arange(m, dtype=jnp.int32)
    i = jnp.clip(jnp.searchsorted(at, k, side="right") - 1, 0, p - 2)
    i = jnp.minimum(i, jnp.maximum(count - 2, 0))
    span = jnp.maximum(at[i + 1] - at[i], 1).astype(seg.dtype)
    t = jnp.clip((k - at[i]).astype(seg.dtype) / span, 0.0, 1.0)
    out = pts[i] + t[:, None] * (pts[i + 1] - pts[i])
    out = out.at[0].set(first).at[-1].set(last)
    return jnp.where(count > m, resample_path(pts, count, m), out)


def certified_bspline(
    waypoints: jax.Array, segments_free, rounds: int
) -> jax.Array:
    """Corner cutting by OMPL's B-spline rule, each move certified.

    OMPL's `smoothBSpline` moves a vertex q_i to t_i = q_{i-1} / 4 + q_i / 2
    + q_{i+1} / 4 when both new segments q_{i-1}-t_i and t_i-q_{i+1} are
    valid. Here every round moves the odd interior waypoints, then the even
    ones (each half's neighbours stay put while it moves, so its checks
    are independent), all by one `segments_free` call per half. Where
    nothing blocks, the rounds smooth the waypoints with the [1/4, 1/2,
    1/4] mask again and again (uniform B-spline smoothing of the sampled
    path, of higher degree with every round): the corners are cut more
    each round, and without end the path would straighten between its
    fixed endpoints. Next to an obstacle a move that fails its check is
    not made, so a free input stays free. t_i lies in the triangle of
    q_{i-1}, q_i and q_{i+1}, so no move lengthens the path.

    Args:
      waypoints: [M, 2] world metres, a free path (e.g. the certified
        shortcut path through `resample_keeping_vertices`).
      segments_free: fn(a [S, 2], b [S, 2]) -> [S] bool, True where the
        segment a-b is certified free (`collision.certify_segments`).
      rounds: static number of rounds (>= 0).

    Returns:
      [M, 2]; the endpoints exact.
    """
    m = waypoints.shape[0]
    halves = [np.arange(1, m - 1, 2), np.arange(2, m - 1, 2)]
    halves = [sel for sel in halves if sel.size]
    if rounds == 0 or not halves:
        return waypoints

    def move(q, sel):
        prev, cur, nxt = q[sel - 1], q[sel], q[sel + 1]
        t = 0.25 * prev + 0.5 * cur + 0.25 * nxt
        free = segments_free(
            jnp.concatenate([prev, t]), jnp.concatenate([t, nxt])
        )
        ok = free[: sel.size] & free[sel.size :]
        return q.at[sel].set(jnp.where(ok[:, None], t, cur))

    def one_round(_, q):
        for sel in halves:
            q = move(q, sel)
        return q

    return jax.lax.fori_loop(0, rounds, one_round, waypoints)


def bspline_path(points: jax.Array, count, num_waypoints: int) -> jax.Array:
    """Clamped uniform cubic B-spline with the path vertices as control points.

    The curve starts at the first vertex, ends at the last, is tangent to
    the first and last segments and cuts every corner (OMPL's B-spline
    smoothing idea: a C2 curve through the path's corners). It lies in the
    convex hull of every four consecutive control points, so it never
    strays further from the polyline than the corners it cuts; it is not
    certified collision-free. With n = count control points the knot vector
    is [0, 0, 0, 0, 1/(n-3), ..., (n-4)/(n-3), 1, 1, 1, 1] and the curve is
    sampled at M parameter values u = k / (M - 1), evaluated with de Boor's
    algorithm over the padded control array (fixed shape, span from count).
    With count == 3 the curve is the quadratic one (the three vertices'
    Bezier curve, as a cubic by degree elevation); with count <= 2 it is the
    straight segment, evenly resampled (`resample_path`).

    Args:
      points: [P, 2] float32 world metres; entries >= count are ignored.
      count: [] int32, valid vertices (>= 1).
      num_waypoints: static M >= 2.

    Returns:
      [M, 2] float32; the first and last are exactly points[0] and
      points[count - 1].

    Raises:
      ValueError: for points that are not [P, 2] or M < 2.
    """
    points = _check_path(points, count, num_waypoints)
    pts, count = _clean(points, count)
    straight = resample_path(pts, count, num_waypoints)
    p = pts.shape[0]
    if p < 3:
        return straight
    first, last = pts[0], pts[count - 1]
    # Control points: the vertices, or for count == 3 the cubic form of the
    # quadratic Bezier curve, (P0, (P0 + 2 P1) / 3, (2 P1 + P2) / 3, P2).
    cap = max(p, 4)
    ctrl = jnp.concatenate([pts, jnp.broadcast_to(last, (cap - p, 2))], axis=0)
    elevated = jnp.stack(
        [
            pts[0],
            (pts[0] + 2.0 * pts[1]) / 3.0,
            (2.0 * pts[1] + pts[2]) / 3.0,
            pts[2],
        ]
    )
    quadratic = count == 3
    ctrl = jnp.where(quadratic, ctrl.at[:4].set(elevated), ctrl)
    n = jnp.where(quadratic, 4, count)
    n_spans = jnp.maximum(n - 3, 1).astype(pts.dtype)

    def knot(j):
        return jnp.clip((j - 3).astype(pts.dtype) / n_spans, 0.0, 1.0)

    u = jnp.linspace(0.0, 1.0, num_waypoints, dtype=pts.dtype)
    span = jnp.floor(u * n_spans).astype(jnp.int32) + 3
    span = jnp.clip(span, 3, jnp.maximum(n - 1, 3))  # [M]
    # de Boor: d_j = ctrl[span - 3 + j], j = 0..3.
    idx = span[:, None] - 3 + jnp.arange(4)[None, :]  # [M, 4]
    d = ctrl[jnp.clip(idx, 0, cap - 1)]  # [M, 4, 2]
    for r in range(1, 4):
        new = [d[:, j] for j in range(4)]
        for j in range(3, r - 1, -1):
            lo = knot(span + j - 3)
            hi = knot(span + j + 1 - r)
            den = hi - lo
            alpha = jnp.where(
                den > 0, (u - lo) / jnp.where(den > 0, den, 1.0), 0.0
            )
            new[j] = (1.0 - alpha)[:, None] * d[:, j - 1] + alpha[:, None] * d[
                :, j
            ]
        d = jnp.stack(new, axis=1)
    curve = d[:, 3]
    curve = curve.at[0].set(first).at[-1].set(last)
    return jnp.where(count <= 2, straight, curve)
