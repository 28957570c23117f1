"""Tests of jaxprm.smoothing: Eq. 2 cost, gradients, smoothers."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from oracle import ObstacleOracle
from scipy.interpolate import BSpline
from scipy.special import logsumexp

from jaxprm.collision import certify_segments
from jaxprm.maps import GridMap, pixel_to_world, sdf_at
from jaxprm.metrics import max_curvature, path_length, path_metrics
from jaxprm.smoothing import (
    DEFAULT_SOFTNESS,
    DEFAULT_TEMPERATURE,
    DEFAULT_WEIGHTS,
    SmoothingWeights,
    SmoothResult,
    _corner_table,
    _field_from_table,
    bspline_path,
    certified_bspline,
    default_step,
    inverse_clearance,
    resample_keeping_vertices,
    resample_path,
    smooth_path,
    trajectory_cost,
)

WEIGHTS = SmoothingWeights(length=1.0, safety=2.0, curvature=0.5)
# One waypoint count and one step count for most tests: one compile each.
M = 16
STEPS = 40

sdf_jit = jax.jit(sdf_at)
inverse_jit = jax.jit(inverse_clearance)
grad_jit = jax.jit(jax.grad(trajectory_cost, argnums=(0, 2)))

# The jitted functions below take every traced argument as a float32 or
# int32 array, so that calls differing only in values share one compile.


def f32_weights(weights):
    return SmoothingWeights(*(jnp.float32(w) for w in weights))


@functools.partial(jax.jit, static_argnames=("lipschitz",))
def _cost_jit(q, grid_map, weights, radius, lipschitz):
    return trajectory_cost(
        q, grid_map, weights, radius=radius, lipschitz=lipschitz
    )


def cost_jit(q, grid_map, weights, radius=0.0, lipschitz=True):
    q = jnp.asarray(q, jnp.float32)
    w = f32_weights(weights)
    return _cost_jit(q, grid_map, w, jnp.float32(radius), lipschitz=lipschitz)


_resample_jit = jax.jit(resample_path, static_argnums=2)
_bspline_jit = jax.jit(bspline_path, static_argnums=2)


def resample_jit(points, count, m):
    return _resample_jit(jnp.asarray(points, jnp.float32), jnp.int32(count), m)


def bspline_jit(points, count, m):
    return _bspline_jit(jnp.asarray(points, jnp.float32), jnp.int32(count), m)


def detour_map():
    """A 16 x 24 room (1 m cells) with a block in the middle."""
    occ = np.zeros((16, 24), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[5:12, 9:15] = True
    return GridMap.from_occupancy(occ, 1.0), occ


def detour_path():
    """A certified-style detour above the block, far from the straight."""
    return np.array(
        [[3.0, 8.0], [5.0, 13.5], [12.0, 14.0], [19.0, 13.5], [21.0, 8.0]],
        np.float32,
    )


@functools.partial(jax.jit, static_argnames=("steps", "optimizer"))
def _smooth_jit(waypoints, grid_map, radius, weights, steps, optimizer):
    return smooth_path(
        waypoints,
        grid_map,
        optimizer=optimizer,
        steps=steps,
        weights=weights,
        radius=radius,
    )


def smooth_jit(
    waypoints, grid_map, radius, weights=WEIGHTS, steps=STEPS, optimizer=None
):
    """jit(smooth_path) with every traced argument a float32 array, so that
    calls with the same optimizer and steps share one compile."""
    weights = f32_weights(weights)
    return _smooth_jit(
        jnp.asarray(waypoints, jnp.float32),
        grid_map,
        jnp.float32(radius),
        weights,
        steps=steps,
        optimizer=optimizer,
    )


# ------------------------------------------------------------- the cost


def np_cost(q, grid_map, weights, radius, temperature, softness, lipschitz):
    """Eq. 2 as the module docstring states it, in numpy (float64)."""
    q = np.asarray(q, np.float64)
    seg = np.diff(q, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    mid = 0.5 * (q[1:] + q[:-1])
    probe = np.concatenate([q, mid]).astype(np.float32)
    d = np.asarray(sdf_jit(grid_map, probe), np.float64) - radius
    d_v, d_m = d[: len(q)], d[len(q) :]
    if lipschitz:
        d = np.concatenate(
            [
                0.5 * (d_v[:-1] + d_m - 0.5 * lengths),
                0.5 * (d_v[1:] + d_m - 0.5 * lengths),
            ]
        )
    else:
        d = np.concatenate([d_v, d_m])
    d_eff = 0.5 * (d + np.sqrt(d * d + 4 * softness**2))
    safety = temperature * logsumexp(1.0 / d_eff / temperature)
    a, b = seg[:-1], seg[1:]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    theta = np.arctan2(cross, (a * b).sum(1))
    local = 0.5 * (lengths[:-1] + lengths[1:])
    bending = np.sum(theta**2 / local)
    w1, w2, w3 = weights
    return w1 * lengths.sum() + w2 * safety + w3 * bending


@pytest.mark.parametrize("lipschitz", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_cost_matches_numpy(seed, lipschitz):
    grid_map, _ = detour_map()
    rng = np.random.default_rng(seed)
    q = rng.uniform([1.0, 1.0], [23.0, 15.0], size=(M, 2)).astype(np.float32)
    got = float(cost_jit(q, grid_map, WEIGHTS, radius=0.3, lipschitz=lipschitz))
    want = np_cost(
        q,
        grid_map,
        WEIGHTS,
        0.3,
        DEFAULT_TEMPERATURE,
        DEFAULT_SOFTNESS,
        lipschitz,
    )
    np.testing.assert_allclose(got, want, rtol=2e-5)


def test_cost_terms_separately():
    grid_map, _ = detour_map()
    q = jnp.array([[3.0, 2.5], [8.0, 2.5], [8.0, 3.5]])
    length_only = cost_jit(q, grid_map, SmoothingWeights(1.0, 0.0, 0.0))
    assert float(length_only) == pytest.approx(6.0)
    bend = cost_jit(q, grid_map, SmoothingWeights(0.0, 0.0, 1.0))
    # One 90 degree turn over a local arc length of (5 + 1) / 2 m.
    assert float(bend) == pytest.approx((np.pi / 2) ** 2 / 3.0, rel=1e-6)
    # The smooth maximum bounds the true maximum of 1/d_eff from above, by
    # at most T log(number of values).
    safety = float(
        cost_jit(q, grid_map, SmoothingWeights(0.0, 1.0, 0.0), lipschitz=False)
    )
    probe = jnp.concatenate([q, 0.5 * (q[1:] + q[:-1])])
    phi = np.asarray(inverse_jit(sdf_jit(grid_map, probe), 0.25))
    assert phi.max() <= safety <= phi.max() + 0.1 * np.log(5) + 1e-6


def test_inverse_clearance_hinge():
    s = 0.25
    d = jnp.array([-50.0, -1.0, -1e-3, 0.0, 1e-3, 0.1, 1.0, 10.0, 1e3])
    got = np.asarray(inverse_jit(d, s), np.float64)
    dd = np.asarray(d, np.float64)
    want = 2.0 / (dd + np.sqrt(dd * dd + 4 * s * s))
    np.testing.assert_allclose(got, want, rtol=1e-5)
    assert np.all(np.isfinite(got))
    # Decreasing in d: it keeps growing as a point goes deeper.
    assert np.all(np.diff(got) < 0)
    assert got[3] == pytest.approx(1.0 / s)
    grads = jax.jit(jax.vmap(jax.grad(inverse_clearance), (0, None)))(d, s)
    assert np.all(np.isfinite(grads)) and np.all(grads < 0)


def test_cost_is_finite_at_degenerate_waypoints():
    grid_map, _ = detour_map()
    inside = [11.0, 8.0]  # in the block
    off_map = [-5.0, 30.0]
    cases = {
        "coincident": [[3.0, 3.0], [5.0, 3.0], [5.0, 3.0], [5.0, 3.0], [7, 4]],
        "all equal": [[4.0, 4.0]] * 5,
        "reversal": [[3.0, 3.0], [5.0, 3.0], [3.0, 3.0], [5.0, 3.0], [6, 3]],
        "inside": [[3.0, 3.0], inside, inside, [20.0, 3.0], [21.0, 3.0]],
        "off map": [[3.0, 3.0], off_map, [20.0, 3.0], [20, 3.0], [21, 4]],
    }
    for name, q in cases.items():
        q = jnp.asarray(q, jnp.float32)
        value = cost_jit(q, grid_map, DEFAULT_WEIGHTS)
        g_q, g_w = grad_jit(q, grid_map, DEFAULT_WEIGHTS)
        assert np.isfinite(float(value)), name
        assert np.all(np.isfinite(np.asarray(g_q))), name
        assert all(np.isfinite(float(x)) for x in g_w), name
    # Deeper inside costs more.
    edge = jnp.array([[3.0, 3.0], [8.6, 8.0], [20.0, 3.0]])
    deep = jnp.array([[3.0, 3.0], [11.5, 8.0], [20.0, 3.0]])
    w = SmoothingWeights(0.0, 1.0, 0.0)
    assert float(cost_jit(deep, grid_map, w)) > float(
        cost_jit(edge, grid_map, w)
    )


def smooth_points(grid_map, rng, m):
    """Waypoints whose probes avoid the kinks of the bilinear lookup.

    sdf_at is piecewise bilinear with kinks on lines through cell centres;
    finite differences need every probe (waypoints and midpoints) strictly
    inside one interpolation cell.
    """
    h, w = grid_map.shape
    while True:
        pix = rng.uniform([1.5, 1.5], [w - 2.5, h - 2.5], size=(m, 2))
        probe = np.concatenate([pix, 0.5 * (pix[1:] + pix[:-1])])
        frac = probe - np.floor(probe)
        if np.all((frac > 0.05) & (frac < 0.95)):
            return np.asarray(
                pixel_to_world(grid_map, jnp.asarray(pix, jnp.float64))
            )


def test_gradients_match_finite_differences_float64():
    lipschitz = True
    with jax.enable_x64(True):
        grid_map, _ = detour_map()
        grid_map = dataclasses.replace(
            grid_map, sdf=jnp.asarray(grid_map.sdf, jnp.float64)
        )
        q = jnp.asarray(smooth_points(grid_map, np.random.default_rng(1), 7))
        weights = SmoothingWeights(
            *(jnp.asarray(x, jnp.float64) for x in (1.0, 2.0, 0.5))
        )
        assert q.dtype == jnp.float64

        @jax.jit
        def cost(x, w, sdf):
            m = dataclasses.replace(grid_map, sdf=sdf)
            return trajectory_cost(x, m, w, radius=0.2, lipschitz=lipschitz)

        sdf = grid_map.sdf
        assert cost(q, weights, sdf).dtype == jnp.float64
        g_q, g_w, g_sdf = jax.jit(jax.grad(cost, argnums=(0, 1, 2)))(
            q, weights, sdf
        )
        assert g_q.dtype == g_sdf.dtype == jnp.float64
        assert all(x.dtype == jnp.float64 for x in g_w)

        # Central differences (float64 numpy perturbations, jitted cost).
        eps = 1e-6

        def central(f, x, direction):
            return (f(x + eps * direction) - f(x - eps * direction)) / (2 * eps)

        q_np = np.asarray(q)
        fd_q = np.zeros_like(q_np)
        for i in np.ndindex(q_np.shape):
            e = np.zeros_like(q_np)
            e[i] = 1.0
            fd_q[i] = central(lambda x: float(cost(x, weights, sdf)), q_np, e)
        np.testing.assert_allclose(g_q, fd_q, rtol=1e-5, atol=1e-6)

        w_np = np.asarray(weights, np.float64)
        for i in range(3):
            e = np.eye(3)[i]
            fd = central(
                lambda x: float(cost(q, SmoothingWeights(*x), sdf)), w_np, e
            )
            np.testing.assert_allclose(g_w[i], fd, rtol=1e-6, atol=1e-6)
        # d cost / d w1 is the length.
        np.testing.assert_allclose(
            g_w.length, np.hypot(*np.diff(q_np, axis=0).T).sum()
        )

        # The field: directional derivatives along random directions.
        sdf_np = np.asarray(sdf)
        rng = np.random.default_rng(2)
        for _ in range(4):
            v = rng.normal(size=sdf_np.shape)
            fd = central(lambda x: float(cost(q, weights, x)), sdf_np, v)
            np.testing.assert_allclose(
                np.sum(np.asarray(g_sdf) * v), fd, rtol=1e-5, atol=1e-6
            )
        # The gradient wrt the field is nonzero only at cells the probes
        # read (4 corners of each of the 2M - 1 probes).
        assert 0 < int(jnp.sum(g_sdf != 0)) <= 4 * 13


def test_grad_wrt_waypoints_direction():
    # Straightening a kinked path lowers the cost: gradient descent works.
    grid_map, _ = detour_map()
    q = jnp.array([[3.0, 3.0], [4.5, 3.0], [6.0, 4.0], [7.5, 3.0], [9, 3]])
    g, _ = grad_jit(q, grid_map, DEFAULT_WEIGHTS)
    assert float(g[2, 1]) > 0  # moving the kink down reduces the cost


def test_corner_table_matches_sdf_at():
    rng = np.random.default_rng(3)
    occ = rng.random((13, 17)) < 0.25
    grid_map = GridMap.from_occupancy(occ, 0.5, (1.0, -2.0))
    xy = rng.uniform([-3.0, -6.0], [14.0, 10.0], size=(500, 2))
    xy = jnp.asarray(xy, jnp.float32)
    table = _corner_table(grid_map, jnp.float32)
    got = jax.jit(_field_from_table)(grid_map, table, xy)
    want = sdf_jit(grid_map, xy)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------ smoothing


def test_smooth_path_detour_gets_shorter_and_stays_free():
    grid_map, occ = detour_map()
    oracle = ObstacleOracle(occ, 1.0)
    radius = 0.4
    pts = detour_path()
    assert oracle.path_distance(pts) > radius
    q = resample_jit(pts, len(pts), M)
    # The defaults: DEFAULT_WEIGHTS and adam(default_step(q)).
    out = smooth_jit(q, grid_map, radius, DEFAULT_WEIGHTS)
    assert isinstance(out, SmoothResult)
    assert oracle.path_distance(np.asarray(out.waypoints)) > radius
    full = jnp.int32(M)
    length = jax.jit(path_length)
    kappa = jax.jit(max_curvature)
    assert float(length(out.waypoints, full)) < float(length(q, full)) - 1.0
    assert float(out.cost_after) < float(out.cost_before)
    direct = cost_jit(out.waypoints, grid_map, DEFAULT_WEIGHTS, radius)
    np.testing.assert_allclose(out.cost_after, direct, rtol=1e-5)
    # Curvature goes down too.
    assert float(kappa(out.waypoints, full)) < float(kappa(q, full))
    # The constraint figures are those of the returned waypoints.
    want = jax.jit(path_metrics)(grid_map, out.waypoints, full)
    assert out.metrics._fields == want._fields
    for name, got, ref in zip(want._fields, out.metrics, want, strict=True):
        assert np.array_equal(got, ref), name
    assert bool(out.metrics.clearance_ok) == (
        float(out.metrics.min_clearance) >= 0.5
    )


@pytest.mark.parametrize("scale", [0.05, 4.0])
def test_cost_scales_with_the_problem(scale):
    """The detour problem scaled by s costs s times as much when w2 and w3
    scale by s^2, the softness by s and the temperature by 1/s."""
    _, occ = detour_map()
    q = jnp.asarray(detour_path())

    def cost(s):
        w = SmoothingWeights(1.0, 16.0 * s * s, 4.0 * s * s)
        return trajectory_cost(
            q * s,
            GridMap.from_occupancy(occ, s),
            w,
            radius=0.3 * s,
            temperature=DEFAULT_TEMPERATURE / s,
            softness=DEFAULT_SOFTNESS * s,
        )

    np.testing.assert_allclose(cost(scale) / scale, cost(1.0), rtol=1e-5)


def test_default_step_scales_with_the_waypoint_spacing():
    def np_step(q):
        spacing = np.linalg.norm(np.diff(q, axis=0), axis=1).mean()
        return np.float32(min(0.1, spacing / 30.0))

    step = jax.jit(default_step)
    for spacing in (0.3, 2.9, 3.0, 9.0):
        q = np.zeros((M, 2), np.float32)
        q[:, 0] = spacing * np.arange(M)
        np.testing.assert_allclose(step(q), np_step(q), rtol=1e-6)
    assert float(step(q)) == np.float32(0.1)  # the cap, exactly
    rng = np.random.default_rng(0)
    q = rng.uniform(0, 2, (M, 2)).astype(np.float32)
    np.testing.assert_allclose(step(q), np_step(q), rtol=1e-6)
    assert float(step(np.ones((M, 2), np.float32))) == 0.0
    q[3] = np.nan
    assert float(step(q)) == np.float32(0.1)


@pytest.mark.parametrize("resolution", [0.05, 4.0])
def test_default_smoother_works_at_every_scale(resolution):
    """The detour problem at 1/20 and 4 times its size: the default step
    (a thirtieth of the spacing, at most 0.1 m) smooths both; a fixed 0.1 m
    step overshoots the small one and returns its input."""
    _, occ = detour_map()
    grid_map = GridMap.from_occupancy(occ, resolution)
    oracle = ObstacleOracle(occ, resolution)
    radius = 0.3 * resolution
    q = resample_jit(detour_path() * resolution, 5, M)
    out = smooth_jit(q, grid_map, radius)
    assert float(out.cost_after) < 0.9 * float(out.cost_before)
    assert oracle.path_distance(np.asarray(out.waypoints)) > radius
    np.testing.assert_array_equal(np.asarray(out.waypoints[0]), q[0])
    np.testing.assert_array_equal(np.asarray(out.waypoints[-1]), q[-1])
    # The default is adam at default_step(q).
    same = smooth_jit(
        q, grid_map, radius, optimizer=optax.adam(float(default_step(q)))
    )
    np.testing.assert_allclose(same.waypoints, out.waypoints, rtol=1e-5)
    fixed = smooth_jit(q, grid_map, radius, optimizer=optax.adam(0.1))
    if resolution < 1.0:
        assert float(fixed.cost_after) == float(fixed.cost_before)
    else:
        np.testing.assert_array_equal(fixed.waypoints, out.waypoints)


OPTIMIZERS = {
    # None: the default, optax.adam(default_step(q)).
    "adam": None,
    # Starts far too large (it overshoots), then decays.
    "sgd_schedule": optax.sgd(
        optax.exponential_decay(1.0, transition_steps=5, decay_rate=0.5)
    ),
    # Weight decay pulls every waypoint, endpoints included, to 0.
    "chain": optax.chain(
        optax.clip_by_global_norm(2.0), optax.adamw(0.05, weight_decay=0.5)
    ),
    "lbfgs": optax.lbfgs(),
}


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_smooth_path_with_optimizers(name):
    grid_map, _ = detour_map()
    pts = detour_path()
    q = resample_jit(pts, len(pts), M)
    out = smooth_jit(q, grid_map, 0.3, optimizer=OPTIMIZERS[name])
    # Never increases the cost; actually lowers it.
    assert float(out.cost_after) <= float(out.cost_before)
    assert float(out.cost_after) < float(out.cost_before) - 0.1
    # The reported cost is the cost of the returned waypoints.
    direct = cost_jit(out.waypoints, grid_map, WEIGHTS, radius=0.3)
    np.testing.assert_allclose(out.cost_after, direct, rtol=1e-5)
    # The history starts at the input and the result is its best or better.
    assert out.cost_history.shape == (STEPS,)
    np.testing.assert_allclose(out.cost_history[0], out.cost_before)
    assert float(out.cost_after) <= float(jnp.min(out.cost_history))
    # Endpoints bit-exact.
    np.testing.assert_array_equal(np.asarray(out.waypoints[0]), q[0])
    np.testing.assert_array_equal(np.asarray(out.waypoints[-1]), q[-1])
    assert np.all(np.isfinite(np.asarray(out.waypoints)))


def test_smooth_path_never_increases_cost():
    # The schedule's first steps overshoot; the best iterate is kept.
    grid_map, _ = detour_map()
    rng = np.random.default_rng(4)
    overshoot = False
    for _ in range(3):
        q = rng.uniform([2.0, 2.0], [22.0, 14.0], size=(M, 2))
        q = jnp.asarray(q, jnp.float32)
        out = smooth_jit(q, grid_map, 0.3, optimizer=OPTIMIZERS["sgd_schedule"])
        overshoot |= bool(jnp.any(out.cost_history > out.cost_before))
        assert float(out.cost_after) <= float(out.cost_before)
        assert float(out.cost_after) <= float(jnp.min(out.cost_history))
        np.testing.assert_array_equal(np.asarray(out.waypoints[0]), q[0])
        np.testing.assert_array_equal(np.asarray(out.waypoints[-1]), q[-1])
    assert overshoot  # the guard was needed
    # With zero steps the input comes back unchanged.
    out = smooth_jit(q, grid_map, 0.3, steps=0)
    np.testing.assert_array_equal(np.asarray(out.waypoints), np.asarray(q))
    assert out.cost_history.shape == (0,)


def test_smooth_path_skips_non_finite_steps():
    # A NaN weight makes every gradient non-finite: apply_if_finite skips
    # every update and the input comes back unchanged.
    grid_map, _ = detour_map()
    q = resample_jit(detour_path(), 5, M)
    nan_weights = SmoothingWeights(1.0, jnp.nan, 0.5)
    out = smooth_jit(q, grid_map, 0.3, nan_weights)
    np.testing.assert_array_equal(np.asarray(out.waypoints), np.asarray(q))


def test_smooth_path_jit_matches_eager():
    grid_map, _ = detour_map()
    q = resample_jit(detour_path(), 5, M)
    eager = smooth_path(q, grid_map, steps=STEPS, weights=WEIGHTS, radius=0.3)
    jitted = smooth_jit(q, grid_map, 0.3)
    for a, b in zip(eager, jitted, strict=True):
        np.testing.assert_allclose(
            np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5
        )


def test_smooth_path_vmap_matches_loop():
    grid_map, _ = detour_map()
    base = resample_jit(detour_path(), 5, M)
    shifts = jnp.array([0.0, 0.3, -0.4])
    batch = jnp.stack([base.at[1:-1, 1].add(s) for s in shifts])
    radii = jnp.array([0.2, 0.3, 0.4])
    run = jax.jit(
        jax.vmap(
            lambda q, r: smooth_path(
                q, grid_map, steps=STEPS, weights=WEIGHTS, radius=r
            )
        )
    )
    batched = run(batch, radii)
    for i in range(len(shifts)):
        one = smooth_jit(batch[i], grid_map, radii[i])
        leaves = jax.tree.leaves(batched), jax.tree.leaves(one)
        for a, b in zip(*leaves, strict=True):
            np.testing.assert_allclose(
                np.asarray(a)[i], np.asarray(b), rtol=1e-5, atol=1e-5
            )


def test_smooth_path_rejects_bad_shapes():
    grid_map, _ = detour_map()
    with pytest.raises(ValueError, match="M >= 2"):
        smooth_path(jnp.zeros((1, 2)), grid_map)
    with pytest.raises(ValueError, match=r"\[M, 2\]"):
        smooth_path(jnp.zeros((4, 3)), grid_map)
    with pytest.raises(ValueError, match="steps"):
        smooth_path(jnp.zeros((4, 2)), grid_map, steps=-1)


# ----------------------------------------------------------- resampling

PAD = 12  # padded path capacity of the resampling and B-spline tests


def pad(points):
    """[n, 2] points padded with NaN to [PAD, 2] float32 (one compile)."""
    out = np.full((PAD, 2), np.nan, np.float32)
    out[: len(points)] = np.asarray(points, np.float32)
    return out


def np_resample(points, count, m):
    p = np.asarray(points[:count], np.float64)
    lengths = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.linspace(0.0, cum[-1], m)
    return np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], 1)


@pytest.mark.parametrize("seed", range(6))
def test_resample_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, PAD + 1))
    pts = pad(rng.uniform(0, 10, size=(count, 2)))
    if count > 3:
        pts[2] = pts[1]  # a zero-length segment
    got = np.asarray(resample_jit(pts, count, M))
    np.testing.assert_allclose(got, np_resample(pts, count, M), atol=1e-4)
    np.testing.assert_array_equal(got[0], pts[0])
    np.testing.assert_array_equal(got[-1], pts[count - 1])
    # Arc-length spacing: every resampled point lies on the polyline at
    # arc length k L / (M - 1), so the chords never exceed L / (M - 1).
    total = float(path_length(jnp.asarray(pts), count))
    chords = np.hypot(*np.diff(got, axis=0).T)
    assert np.all(chords <= total / (M - 1) + 1e-4)


def test_resample_straight_spacing_and_edge_cases():
    pts = pad([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [4.0, 0.0]])
    got = np.asarray(resample_jit(pts, 4, M))
    np.testing.assert_allclose(np.diff(got[:, 0]), 4.0 / (M - 1), atol=1e-6)
    np.testing.assert_array_equal(got[:, 1], 0.0)
    one = np.asarray(resample_jit(pad([[2.0, 3.0]]), 1, M))
    np.testing.assert_array_equal(one, np.tile([2.0, 3.0], (M, 1)))
    same = np.asarray(resample_jit(pad(np.ones((3, 2))), 3, M))
    np.testing.assert_array_equal(same, np.ones((M, 2)))
    with pytest.raises(ValueError, match="num_waypoints"):
        resample_path(jnp.asarray(pts), 4, 1)


def test_resample_vmap_matches_loop():
    rng = np.random.default_rng(9)
    counts = np.array([1, 3, 6], np.int32)
    paths = rng.uniform(0, 5, size=(3, PAD, 2)).astype(np.float32)
    run = jax.jit(jax.vmap(resample_path, (0, 0, None)), static_argnums=2)
    batched = run(paths, counts, M)
    for i, c in enumerate(counts):
        one = resample_jit(paths[i], c, M)
        np.testing.assert_allclose(batched[i], one, atol=1e-6)


# ------------------------------------------------------------- B-spline

M_SPLINE = 31


def scipy_bspline(ctrl, m):
    n = len(ctrl)
    k = min(3, n - 1)
    inner = np.arange(1, n - k) / (n - k)
    knots = np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])
    return BSpline(knots, np.asarray(ctrl, np.float64), k)(np.linspace(0, 1, m))


@pytest.mark.parametrize("count", [3, 4, 5, 8, 12])
def test_bspline_matches_scipy(count):
    # count == 3: the quadratic (degree min(3, n - 1)) clamped B-spline.
    rng = np.random.default_rng(count)
    pts = pad(rng.uniform(0, 20, size=(count, 2)))
    got = np.asarray(bspline_jit(pts, count, M_SPLINE))
    want = scipy_bspline(pts[:count], M_SPLINE)
    np.testing.assert_allclose(got, want, atol=1e-4)
    np.testing.assert_array_equal(got[0], pts[0])
    np.testing.assert_array_equal(got[-1], pts[count - 1])


@pytest.mark.parametrize("count", [4, 6, 10])
def test_bspline_convex_hull_property(count):
    rng = np.random.default_rng(50 + count)
    ctrl = rng.uniform(0, 10, size=(count, 2)).astype(np.float32)
    got = np.asarray(bspline_jit(pad(ctrl), count, M_SPLINE))
    u = np.linspace(0.0, 1.0, M_SPLINE)
    span = np.clip(np.floor(u * (count - 3)).astype(int) + 3, 3, count - 1)
    for k in range(M_SPLINE):
        # In the convex hull of the 4 control points of its span, so in
        # their bounding box.
        local = ctrl[span[k] - 3 : span[k] + 1]
        assert np.all(got[k] >= local.min(0) - 1e-5)
        assert np.all(got[k] <= local.max(0) + 1e-5)


def test_bspline_short_paths_are_straight():
    pts = pad([[1.0, 1.0], [5.0, 4.0]])
    got = np.asarray(bspline_jit(pts, 2, M_SPLINE))
    np.testing.assert_allclose(got, np.asarray(resample_jit(pts, 2, M_SPLINE)))
    np.testing.assert_array_equal(got[-1], [5.0, 4.0])
    one = np.asarray(bspline_jit(pts, 1, M_SPLINE))
    np.testing.assert_array_equal(one, np.tile([1.0, 1.0], (M_SPLINE, 1)))


def test_integer_points_smooth_as_floats():
    pts = jnp.array([[0, 0], [3, 0], [3, 4], [6, 4]])
    as_float = pts.astype(jnp.float32)
    for fn in (bspline_path, resample_path, resample_keeping_vertices):
        np.testing.assert_array_equal(
            np.asarray(fn(pts, 4, 9)), np.asarray(fn(as_float, 4, 9))
        )


def test_bspline_vmap_matches_loop():
    rng = np.random.default_rng(11)
    counts = np.array([2, 3, 5, PAD], np.int32)
    paths = rng.uniform(0, 5, size=(4, PAD, 2)).astype(np.float32)
    run = jax.jit(jax.vmap(bspline_path, (0, 0, None)), static_argnums=2)
    batched = run(paths, counts, M_SPLINE)
    for i, c in enumerate(counts):
        one = bspline_jit(paths[i], c, M_SPLINE)
        np.testing.assert_allclose(batched[i], one, atol=1e-6)


_keep_jit = jax.jit(resample_keeping_vertices, static_argnums=2)


def keep_jit(points, count, m):
    return _keep_jit(jnp.asarray(points, jnp.float32), jnp.int32(count), m)


def point_to_polyline(p, poly):
    """numpy: the distance from each point of p [K, 2] to a polyline."""
    a, b = poly[:-1][None], poly[1:][None]
    ab = b - a
    t = np.sum((p[:, None] - a) * ab, -1) / np.maximum(
        np.sum(ab * ab, -1), 1e-12
    )
    near = a + np.clip(t, 0, 1)[..., None] * ab
    return np.min(np.linalg.norm(p[:, None] - near, axis=-1), axis=1)


@pytest.mark.parametrize("count", [2, 3, 5, PAD])
def test_resample_keeping_vertices(count):
    rng = np.random.default_rng(count)
    pts = rng.uniform(0, 20, size=(PAD, 2)).astype(np.float32)
    got = np.asarray(keep_jit(pts, count, M_SPLINE))
    assert got.shape == (M_SPLINE, 2)
    # Every vertex is one of the points, exactly and in order.
    at = [int(np.flatnonzero(np.all(got == v, axis=1))[0]) for v in pts[:count]]
    assert at[0] == 0 and at[-1] == M_SPLINE - 1 and np.all(np.diff(at) > 0)
    # The points lie on the polyline, in order: same length.
    assert point_to_polyline(got, pts[:count]).max() < 1e-4
    np.testing.assert_allclose(
        path_length(got, M_SPLINE), path_length(pts, count), rtol=1e-5
    )
    # More vertices than points: resample_path's points.
    many = np.asarray(keep_jit(pts, count, 2))
    np.testing.assert_array_equal(many, [pts[0], pts[count - 1]])
    one = np.asarray(keep_jit(pts, 1, 4))
    np.testing.assert_array_equal(one, np.broadcast_to(pts[0], (4, 2)))


def bspline_reference(q, free, rounds):
    """numpy: OMPL's B-spline rule, odd then even interior points, a move
    made where free(a, b) holds for both new segments."""
    q = np.array(q, np.float64)
    m = len(q)
    for _ in range(rounds):
        for start in (1, 2):
            for i in range(start, m - 1, 2):
                t = 0.25 * q[i - 1] + 0.5 * q[i] + 0.25 * q[i + 1]
                if free(q[i - 1], t) and free(t, q[i + 1]):
                    q[i] = t
    return q


def _all_free(a, b):
    return jnp.ones(a.shape[0], bool)


def test_certified_bspline_matches_reference_and_shortens():
    q = keep_jit(detour_path(), 5, M)
    run = jax.jit(certified_bspline, static_argnums=(1, 2))
    got = np.asarray(run(q, _all_free, 6))
    want = bspline_reference(q, lambda a, b: True, 6)
    np.testing.assert_allclose(got, want, atol=1e-5)
    np.testing.assert_array_equal(got[[0, -1]], np.asarray(q)[[0, -1]])
    assert path_length(got, M) < path_length(np.asarray(q), M) - 1.0
    # A checker that passes nothing moves nothing.
    blocked = run(q, lambda a, b: jnp.zeros(a.shape[0], bool), 6)
    np.testing.assert_array_equal(blocked, q)


def test_certified_bspline_keeps_clear_of_the_block():
    """With the segment certificate the smoothed detour cuts its corners
    but never crosses the block (oracle), and no move lengthens it."""
    grid_map, occ = detour_map()
    radius = 0.5

    def free(a, b):
        return certify_segments(
            grid_map, a, b, radius, buffer_size=a.shape[0]
        ).free

    q = keep_jit(detour_path(), 5, M)
    assert np.asarray(free(q[:-1], q[1:])).all()
    run = jax.jit(
        functools.partial(certified_bspline, rounds=40), static_argnums=1
    )
    got = np.asarray(run(q, free))
    assert ObstacleOracle(occ, 1.0).path_distance(got) > radius
    assert path_length(got, M) < path_length(np.asarray(q), M) - 1.0
    # Like the reference with the same checker (up to float rounding in
    # the checks' inputs, the same moves).
    check = jax.jit(lambda a, b: free(a[None], b[None])[0])
    want = bspline_reference(q, lambda a, b: bool(check(a, b)), 40)
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_cost_vmap_matches_loop():
    grid_map, _ = detour_map()
    rng = np.random.default_rng(12)
    qs = jnp.asarray(rng.uniform(2, 14, size=(3, M, 2)), jnp.float32)
    batched = jax.jit(jax.vmap(trajectory_cost, (0, None, None)))(
        qs, grid_map, DEFAULT_WEIGHTS
    )
    for i in range(3):
        one = cost_jit(qs[i], grid_map, DEFAULT_WEIGHTS)
        np.testing.assert_allclose(batched[i], one, rtol=1e-6)
