"""Path smoothing experiment: shortcut vs B-spline vs Eq. 2 gradient descent.

One command runs everything and writes experiments/results/smoothing/::

    python experiments/smoothing.py [--seeds 64] [--quick]

1. Plans `--seeds` seeds of the reference problem of three shipped maps
   (warehouse r = 0.5 m, cluttered r = 0.1 m, office r = 0.2 m) with
   `PlannerConfig(n_nodes=1000, k_max=10)` (astar-prm), all 3 x seeds
   problems in one batched call, and compares per map

   * shortcut: the planner's certified shortcut path;
   * bspline: the pipeline's B-spline smoother (`certified_bspline`,
     `PlannerConfig.bspline_rounds` rounds of OMPL's corner-cutting rule,
     each move certified) over the shortcut path resampled to 128
     waypoints that keep its vertices, then certified segment by segment
     with the planner's radius (fallback to the shortcut path where that
     fails, counted); beside it, uncertified, the clamped cubic B-spline
     of the shortcut path's vertices (`bspline_path`, the global fit);
   * gradient: `resample_path` to 128 waypoints, `smooth_path` (200 adam
     steps, DEFAULT_WEIGHTS, radius = planner radius), then the same
     certification and fallback.

   Lengths are compared with the shortest path of a disk robot from
   experiments/geodesic.py (a certified upper bound on the optimum L*).
2. Draws the warehouse paths and the smoother's cost curves.
3. Sweeps (w2, w3) (safety, curvature) on a 4 x 4 log grid (w1 = 1) on a
   training batch of warehouse paths.
4. Tunes log(w1, w2, w3) by gradient descent through the unrolled adam
   smoother (`jax.grad` through `smooth_path`'s `lax.scan`) on an outer
   loss (length / L* plus smooth hinges on clearance < 0.5 m and curvature
   > 0.3 1/m), and compares the result with the best grid point on
   held-out seeds (quality and wall time).
5. Writes table.md, results.json, paths.png, costs.png, sweep.png and
   tuning.png.

Every hot part is `jax.jit` of `jax.vmap` over paths (and weights); no
Python loop runs over paths. `--quick` shrinks seeds and steps for a check
and writes to experiments/results/quick/smoothing/ (not kept in git).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from script_support import jsonable, positive_int  # experiments/ is on the path

import jaxprm
from jaxprm.collision import certify_segments
from jaxprm.map_files import read_map_data
from jaxprm.maps import GridMap, safe_norm, world_to_pixel
from jaxprm.metrics import path_metrics
from jaxprm.smoothing import (
    DEFAULT_LEARNING_RATE,
    DEFAULT_WEIGHTS,
    SmoothingWeights,
    bspline_path,
    certified_bspline,
    resample_keeping_vertices,
    resample_path,
    smooth_path,
    trajectory_cost,
)

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "experiments" / "results" / "smoothing"
QUICK_DIR = ROOT / "experiments" / "results" / "quick" / "smoothing"
METHODS = ("shortcut", "bspline", "gradient")
BSPLINE_ROUNDS = jaxprm.PlannerConfig().bspline_rounds
PLAN_KEYS = (
    "success",
    "path",
    "count",
    "planner_length",
    "plan_seconds",
    "plan_first_seconds",
)
# The paper's constraints (Section III.A).
CLEARANCE_M = 0.5
CURVATURE_PER_M = 0.3


class MapSpec(NamedTuple):
    """A shipped map, its robot radius and its planner corridor width."""

    name: str
    path: str  # relative to the repository root
    radius: float  # metres
    corridor_width: float | None  # metres; None: planner default
    geodesic_cache: str  # relative to the repository root


MAPS = (
    MapSpec(
        "warehouse",
        "maps/warehouse.yaml",
        0.5,
        None,
        "experiments/results/geodesic_warehouse.json",
    ),
    # Its start and goal are connected up to a radius of about 0.6 m, but
    # through gaps that 1000 nodes do not find: at r = 0.5 m (and 0.25 m)
    # not one of 16 seeds succeeded (nor with 3000 or 4000 nodes at
    # 0.5 m); at 0.1 m about one seed in eight does.
    MapSpec(
        "cluttered",
        "maps/cluttered.yaml",
        0.1,
        None,
        "experiments/results/smoothing/geodesic_cluttered.json",
    ),
    # 0.05 m cells, 0.9 m doors: a 0.2 m robot. The default corridor (a
    # quarter of the 36 m start-goal distance) misses most doors; a 20 m
    # corridor doubles the success rate at 1000 nodes.
    MapSpec(
        "office",
        "maps/office.yaml",
        0.2,
        20.0,
        "experiments/results/smoothing/geodesic_office.json",
    ),
)


# --------------------------------------------------------------------------
# Batched pipeline pieces (jit of vmap; the map is a traced argument).
# --------------------------------------------------------------------------


def _pad_path(points: jax.Array, count, size: int):
    """A padded path widened to `size` entries (last vertex repeated)."""
    p = points.shape[0]
    if p >= size:
        return points[:size]
    last = points[jnp.maximum(count - 1, 0)]
    return jnp.concatenate(
        [points, jnp.broadcast_to(last, (size - p, 2))], axis=0
    )


def _chain_free(grid_map: GridMap, q: jax.Array, radius) -> jax.Array:
    """True iff every segment q[i] -> q[i + 1] is certified free."""
    check = certify_segments(grid_map, q[:-1], q[1:], radius)
    return jnp.all(check.free) & ~check.overflow


def _eq2_cost(grid_map, points, count, radius, m: int):
    """Eq. 2 cost (DEFAULT_WEIGHTS) of a path resampled to m waypoints."""
    q = resample_path(points, count, m)
    return trajectory_cost(q, grid_map, DEFAULT_WEIGHTS, radius=radius)


def _metrics(grid_map, points, count):
    return path_metrics(
        grid_map,
        points,
        count,
        min_clearance_m=CLEARANCE_M,
        max_curvature_per_m=CURVATURE_PER_M,
    )


@functools.partial(jax.jit, static_argnames=("m",))
def shortcut_batch(grid_map, paths, counts, radius, *, m: int):
    """Metrics and Eq. 2 cost of the shortcut paths, [B] each."""

    def one(points, count):
        return _metrics(grid_map, points, count), _eq2_cost(
            grid_map, points, count, radius, m
        )

    return jax.vmap(one)(paths, counts)


@functools.partial(jax.jit, static_argnames=("m",))
def bspline_batch(grid_map, paths, counts, radius, *, m: int):
    """Certified B-spline smoothing of each shortcut path, with fallback.

    Returns:
      (points [B, S, 2], counts [B], certified [B], metrics, cost [B],
      metrics of the uncertified global spline, its cost [B], whether it
      passes the certificate [B]), S = max(P, m).
    """
    size = max(paths.shape[1], m)

    def segments_free(a, b):
        return certify_segments(
            grid_map, a, b, radius, buffer_size=a.shape[0]
        ).free

    def one(points, count):
        on_path = resample_keeping_vertices(points, count, m)
        q = certified_bspline(on_path, segments_free, BSPLINE_ROUNDS)
        spline = bspline_path(points, count, m)
        m_count = jnp.int32(m)
        ok = _chain_free(grid_map, q, radius)
        fb = _pad_path(points, count, size)
        out = jnp.where(ok, _pad_path(q, m, size), fb)
        n = jnp.where(ok, m, count)
        return (
            out,
            n,
            ok,
            _metrics(grid_map, out, n),
            _eq2_cost(grid_map, out, n, radius, m),
            _metrics(grid_map, spline, m_count),
            _eq2_cost(grid_map, spline, m_count, radius, m),
            _chain_free(grid_map, spline, radius),
        )

    return jax.vmap(one)(paths, counts)


def _smooth_one(
    grid_map, points, count, radius, weights, m, steps, optimizer=None
):
    q0 = resample_path(points, count, m)
    return smooth_path(
        q0,
        grid_map,
        optimizer=optimizer,
        steps=steps,
        weights=weights,
        radius=radius,
    )


def differentiable_adam():
    """smooth_path's default adam on the warehouse paths (0.1 m: their
    waypoints lie more than 3 m apart) with eps_root, for outer gradients.

    optax.adam divides by sqrt(v); the pinned endpoints have v = 0, where
    sqrt has an infinite derivative, and reverse mode through the update
    then yields 0 * inf = NaN. eps_root = 1e-12 inside the root makes
    it finite and changes nothing else measurable (v is O(1) elsewhere).
    """
    return optax.adam(DEFAULT_LEARNING_RATE, eps_root=1e-12)


@functools.partial(jax.jit, static_argnames=("m", "steps"))
def gradient_batch(grid_map, paths, counts, radius, *, m: int, steps: int):
    """Gradient smoothing (DEFAULT_WEIGHTS) of each path, certified.

    Returns:
      (points [B, S, 2], counts [B], certified [B], metrics, cost [B],
      cost_history [B, steps], length of the smoothed (uncertified) path
      [B]).
    """
    size = max(paths.shape[1], m)

    def one(points, count):
        res = _smooth_one(
            grid_map, points, count, radius, DEFAULT_WEIGHTS, m, steps
        )
        ok = _chain_free(grid_map, res.waypoints, radius)
        fb = _pad_path(points, count, size)
        out = jnp.where(ok, _pad_path(res.waypoints, m, size), fb)
        n = jnp.where(ok, m, count)
        return (
            out,
            n,
            ok,
            _metrics(grid_map, out, n),
            _eq2_cost(grid_map, out, n, radius, m),
            res.cost_history,
            jnp.sum(safe_norm(res.waypoints[1:] - res.waypoints[:-1])),
        )

    return jax.vmap(one)(paths, counts)


# --------------------------------------------------------------------------
# The outer (tuning) objective.
# --------------------------------------------------------------------------

# Temperatures of the soft minimum of clearance (m) and the soft maximum of
# curvature (1/m): upper bounds on their bias of T * log(n).
CLEARANCE_T = 0.01
CURVATURE_T = 0.005
# Width of the smooth hinges, on the normalised violation.
HINGE_TAU = 0.02
# Penalty weights: a violation of 10% of a bound costs about as much as
# 10% of extra length.
PENALTY_CLEARANCE = 1.0
PENALTY_CURVATURE = 1.0
SAMPLES_PER_SEGMENT = 4


def _clearance_bound(grid_map: GridMap, xy: jax.Array, window: int = 2):
    """`collision.clearance_lower_bound` with gradients that stay finite.

    The same certified bound (the larger of the distance-field bound and
    the exact distance to the occupied squares of a (2w + 1)^2 window),
    with `safe_norm` in place of sqrt: the library version has NaN
    gradients (0 * inf through a masked sqrt(0)) at points whose own cell
    is in the window.
    """
    uv = world_to_pixel(grid_map, xy)
    sdf_cells = grid_map.sdf / grid_map.resolution
    h, w = sdf_cells.shape
    cell = jnp.round(uv)
    col = jnp.clip(cell[..., 0], 0, w - 1)
    row = jnp.clip(cell[..., 1], 0, h - 1)
    offset = jnp.stack([uv[..., 0] - col, uv[..., 1] - row], axis=-1)
    s = sdf_cells[row.astype(jnp.int32), col.astype(jnp.int32)]
    bound = s - math.sqrt(2.0) / 2.0 - safe_norm(offset)
    ci = cell.astype(jnp.int32)
    best = jnp.full(uv.shape[:-1], float(window), uv.dtype)
    for dr in range(-window, window + 1):
        for dc in range(-window, window + 1):
            r, c = ci[..., 1] + dr, ci[..., 0] + dc
            inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            value = sdf_cells[jnp.clip(r, 0, h - 1), jnp.clip(c, 0, w - 1)]
            occupied = ~inside | (value < 0)
            gap = jnp.stack(
                [
                    jnp.maximum(jnp.abs(uv[..., 0] - c) - 0.5, 0.0),
                    jnp.maximum(jnp.abs(uv[..., 1] - r) - 0.5, 0.0),
                ],
                axis=-1,
            )
            best = jnp.where(occupied, jnp.minimum(best, safe_norm(gap)), best)
    return jnp.maximum(jnp.maximum(bound, best), 0.0) * grid_map.resolution


def _soft_clearance(grid_map, q):
    """Soft minimum of the certified clearance bound along a polyline."""
    t = jnp.arange(SAMPLES_PER_SEGMENT) / SAMPLES_PER_SEGMENT
    d = q[1:] - q[:-1]
    pts = q[:-1, None, :] + t[None, :, None] * d[:, None, :]
    pts = jnp.concatenate([pts.reshape(-1, 2), q[-1:]], axis=0)
    c = _clearance_bound(grid_map, pts, 2)
    return -CLEARANCE_T * jax.nn.logsumexp(-c / CLEARANCE_T)


def _soft_curvature(q):
    """Soft maximum of the discrete curvature (turn / local arc length)."""
    d = q[1:] - q[:-1]
    seg = safe_norm(d)
    a, b = d[:-1], d[1:]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = jnp.sum(a * b, axis=-1)
    bad = (seg[:-1] <= 1e-6) | (seg[1:] <= 1e-6)
    theta = jnp.arctan2(jnp.where(bad, 0.0, cross), jnp.where(bad, 1.0, dot))
    local = jnp.where(bad, 1.0, 0.5 * (seg[:-1] + seg[1:]))
    kappa = jnp.sqrt(theta * theta + 1e-12) / local
    return CURVATURE_T * jax.nn.logsumexp(kappa / CURVATURE_T)


def _hinge(x):
    return HINGE_TAU * jax.nn.softplus(x / HINGE_TAU)


def outer_terms(grid_map, q, geodesic):
    """Soft outer loss terms of one smoothed polyline q [M, 2].

    Returns:
      (loss, length ratio, soft clearance (m), soft max curvature (1/m)).
    """
    ratio = jnp.sum(safe_norm(q[1:] - q[:-1])) / geodesic
    c = _soft_clearance(grid_map, q)
    k = _soft_curvature(q)
    loss = (
        ratio
        + PENALTY_CLEARANCE * _hinge((CLEARANCE_M - c) / CLEARANCE_M)
        + PENALTY_CURVATURE * _hinge((k - CURVATURE_PER_M) / CURVATURE_PER_M)
    )
    return loss, ratio, c, k


def hard_loss(length, clearance, curvature, geodesic):
    """The outer loss with hard hinges on measured metrics (numpy)."""
    return (
        length / geodesic
        + PENALTY_CLEARANCE * np.maximum(CLEARANCE_M - clearance, 0) / 0.5
        + PENALTY_CURVATURE
        * np.maximum(curvature - CURVATURE_PER_M, 0)
        / CURVATURE_PER_M
    )


def _weights(log_w):
    w = jnp.exp(log_w)
    return SmoothingWeights(length=w[0], safety=w[1], curvature=w[2])


def path_loss(log_w, grid_map, points, count, radius, geodesic, m, steps):
    """Soft outer loss of one path smoothed with weights exp(log_w)."""
    res = _smooth_one(
        grid_map,
        points,
        count,
        radius,
        _weights(log_w),
        m,
        steps,
        differentiable_adam(),
    )
    return outer_terms(grid_map, res.waypoints, geodesic)[0]


@functools.partial(jax.jit, static_argnames=("m", "steps"))
def batch_loss(log_w, grid_map, paths, counts, radius, geodesic, *, m, steps):
    """Mean soft outer loss over a batch, a function of log(w1, w2, w3)."""

    def one(points, count):
        return path_loss(
            log_w, grid_map, points, count, radius, geodesic, m, steps
        )

    return jnp.mean(jax.vmap(one)(paths, counts))


@functools.partial(jax.jit, static_argnames=("m", "steps"))
def per_path_grads(
    log_w, grid_map, paths, counts, radius, geodesic, *, m, steps
):
    """Soft loss and its gradient in log_w for every path: [B], [B, 3].

    `jax.grad` runs backwards through smooth_path's `lax.scan` (steps adam
    updates, the best-iterate selection passing the gradient of the
    selected iterate) and through each inner gradient (second order).
    """

    def one(points, count):
        return jax.value_and_grad(path_loss)(
            log_w, grid_map, points, count, radius, geodesic, m, steps
        )

    return jax.vmap(one)(paths, counts)


def robust_gradient(grads: np.ndarray, clip_factor: float = 3.0):
    """Aggregates per-path gradients [B, 3] of the loss in log weights.

    Two safeguards against the unrolled optimiser's occasional exploding
    gradients (a path whose smoothing trajectory is chaotic in the
    weights): the component along (1, 1, 1) is removed (adam is invariant
    to the scale of the cost, so the exact gradient has none; what there is
    is error), and each path's gradient is clipped to `clip_factor` times
    the median norm before the mean. Non-finite gradients are dropped.

    Returns:
      (gradient [3], paths clipped, paths dropped).
    """
    finite = np.all(np.isfinite(grads), axis=1)
    g = np.where(finite[:, None], grads, 0.0)
    g = g - g.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(g, axis=1)
    limit = clip_factor * np.median(norms[finite]) if finite.any() else 0.0
    scale = np.minimum(1.0, limit / np.maximum(norms, 1e-30))
    scale = np.where(finite, scale, 0.0)
    n_used = max(int(finite.sum()), 1)
    out = (g * scale[:, None]).sum(axis=0) / n_used
    clipped = int(((scale < 1.0) & finite).sum())
    return out.astype(np.float32), clipped, int((~finite).sum())


@functools.partial(jax.jit, static_argnames=("m", "steps"))
def evaluate_weights(
    log_ws, grid_map, paths, counts, radius, geodesic, *, m: int, steps: int
):
    """Smooths a batch with W weight settings; certified pipeline results.

    Args:
      log_ws: [W, 3] log(w1, w2, w3).

    Returns:
      dict of [W, B] arrays: soft loss, length, min clearance, max
      curvature (certified path, fallback to the shortcut), certified,
      clearance_ok, curvature_ok.
    """
    size = max(paths.shape[1], m)

    def one(log_w, points, count):
        res = _smooth_one(
            grid_map,
            points,
            count,
            radius,
            _weights(log_w),
            m,
            steps,
            differentiable_adam(),
        )
        loss = outer_terms(grid_map, res.waypoints, geodesic)[0]
        ok = _chain_free(grid_map, res.waypoints, radius)
        fb = _pad_path(points, count, size)
        out = jnp.where(ok, _pad_path(res.waypoints, m, size), fb)
        n = jnp.where(ok, m, count)
        met = _metrics(grid_map, out, n)
        return dict(
            smoothed_length=jnp.sum(
                safe_norm(res.waypoints[1:] - res.waypoints[:-1])
            ),
            soft_loss=loss,
            length=met.length,
            min_clearance=met.min_clearance,
            max_curvature=met.max_curvature,
            smoothness=met.smoothness,
            certified=ok,
            clearance_ok=met.clearance_ok,
            curvature_ok=met.curvature_ok,
        )

    per_w = jax.vmap(one, in_axes=(None, 0, 0))
    return jax.vmap(per_w, in_axes=(0, None, None))(log_ws, paths, counts)


# --------------------------------------------------------------------------
# Host-side driver.
# --------------------------------------------------------------------------


def _timed(fn, *args, repeat: bool = True, **kwargs):
    """(result, first call s (compile + run), second call s or None)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    first = time.perf_counter() - t0
    second = None
    if repeat:
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args, **kwargs))
        second = time.perf_counter() - t0
    return out, first, second


def load_problems():
    """Maps, reference problems and geodesic optima of MAPS."""
    sys.path.insert(0, str(ROOT / "experiments"))
    from geodesic import cached_geodesic

    problems = []
    for spec in MAPS:
        path = ROOT / spec.path
        gm = jaxprm.load_map(str(path))
        start, goal = jaxprm.reference_problem(str(path))
        data = read_map_data(str(path))
        t0 = time.perf_counter()
        try:
            info = cached_geodesic(
                data.occupancy,
                data.resolution,
                data.origin,
                start,
                goal,
                spec.radius,
                ROOT / spec.geodesic_cache,
                extra_key=spec.name,
            )
            geo = dict(
                length=float(info["length"]),
                error_bound=float(info["error_bound"]),
                path=np.asarray(info["path"]),
                seconds=float(info.get("seconds", math.nan)),
                cached=bool(info["cached"]),
            )
        except Exception as exc:  # an optimum we cannot compute: n/a
            print(f"  geodesic {spec.name}: n/a ({exc})")
            geo = None
        print(
            f"  {spec.name}: {gm.shape[1]}x{gm.shape[0]} cells, "
            f"radius {spec.radius} m, L* = "
            + (f"{geo['length']:.2f} m" if geo else "n/a")
            + f" ({time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
        problems.append(
            dict(spec=spec, map=gm, start=start, goal=goal, geodesic=geo)
        )
    return problems


def plan_all(problems, seeds: int):
    """One batched plan_batch call of `seeds` seeds per map.

    The maps are planned one call each, not stacked into one call:
    `stack_maps` pads smaller maps with obstacles up to the largest, and
    the sampler draws its uniform nodes over the padded extent, so a
    stacked cluttered map (150 m square padded to 448 x 275 m) would get
    only 18% of its uniform samples inside the real map.
    """
    # smoothing="none": the planner's own smoothing stage (gradient by
    # default) is switched off, so `path` is the certified shortcut path.
    config = jaxprm.PlannerConfig(n_nodes=1000, k_max=10, smoothing="none")
    # Seed s of every map uses the same key.
    keys = jax.random.split(jax.random.key(0), seeds)
    out = []
    for prob in problems:
        spec = prob["spec"]
        starts = np.tile(prob["start"], (seeds, 1))
        goals = np.tile(prob["goal"], (seeds, 1))
        call = functools.partial(
            jaxprm.plan_batch,
            prob["map"],
            starts,
            goals,
            keys,
            config,
            radius=spec.radius,
            corridor_width=spec.corridor_width,
        )
        res, first, seconds = _timed(call)
        ok = np.asarray(res.success)
        print(
            f"  {spec.name}: {int(ok.sum())}/{seeds} succeeded, "
            f"{seconds:.1f} s ({first:.1f} s with compilation)",
            flush=True,
        )
        out.append(
            dict(
                success=ok,
                path=np.asarray(res.path),
                count=np.asarray(res.path_count),
                planner_length=np.asarray(res.length),
                plan_seconds=np.float64(seconds),
                plan_first_seconds=np.float64(first),
            )
        )
    return out, config


def _fill_failures(plan):
    """Paths with failed plans replaced by the first successful one.

    Keeps the batch shape (one compile per map) and keeps NaN-padded
    failures out of the smoother; the failures are masked in every
    statistic.
    """
    ok = plan["success"]
    path, count = plan["path"].copy(), plan["count"].copy()
    if ok.any() and not ok.all():
        j = int(np.argmax(ok))
        path[~ok] = path[j]
        count[~ok] = count[j]
    return path, count


def _append_geodesic(paths, counts, geodesic):
    """paths [B, P, 2] and counts [B] plus the geodesic path as row B.

    A geodesic longer than P vertices is resampled (numpy, by arc length);
    without a geodesic the first path is repeated.
    """
    p = paths.shape[1]
    if geodesic is None:
        return (
            np.concatenate([paths, paths[:1]]),
            np.concatenate([counts, counts[:1]]),
        )
    g = np.asarray(geodesic["path"], np.float32)
    if len(g) > p:
        g = np.asarray(resample_path(jnp.asarray(g), len(g), p))
    row = np.broadcast_to(g[-1], (p, 2)).copy()
    row[: len(g)] = g
    return (
        np.concatenate([paths, row[None]]),
        np.concatenate([counts, np.array([len(g)], counts.dtype)]),
    )


def _stats(ok, metrics, cost, cost_before, geodesic, certified=None):
    """Per-method summary over the successful plans (numpy)."""
    n_ok = int(ok.sum())

    def mean(x):
        x = np.asarray(x, np.float64)[ok]
        return float(np.mean(x)) if n_ok else math.nan

    length = mean(metrics.length)
    both = np.asarray(metrics.clearance_ok) & np.asarray(metrics.curvature_ok)
    return dict(
        n=int(ok.size),
        success=n_ok,
        fallback=(0 if certified is None else int((ok & ~certified).sum())),
        length=length,
        length_min=float(np.min(np.asarray(metrics.length)[ok]))
        if n_ok
        else math.nan,
        ratio=(length / geodesic) if geodesic else None,
        smoothness=mean(metrics.smoothness),
        min_clearance=mean(metrics.min_clearance),
        max_curvature=mean(metrics.max_curvature),
        clearance_ok=mean(metrics.clearance_ok),
        curvature_ok=mean(metrics.curvature_ok),
        both_ok=mean(both),
        cost_before=mean(cost_before),
        cost_after=mean(cost),
    )


def compare_methods(problems, plans, args):
    """Runs the three methods per map; returns summaries and raw outputs."""
    summary, outputs = {}, {}
    m = args.waypoints
    for prob, plan in zip(problems, plans, strict=True):
        spec, gm = prob["spec"], prob["map"]
        geo = prob["geodesic"]["length"] if prob["geodesic"] else None
        paths, counts = _fill_failures(plan)
        # One extra row: the geodesic path itself as the smoother's input
        # (a diagnostic of what the smoothers do to the optimal route).
        paths, counts = _append_geodesic(paths, counts, prob["geodesic"])
        paths, counts = jnp.asarray(paths), jnp.asarray(counts)
        ok = np.concatenate([plan["success"], [False]])
        r = jnp.float32(spec.radius)
        (sc_met, sc_cost), t_sc1, t_sc2 = _timed(
            shortcut_batch, gm, paths, counts, r, m=m
        )
        bs, t_bs1, t_bs2 = _timed(bspline_batch, gm, paths, counts, r, m=m)
        gr, t_gr1, t_gr2 = _timed(
            gradient_batch, gm, paths, counts, r, m=m, steps=args.steps
        )
        sc_cost = np.asarray(sc_cost)
        rows = {
            "shortcut": _stats(ok, sc_met, sc_cost, sc_cost, geo),
            "bspline": _stats(
                ok, bs[3], np.asarray(bs[4]), sc_cost, geo, np.asarray(bs[2])
            ),
            "gradient": _stats(
                ok, gr[3], np.asarray(gr[4]), sc_cost, geo, np.asarray(gr[2])
            ),
            "bspline_raw": _stats(
                ok, bs[5], np.asarray(bs[6]), sc_cost, geo, np.asarray(bs[7])
            ),
        }
        rows["bspline_raw"]["time"] = dict(first=t_bs1, run=t_bs2)
        rows["shortcut"]["time"] = dict(
            first=float(plan["plan_first_seconds"]),
            run=float(plan["plan_seconds"]),
        )
        rows["bspline"]["time"] = dict(first=t_bs1, run=t_bs2)
        rows["gradient"]["time"] = dict(first=t_gr1, run=t_gr2)
        rows["shortcut"]["metrics_time"] = dict(first=t_sc1, run=t_sc2)
        for method in rows:
            rows[method]["n"] = int(plan["success"].size)
        if prob["geodesic"] is not None:
            rows["from_geodesic"] = dict(
                shortcut=float(sc_met.length[-1]),
                bspline=float(bs[3].length[-1]),
                bspline_certified=bool(bs[2][-1]),
                gradient=float(gr[6][-1]),
                gradient_certified=bool(gr[2][-1]),
                gradient_min_clearance=float(gr[3].min_clearance[-1]),
                gradient_max_curvature=float(gr[3].max_curvature[-1]),
                geodesic=geo,
            )
        summary[spec.name] = rows
        outputs[spec.name] = dict(
            shortcut=(np.asarray(paths)[:-1], np.asarray(counts)[:-1]),
            bspline=(np.asarray(bs[0])[:-1], np.asarray(bs[1])[:-1]),
            gradient=(np.asarray(gr[0])[:-1], np.asarray(gr[1])[:-1]),
            cost_history=np.asarray(gr[5])[:-1],
            success=ok[:-1],
        )
        g = rows["gradient"]
        print(
            f"  {spec.name}: {int(ok.sum())}/{ok.size - 1} planned; gradient "
            f"{g['length']:.2f} m (ratio "
            + (f"{g['ratio']:.4f}" if g["ratio"] else "n/a")
            + f"), fallback {g['fallback']}, smooth {t_gr2:.2f} s "
            f"(first call {t_gr1:.1f} s)",
            flush=True,
        )
    return summary, outputs


def grid_points(n: int):
    """(w2, w3) on a log grid around DEFAULT_WEIGHTS (x4 steps for n=4)."""
    w2 = DEFAULT_WEIGHTS.safety * 4.0 ** (np.arange(n) - (n - 2))
    w3 = DEFAULT_WEIGHTS.curvature * 4.0 ** (np.arange(n) - (n - 2))
    return w2, w3


def _summarise_eval(ev, geodesic):
    """Means over the batch of `evaluate_weights` output, per weight row."""
    ev = {k: np.asarray(v) for k, v in ev.items()}
    hard = hard_loss(
        ev["length"], ev["min_clearance"], ev["max_curvature"], geodesic
    )
    both = ev["clearance_ok"] & ev["curvature_ok"]
    return dict(
        soft_loss=ev["soft_loss"].mean(1),
        hard_loss=hard.mean(1),
        ratio=ev["length"].mean(1) / geodesic,
        length=ev["length"].mean(1),
        min_clearance=ev["min_clearance"].mean(1),
        max_curvature=ev["max_curvature"].mean(1),
        smoothness=ev["smoothness"].mean(1),
        fallback=(~ev["certified"]).sum(1),
        clearance_ok=ev["clearance_ok"].mean(1),
        curvature_ok=ev["curvature_ok"].mean(1),
        both_ok=both.mean(1),
    )


def _row(d, i):
    return {k: float(v[i]) for k, v in d.items()}


def sweep_and_tune(problem, plan, args):
    """Grid sweep and gradient tuning of the weights on warehouse paths."""
    spec, gm = problem["spec"], problem["map"]
    geo = problem["geodesic"]["length"]
    ok = plan["success"]
    seeds = ok.size
    half = seeds // 2
    train_idx = np.nonzero(ok[:half])[0][: args.train]
    test_idx = half + np.nonzero(ok[half:])[0][: args.train]
    paths, counts = jnp.asarray(plan["path"]), jnp.asarray(plan["count"])
    tr = (paths[train_idx], counts[train_idx])
    te = (paths[test_idx], counts[test_idx])
    r = jnp.float32(spec.radius)
    geo_j = jnp.float32(geo)
    m, steps = args.tune_waypoints, args.tune_steps

    # Grid sweep on the training batch.
    w2s, w3s = grid_points(args.grid)
    grid = np.array(
        [[0.0, math.log(a), math.log(b)] for a in w2s for b in w3s],
        np.float32,
    )
    t0 = time.perf_counter()
    ev = evaluate_weights(
        jnp.asarray(grid), gm, *tr, r, geo_j, m=m, steps=steps
    )
    ev = jax.block_until_ready(ev)
    t_grid = time.perf_counter() - t0
    sweep = _summarise_eval(ev, geo)
    best = int(np.argmin(sweep["soft_loss"]))
    print(
        f"  sweep {len(grid)} points x {len(train_idx)} paths: "
        f"{t_grid:.1f} s (compile included); best "
        f"w2={math.exp(grid[best, 1]):.3g} "
        f"w3={math.exp(grid[best, 2]):.3g} soft loss "
        f"{sweep['soft_loss'][best]:.4f}",
        flush=True,
    )

    # Gradient tuning through the unrolled smoother.
    common = dict(
        grid_map=gm,
        paths=tr[0],
        counts=tr[1],
        radius=r,
        geodesic=geo_j,
        m=m,
        steps=steps,
    )
    opt = optax.adam(args.outer_lr)
    log_w0 = jnp.log(jnp.array(DEFAULT_WEIGHTS, jnp.float32))
    log_w = log_w0
    state = opt.init(log_w)
    history = []
    t0 = time.perf_counter()
    t_first = None
    best_tuned = (math.inf, log_w)
    for step in range(args.outer_steps):
        values, grads = per_path_grads(log_w, **common)
        values, grads = np.asarray(values), np.asarray(grads)
        value = float(values.mean())
        grad, clipped, dropped = robust_gradient(grads)
        if t_first is None:
            t_first = time.perf_counter() - t0
        history.append(
            dict(
                step=step,
                loss=value,
                log_w=np.asarray(log_w).tolist(),
                grad=grad.tolist(),
                raw_grad=grads.mean(0).tolist(),
                max_path_grad=float(np.nanmax(np.abs(grads))),
                clipped=clipped,
                dropped=dropped,
            )
        )
        if value < best_tuned[0]:
            best_tuned = (value, log_w)
        updates, state = opt.update(jnp.asarray(grad), state, log_w)
        log_w = optax.apply_updates(log_w, updates)
    t_tune = time.perf_counter() - t0
    print(
        f"  tuning {len(history)} outer steps: {t_tune:.1f} s (first "
        f"{t_first:.1f} s with compile); loss {history[0]['loss']:.4f} -> "
        f"{best_tuned[0]:.4f} (best), w = "
        f"{np.round(np.exp(np.asarray(best_tuned[1])), 3).tolist()}; "
        f"clipped {sum(h['clipped'] for h in history)} and dropped "
        f"{sum(h['dropped'] for h in history)} path gradients in all",
        flush=True,
    )

    # Central-difference checks of the raw gradient of the mean loss along
    # one direction, at the start and at the tuned weights.
    fd = []
    if args.fd_check:
        direction = np.array([0.0, 1.0, -1.0], np.float32) / math.sqrt(2)
        eps = 1e-2
        for where, point in (("start", log_w0), ("tuned", best_tuned[1])):
            g = np.asarray(per_path_grads(point, **common)[1])
            dj = jnp.asarray(eps * direction)
            fp = float(batch_loss(point + dj, **common))
            fm = float(batch_loss(point - dj, **common))
            fd.append(
                dict(
                    at=where,
                    direction=direction.tolist(),
                    eps=eps,
                    analytic=float(g.mean(0) @ direction),
                    robust=float(robust_gradient(g)[0] @ direction),
                    finite_difference=(fp - fm) / (2 * eps),
                    scale_direction=float(g.mean(0).sum()),
                )
            )
            print(
                f"  gradient check at {where}: analytic "
                f"{fd[-1]['analytic']:.4g} (robust {fd[-1]['robust']:.4g}), "
                f"central difference {fd[-1]['finite_difference']:.4g}; "
                f"d/d(log scale) {fd[-1]['scale_direction']:.3g}",
                flush=True,
            )

    # Held-out evaluation: default, grid best, tuned (best training loss).
    cand = np.stack(
        [
            np.log(np.array(DEFAULT_WEIGHTS, np.float32)),
            grid[best],
            np.asarray(best_tuned[1]),
        ]
    ).astype(np.float32)
    names = ["default", "grid best", "tuned"]
    ev_tr = _summarise_eval(
        evaluate_weights(
            jnp.asarray(cand), gm, *tr, r, geo_j, m=m, steps=steps
        ),
        geo,
    )
    ev_te = _summarise_eval(
        evaluate_weights(
            jnp.asarray(cand), gm, *te, r, geo_j, m=m, steps=steps
        ),
        geo,
    )
    g_paths, g_counts = _append_geodesic(
        np.zeros((0,) + tuple(tr[0].shape[1:]), np.float32),
        np.zeros((0,), np.int32),
        problem["geodesic"],
    )
    ev_geo = evaluate_weights(
        jnp.asarray(cand),
        gm,
        jnp.asarray(g_paths),
        jnp.asarray(g_counts),
        r,
        geo_j,
        m=m,
        steps=steps,
    )
    ev_geo = {k: np.asarray(v)[:, 0] for k, v in ev_geo.items()}
    heldout = {
        n: dict(
            weights=np.exp(cand[i]).tolist(),
            weights_rel=(np.exp(cand[i]) / np.exp(cand[i][0])).tolist(),
            train=_row(ev_tr, i),
            test=_row(ev_te, i),
            from_geodesic=dict(
                ratio=float(ev_geo["smoothed_length"][i] / geo),
                certified=bool(ev_geo["certified"][i]),
                min_clearance=float(ev_geo["min_clearance"][i]),
                max_curvature=float(ev_geo["max_curvature"][i]),
            ),
        )
        for i, n in enumerate(names)
    }
    return dict(
        train_seeds=train_idx.tolist(),
        test_seeds=test_idx.tolist(),
        waypoints=m,
        steps=steps,
        grid_w2=w2s.tolist(),
        grid_w3=w3s.tolist(),
        grid_log_w=grid.tolist(),
        sweep={k: np.asarray(v).tolist() for k, v in sweep.items()},
        best_grid_index=best,
        grid_seconds=t_grid,
        tuning_history=history,
        tuning_seconds=t_tune,
        tuning_first_step_seconds=t_first,
        tuned_log_w=np.asarray(best_tuned[1]).tolist(),
        fd_check=fd,
        heldout=heldout,
    )


# --------------------------------------------------------------------------
# Figures.
# --------------------------------------------------------------------------

COLOURS = dict(shortcut="tab:blue", bspline="tab:orange", gradient="tab:red")


def _valid(points, count):
    return np.asarray(points)[: int(count)]


def fig_paths(problem, out, path):
    """Warehouse: the first seeds' paths per method, and a zoom."""
    from matplotlib.figure import Figure

    from jaxprm.plot import plot_map, plot_path, plot_start_goal

    gm = problem["map"]
    geo = problem["geodesic"]
    ok = out["success"]
    seeds = [i for i in range(len(ok)) if ok[i]][:4]
    fig = Figure(figsize=(15, 9.5), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    seed_colours = ["tab:red", "tab:blue", "tab:green", "tab:purple"]
    for ax, method in zip(axes[:3], METHODS, strict=True):
        plot_map(ax, gm)
        if geo is not None:
            plot_path(
                ax,
                geo["path"],
                color="k",
                linewidth=1.0,
                linestyle="--",
                label="geodesic L*",
            )
        pts, cnt = out[method]
        for c, i in zip(seed_colours, seeds, strict=False):
            plot_path(
                ax,
                _valid(pts[i], cnt[i]),
                color=c,
                linewidth=1.2,
                label=f"seed {i}",
            )
        plot_start_goal(ax, problem["start"], problem["goal"])
        ax.set_title(f"warehouse: {method} (seeds {seeds})")
        ax.legend(loc="lower left", fontsize=7)
    ax = axes[3]
    plot_map(ax, gm)
    if seeds:
        i = seeds[0]
        if geo is not None:
            plot_path(
                ax,
                geo["path"],
                color="k",
                linewidth=1.0,
                linestyle="--",
                label="geodesic L*",
            )
        for method in METHODS:
            pts, cnt = out[method]
            q = _valid(pts[i], cnt[i])
            plot_path(
                ax,
                q,
                color=COLOURS[method],
                linewidth=4.0 if method == "shortcut" else 1.5,
                alpha=0.5 if method == "shortcut" else 1.0,
                marker="." if method != "shortcut" else "o",
                markersize=3,
                label=method,
            )
        q = _valid(*[x[i] for x in out["shortcut"]])
        centre = q[len(q) // 2]
        ax.set_xlim(centre[0] - 60, centre[0] + 60)
        ax.set_ylim(centre[1] - 40, centre[1] + 40)
        ax.set_title(f"zoom, seed {i}: the three methods")
        ax.legend(loc="lower left", fontsize=7)
    fig.savefig(path, dpi=110)


def fig_costs(problems, outputs, path):
    """Gradient smoother: Eq. 2 cost per step, relative to the input."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 4), layout="constrained")
    axes = fig.subplots(1, len(problems))
    for ax, prob in zip(np.atleast_1d(axes), problems, strict=True):
        name = prob["spec"].name
        hist = outputs[name]["cost_history"][outputs[name]["success"]]
        if len(hist) == 0:
            ax.set_title(f"{name}: no successful plan")
            continue
        rel = hist / hist[:, :1]
        for h in rel:
            ax.plot(h, color="0.7", linewidth=0.6)
        ax.plot(np.median(rel, 0), color="tab:red", linewidth=2, label="median")
        ax.set_xlabel("adam step")
        ax.set_ylabel("Eq. 2 cost / cost of the input")
        ax.set_yscale("log")
        ax.set_title(f"{name} ({len(hist)} paths, DEFAULT_WEIGHTS)")
        ax.legend()
    fig.savefig(path, dpi=110)


def fig_sweep(tune, path):
    """Heatmaps of the (w2, w3) sweep and the length/curvature trade-off."""
    from matplotlib.figure import Figure

    w2, w3 = np.array(tune["grid_w2"]), np.array(tune["grid_w3"])
    n2, n3 = len(w2), len(w3)
    s = {k: np.array(v).reshape(n2, n3) for k, v in tune["sweep"].items()}
    fig = Figure(figsize=(16, 8.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    panels = [
        ("ratio", "mean length / L*", "viridis"),
        ("min_clearance", "mean min clearance (m)", "viridis"),
        ("max_curvature", "mean max curvature (1/m)", "viridis_r"),
        ("soft_loss", "outer loss (soft, training)", "viridis_r"),
        ("both_ok", "fraction meeting both bounds", "viridis"),
    ]
    tuned = np.exp(np.array(tune["tuned_log_w"]))
    t2, t3 = tuned[1] / tuned[0], tuned[2] / tuned[0]
    for ax, (key, title, cmap) in zip(axes, panels, strict=False):
        im = ax.imshow(s[key].T, origin="lower", cmap=cmap, aspect="auto")
        for i in range(n2):
            for j in range(n3):
                ax.text(
                    i,
                    j,
                    f"{s[key][i, j]:.3g}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="w",
                )
        ax.set_xticks(range(n2), [f"{v:g}" for v in w2])
        ax.set_yticks(range(n3), [f"{v:g}" for v in w3])
        ax.set_xlabel("w2 (safety, m^2)")
        ax.set_ylabel("w3 (curvature, m^2/rad^2)")
        # Tuned point in grid coordinates (log4 steps; w1 divided out).
        ax.plot(
            np.log(t2 / w2[0]) / np.log(w2[1] / w2[0]),
            np.log(t3 / w3[0]) / np.log(w3[1] / w3[0]),
            "w*",
            markersize=14,
            markeredgecolor="k",
            label="tuned",
        )
        ax.set_title(title)
        fig.colorbar(im, ax=ax)
    axes[0].legend(loc="upper left", fontsize=8)
    ax = axes[5]
    for i in range(n2):
        ax.plot(
            s["max_curvature"][i], s["ratio"][i], "o-", label=f"w2={w2[i]:g}"
        )
    ax.axvline(CURVATURE_PER_M, color="k", linestyle=":", label="0.3 1/m")
    ax.set_xlabel("mean max curvature (1/m)  (along each line w3 grows)")
    ax.set_ylabel("mean length / L*")
    ax.set_title("trade-off: length vs curvature")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)


def fig_tuning(tune, path):
    """Outer loss and log weights per outer step; held-out comparison."""
    from matplotlib.figure import Figure

    hist = tune["tuning_history"]
    steps = [h["step"] for h in hist]
    fig = Figure(figsize=(15, 4.2), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3)
    ax1.plot(steps, [h["loss"] for h in hist], "o-", label="tuning (train)")
    best = tune["sweep"]["soft_loss"][tune["best_grid_index"]]
    ax1.axhline(best, color="k", linestyle="--", label="grid best (train)")
    ax1.set_xlabel("outer adam step")
    ax1.set_ylabel("soft outer loss")
    ax1.set_title("differentiable tuning through the smoother")
    ax1.legend()
    lw = np.array([h["log_w"] for h in hist])
    for j, name in enumerate(("w1 (length)", "w2 (safety)", "w3 (curv.)")):
        ax2.plot(steps, np.exp(lw[:, j]), "o-", label=name)
    ax2.plot(steps, np.exp(lw[:, 1] - lw[:, 0]), ":", label="w2 / w1")
    ax2.plot(steps, np.exp(lw[:, 2] - lw[:, 0]), ":", label="w3 / w1")
    ax2.set_yscale("log")
    ax2.set_xlabel("outer adam step")
    ax2.set_title("weights")
    ax2.legend(fontsize=8)
    names = list(tune["heldout"])
    x = np.arange(len(names))
    for k, (split, off) in enumerate((("train", -0.2), ("test", 0.2))):
        vals = [tune["heldout"][n][split]["hard_loss"] for n in names]
        ax3.bar(x + off, vals, 0.4, label=f"{split} (hard loss)", color=f"C{k}")
    ax3.set_xticks(x, names)
    lo = min(tune["heldout"][n]["test"]["hard_loss"] for n in names)
    ax3.set_ylim(lo - 0.03, None)
    ax3.set_ylabel("length/L* + hard hinge penalties")
    ax3.set_title("certified pipeline, train vs held-out seeds")
    ax3.legend()
    fig.savefig(path, dpi=110)


# --------------------------------------------------------------------------
# Report.
# --------------------------------------------------------------------------


def _f(x, fmt="{:.3f}"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return fmt.format(x)


def write_table(problems, summary, tune, meta, path):
    """table.md: the comparison per map, the sweep and the tuning."""
    lines = [
        "# Path smoothing: shortcut vs B-spline vs Eq. 2 gradient",
        "",
        f"Machine: {meta['machine']}. Command: `{meta['command']}`; "
        f"total {meta['total_seconds']:.0f} s.",
        "",
        "Planner: `PlannerConfig(n_nodes=1000, k_max=10, "
        'smoothing="none")` (astar-prm; the planner\'s own smoothing stage '
        "off, so its `path` is the certified shortcut path), "
        f"{meta['seeds']} seeds per map (key = seed, the same for every "
        "map), one `plan_batch` call per map. "
        f"Smoothers: B-spline: the shortcut path resampled to "
        f"{meta['waypoints']} waypoints that keep its vertices, then "
        f"{BSPLINE_ROUNDS} rounds of OMPL's corner-cutting rule, each move "
        'certified (`certified_bspline`, as `smoothing="bspline"` runs '
        "it); gradient: "
        f"resample to {meta['waypoints']} waypoints, {meta['steps']} adam "
        "steps of the default size (0.1 m, or a thirtieth of the waypoint "
        "spacing where that is smaller), DEFAULT_WEIGHTS (w1, w2, w3) = "
        "(1, 16, 4), radius = planner radius. Both are certified segment "
        "by segment (`certify_segments`, planner radius); a path that "
        "fails falls back to the shortcut path (column *fallback*).",
        "",
        "Columns: means over the successful plans. *L / L\\** divides by "
        "the shortest path of a disk robot of the same radius "
        "(experiments/geodesic.py, tangent visibility graph; an upper "
        "bound on L\\* within *err*). Clearance is the certified lower "
        "bound of `path_metrics` (centre to obstacle); *clr ok*: >= 0.5 m; "
        "*curv ok*: max curvature < 0.3 1/m; *both*: both. Eq. 2 cost "
        "(DEFAULT_WEIGHTS, planner radius) of the path resampled to "
        f"{meta['waypoints']} waypoints, before (shortcut) and after. "
        "Time: the batched call for all seeds after compilation (first "
        "call with compilation in brackets); the shortcut row shows the "
        "planning call (roadmap, search and shortcutting).",
        "",
    ]
    for prob in problems:
        name = prob["spec"].name
        geo = prob["geodesic"]
        rows = summary[name]
        geo_txt = (
            f"L* = {geo['length']:.2f} m (err {geo['error_bound']:.2f} m)"
            if geo
            else "L* n/a"
        )
        lines += [
            f"## {name} (radius {prob['spec'].radius} m, {geo_txt})",
            "",
            "| method | success | fallback | length (m) | L / L* | "
            "smoothness (deg/m) | min clearance (m) | max curvature (1/m) | "
            "clr ok | curv ok | both | Eq. 2 before | Eq. 2 after | "
            "time (s) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for method in ("shortcut", "bspline", "bspline_raw", "gradient"):
            s = rows[method]
            t = s["time"]
            time_txt = f"{t['run']:.2f} ({t['first']:.1f})"
            if method == "shortcut":
                time_txt = "plan " + time_txt
            label = dict(
                bspline=f"bspline ({BSPLINE_ROUNDS} certified rounds)",
                bspline_raw="`bspline_path`, uncertified*",
            ).get(method, method)
            lines.append(
                f"| {label} | {s['success']}/{s['n']} | {s['fallback']} | "
                f"{_f(s['length'], '{:.2f}')} | {_f(s['ratio'], '{:.4f}')} | "
                f"{_f(s['smoothness'])} | {_f(s['min_clearance'])} | "
                f"{_f(s['max_curvature'])} | {_f(s['clearance_ok'], '{:.2f}')}"
                f" | {_f(s['curvature_ok'], '{:.2f}')} | "
                f"{_f(s['both_ok'], '{:.2f}')} | "
                f"{_f(s['cost_before'], '{:.1f}')} | "
                f"{_f(s['cost_after'], '{:.1f}')} | {time_txt} |"
            )
        fg = rows.get("from_geodesic")
        lines += [
            "",
            "\\* the clamped cubic B-spline of the shortcut path's vertices "
            "(`bspline_path`, the global fit, for comparison), before "
            "certification: not a valid output; its *fallback* column counts "
            "the splines that fail certification.",
        ]
        if fg:
            lines += [
                "",
                "Started from the geodesic path itself (resampled to "
                f"{meta['waypoints']} waypoints), DEFAULT_WEIGHTS: smoothed "
                f"{fg['gradient']:.2f} m = "
                f"{fg['gradient'] / fg['geodesic']:.4f}"
                f" L\\* (certified: {fg['gradient_certified']}, min clearance "
                f"{fg['gradient_min_clearance']:.3f} m, max curvature "
                f"{fg['gradient_max_curvature']:.3f} 1/m); B-spline certified:"
                f" {fg['bspline_certified']}.",
            ]
        lines.append("")
    if tune is not None:
        lines += _tuning_lines(tune)
    lines += meta.get("notes", [])
    path.write_text("\n".join(lines) + "\n")


def _tuning_lines(tune):
    w2, w3 = tune["grid_w2"], tune["grid_w3"]
    s = tune["sweep"]
    lines = [
        "## Weight sweep (warehouse, training seeds)",
        "",
        f"{len(tune['train_seeds'])} training paths (seeds "
        f"{tune['train_seeds'][0]}..{tune['train_seeds'][-1]}), "
        f"{tune['waypoints']} waypoints, {tune['steps']} adam steps, "
        "w1 = 1; certified with fallback. Outer loss (soft) = mean "
        "length / L* + hinge((0.5 - c) / 0.5) + hinge((kappa - 0.3) / 0.3) "
        "on the smoothed paths (c: soft minimum of the certified clearance "
        "bound, kappa: soft maximum of the curvature; softplus hinges of "
        f"width {HINGE_TAU}). Grid: {len(tune['grid_log_w'])} points in "
        f"{tune['grid_seconds']:.1f} s (one call, compilation included).",
        "",
        "| w2 | w3 | length / L* | min clearance (m) | max curvature (1/m) "
        "| both ok | fallback | soft loss |",
        "|---|---|---|---|---|---|---|---|",
    ]
    k = 0
    for a in w2:
        for b in w3:
            mark = " **(best)**" if k == tune["best_grid_index"] else ""
            lines.append(
                f"| {a:g} | {b:g} | {s['ratio'][k]:.4f} | "
                f"{s['min_clearance'][k]:.3f} | {s['max_curvature'][k]:.3f} "
                f"| {s['both_ok'][k]:.2f} | {int(s['fallback'][k])} | "
                f"{s['soft_loss'][k]:.4f}{mark} |"
            )
            k += 1
    hist = tune["tuning_history"]
    lines += [
        "",
        "## Differentiable tuning (jax.grad through the unrolled smoother)",
        "",
        f"optax.adam on log(w1, w2, w3) from DEFAULT_WEIGHTS, "
        f"{len(hist)} outer steps on the training paths: "
        f"{tune['tuning_seconds']:.1f} s (first step with compilation "
        f"{tune['tuning_first_step_seconds']:.1f} s). Soft loss "
        f"{hist[0]['loss']:.4f} -> {min(h['loss'] for h in hist):.4f}.",
        "",
    ]
    lines += [
        "Outer gradient: per-path gradients (jax.vmap of jax.grad), the "
        "component along the common scale (1, 1, 1) removed, each clipped to "
        "3x the batch median norm, then averaged "
        f"({sum(h['clipped'] for h in hist)} path gradients clipped and "
        f"{sum(h['dropped'] for h in hist)} non-finite ones dropped over "
        f"{len(hist)} steps; largest single component "
        f"{max(h['max_path_grad'] for h in hist):.3g}). The weights reported "
        "are the iterate with the lowest training loss.",
        "",
    ]
    for fd in tune.get("fd_check") or []:
        lines += [
            f"Gradient check at the {fd['at']} weights along "
            f"{np.round(fd['direction'], 3).tolist()}: analytic (mean of "
            f"the raw per-path gradients) {fd['analytic']:.4g}, robust "
            f"{fd['robust']:.4g}, central difference (eps {fd['eps']}) "
            f"{fd['finite_difference']:.4g}; raw derivative along the "
            f"common scale {fd['scale_direction']:.3g} (exactly 0 in exact "
            "arithmetic: adam is invariant to the scale of the cost, so "
            "only w2 / w1 and w3 / w1 matter).",
            "",
        ]
    lines += [
        "Certified pipeline (fallback to shortcut) with each weight set; "
        "hard loss = the outer loss with exact hinges on the measured "
        "metrics.",
        "",
        "| weights | w2/w1 | w3/w1 | split | length / L* | min clearance | "
        "max curvature | both ok | fallback | soft loss | hard loss |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, h in tune["heldout"].items():
        for split in ("train", "test"):
            r = h[split]
            lines.append(
                f"| {name} | {h['weights_rel'][1]:.3g} | "
                f"{h['weights_rel'][2]:.3g} | {split} | {r['ratio']:.4f} | "
                f"{r['min_clearance']:.3f} | {r['max_curvature']:.3f} | "
                f"{r['both_ok']:.2f} | {int(r['fallback'])} | "
                f"{r['soft_loss']:.4f} | {r['hard_loss']:.4f} |"
            )
    lines += [
        "",
        "The same weight sets started from the geodesic path (the optimal "
        "route; what the weights cost in length by themselves; the length "
        "of the smoothed path, whether certified or not; clearance and "
        "curvature of the output, i.e. of the geodesic path itself where "
        "the smoothed one is not certified):",
        "",
        "| weights | length / L* | certified | min clearance (m) | "
        "max curvature (1/m) |",
        "|---|---|---|---|---|",
    ]
    for name, h in tune["heldout"].items():
        g = h["from_geodesic"]
        lines.append(
            f"| {name} | {g['ratio']:.4f} | {g['certified']} | "
            f"{g['min_clearance']:.3f} | {g['max_curvature']:.3f} |"
        )
    lines.append("")
    return lines


def _target_notes(summary, tune):
    """The "within 1% of L* on the reference problem" target, measured."""
    wh = summary.get("warehouse", {})
    g = wh.get("gradient")
    if not g or g["ratio"] is None:
        return []
    geo = wh["from_geodesic"]["geodesic"]
    lines = [
        "## Target: final length within 1% of L* (warehouse reference)",
        "",
        f"Gradient smoother, DEFAULT_WEIGHTS: mean {g['ratio']:.4f} L\\* "
        f"(best single seed {g['length_min'] / geo:.4f}); shortcut paths "
        f"{wh['shortcut']['ratio']:.4f}. Started from the geodesic path "
        f"itself: {wh['from_geodesic']['gradient'] / geo:.4f}.",
    ]
    if tune is not None:
        t = tune["heldout"]["tuned"]
        lines[-1] += (
            f" Tuned weights: held-out mean {t['test']['ratio']:.4f}, from "
            f"the geodesic path {t['from_geodesic']['ratio']:.4f}."
        )
    met = g["ratio"] <= 1.01
    lines += [
        "",
        f"Target met: {'yes' if met else 'no'}.",
        "",
    ]
    return lines


def main(argv=None) -> None:
    """Runs the experiment and writes experiments/results/smoothing/."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=positive_int, default=64)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="few seeds and steps: a check, not a result",
    )
    parser.add_argument(
        "--out",
        default=None,
        help=f"default {OUT_DIR.relative_to(ROOT)}, with --quick "
        f"{QUICK_DIR.relative_to(ROOT)} (not a result to keep)",
    )
    parser.add_argument(
        "--plans-cache",
        default=None,
        help="npz file to reuse plans from (development; written if absent)",
    )
    args = parser.parse_args(argv)
    args.waypoints = 128
    args.steps = 200
    args.grid = 4
    args.train = 24
    args.tune_waypoints = 128
    args.tune_steps = 200
    args.outer_steps = 30
    args.outer_lr = 0.05
    args.fd_check = True
    if args.quick:
        args.seeds = min(args.seeds, 8)
        args.steps = 50
        args.grid = 2
        args.train = 3
        args.tune_steps = 30
        args.outer_steps = 3
    out_dir = Path(args.out or (QUICK_DIR if args.quick else OUT_DIR))
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    machine = (
        f"{platform.node()} ({platform.machine()}), os.cpu_count() = "
        f"{os.cpu_count()}, jax {jax.__version__} on "
        f"{jax.default_backend()} ({jax.devices()[0].device_kind}), "
        f"Python {platform.python_version()}"
    )
    print(machine, flush=True)

    print("maps and geodesic optima:", flush=True)
    problems = load_problems()
    print(f"planning {args.seeds} seeds x {len(problems)} maps ...", flush=True)
    cache = Path(args.plans_cache) if args.plans_cache else None
    if cache is not None and cache.exists():
        with np.load(cache) as z:
            plans = [
                {k: z[f"{i}_{k}"] for k in PLAN_KEYS}
                for i in range(len(problems))
            ]
        print(f"  plans loaded from {cache}", flush=True)
    else:
        plans, _ = plan_all(problems, args.seeds)
        if cache is not None:
            flat = {
                f"{i}_{k}": p[k] for i, p in enumerate(plans) for k in PLAN_KEYS
            }
            np.savez(cache, **flat)
    plan_seconds = sum(float(p["plan_seconds"]) for p in plans)

    print("smoothing:", flush=True)
    summary, outputs = compare_methods(problems, plans, args)

    print("weight sweep and tuning (warehouse):", flush=True)
    tune = None
    wh = problems[0]
    if wh["geodesic"] is not None and plans[0]["success"].sum() >= 2:
        tune = sweep_and_tune(wh, plans[0], args)

    print("figures ...", flush=True)
    fig_paths(wh, outputs["warehouse"], out_dir / "paths.png")
    fig_costs(problems, outputs, out_dir / "costs.png")
    if tune is not None:
        fig_sweep(tune, out_dir / "sweep.png")
        fig_tuning(tune, out_dir / "tuning.png")

    total = time.perf_counter() - t_start
    command = "python experiments/smoothing.py" + (
        ""
        if argv is None and len(sys.argv) == 1
        else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    meta = dict(
        machine=machine,
        command=command,
        total_seconds=total,
        seeds=args.seeds,
        plan_seconds=plan_seconds,
        waypoints=args.waypoints,
        steps=args.steps,
        quick=args.quick,
    )
    meta["notes"] = _target_notes(summary, tune)
    write_table(problems, summary, tune, meta, out_dir / "table.md")
    results = dict(
        meta=meta,
        maps={
            p["spec"].name: dict(
                file=p["spec"].path,
                radius=p["spec"].radius,
                corridor_width=p["spec"].corridor_width,
                geodesic=None
                if p["geodesic"] is None
                else {k: v for k, v in p["geodesic"].items() if k != "path"},
                planner_success=int(pl["success"].sum()),
                path_vertices=pl["count"][pl["success"]].tolist(),
            )
            for p, pl in zip(problems, plans, strict=True)
        },
        methods=summary,
        tuning=tune,
    )
    (out_dir / "results.json").write_text(
        json.dumps(jsonable(results), indent=1)
    )
    print(f"wrote {out_dir} in {total:.0f} s", flush=True)


if __name__ == "__main__":
    main()
