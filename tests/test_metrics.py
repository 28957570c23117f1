"""Tests of jaxprm.metrics against direct numpy computations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracle import ObstacleOracle

from jaxprm.collision import clearance_lower_bound, collision_field
from jaxprm.maps import GridMap
from jaxprm.metrics import (
    MIN_SEGMENT_M,
    PathMetrics,
    max_curvature,
    min_clearance,
    path_length,
    path_metrics,
    smoothness,
)

P = 12
N_RANDOM = 10

length_jit = jax.jit(path_length)
smoothness_jit = jax.jit(smoothness)
curvature_jit = jax.jit(max_curvature)
clearance_jit = jax.jit(min_clearance, static_argnums=(3, 4))
clearance_field_jit = jax.jit(
    lambda m, p, c, f: min_clearance(m, p, c, 8, 2, field=f)
)
metrics_jit = jax.jit(
    path_metrics, static_argnames=("samples_per_segment", "window")
)
bound_jit = jax.jit(clearance_lower_bound, static_argnums=2)


def pad(points, size=P):
    """[n, 2] points padded with NaN to [size, 2] float32 (one compile)."""
    points = np.asarray(points, np.float32)
    out = np.full((size, 2), np.nan, np.float32)
    out[: len(points)] = points
    return out


def np_reference(points, count):
    """(length, smoothness, max curvature) by direct numpy computation."""
    p = np.asarray(points[:count], np.float64)
    if count < 2:
        return 0.0, 0.0, 0.0
    seg = np.diff(p, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    total = lengths.sum()
    keep = lengths > MIN_SEGMENT_M
    seg, lengths = seg[keep], lengths[keep]
    if len(seg) < 2:
        return total, 0.0, 0.0
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    smooth = np.degrees(turn.sum()) / total
    kappa = turn / (0.5 * (lengths[:-1] + lengths[1:]))
    return total, smooth, kappa.max()


def random_path(rng, count, pad_value=np.nan, duplicates=True):
    """A random polyline of `count` vertices padded to P with pad_value."""
    pts = np.full((P, 2), pad_value, np.float32)
    body = rng.uniform(0.0, 20.0, size=(count, 2))
    if duplicates and count > 3:
        # Repeat a vertex: a zero-length segment.
        i = rng.integers(1, count - 1)
        body[i] = body[i - 1]
    pts[:count] = body
    return pts


def block_map():
    occ = np.zeros((20, 24), bool)
    occ[6:12, 8:15] = True
    occ[15:18, 2:5] = True
    return GridMap.from_occupancy(occ, 0.5, (1.0, -2.0)), occ


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_metrics_match_numpy(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(0, P + 1))
    pts = random_path(rng, count)
    want_len, want_smooth, want_kappa = np_reference(pts, count)
    c = jnp.int32(count)
    np.testing.assert_allclose(
        float(length_jit(pts, c)), want_len, rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(
        float(smoothness_jit(pts, c)), want_smooth, rtol=1e-4, atol=1e-4
    )
    np.testing.assert_allclose(
        float(curvature_jit(pts, c)), want_kappa, rtol=1e-4, atol=1e-5
    )


@pytest.mark.parametrize("seed", range(4))
def test_padding_is_ignored(seed):
    rng = np.random.default_rng(100 + seed)
    grid_map, _ = block_map()
    count = int(rng.integers(1, P))
    with_nan = random_path(rng, count)
    with_junk = with_nan.copy()
    with_junk[count:] = rng.uniform(-1e6, 1e6, size=(P - count, 2))
    with_inf = with_nan.copy()
    with_inf[count:] = np.inf
    want = metrics_jit(grid_map, with_nan, count)
    for other in (with_junk, with_inf):
        got = metrics_jit(grid_map, other, count)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for value in want:
        assert not np.isnan(np.asarray(value)).any()


def test_simple_values():
    # An L shape: 3 m right, 4 m up. One 90 degree turn.
    pts = pad([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [9.0, 9.0]])
    assert float(length_jit(pts, 3)) == pytest.approx(7.0)
    assert float(smoothness_jit(pts, 3)) == pytest.approx(90.0 / 7.0, rel=1e-6)
    assert float(curvature_jit(pts, 3)) == pytest.approx(
        (np.pi / 2) / 3.5, rel=1e-6
    )
    # Straight, repeated vertices and short paths: no turn at all.
    straight = pad([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 2.0]])
    assert float(smoothness_jit(straight, 4)) == 0.0
    assert float(curvature_jit(straight, 4)) == 0.0
    for count in (0, 1, 2):
        assert float(smoothness_jit(pts, count)) == 0.0
        assert float(curvature_jit(pts, count)) == 0.0
    assert float(length_jit(pts, 0)) == 0.0
    assert float(length_jit(pts, 1)) == 0.0
    # A path that returns on itself turns by 180 degrees.
    back = pad([[0.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    assert float(smoothness_jit(back, 3)) == pytest.approx(45.0)
    # count beyond P reads as P.
    full = np.tile(np.float32([[0.0, 0.0], [1.0, 0.0]]), (P // 2, 1))
    assert float(length_jit(full, P + 5)) == pytest.approx(P - 1)


def test_zero_length_segments_are_skipped():
    pts = pad([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    dup = pad([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    all_same = pad(np.ones((5, 2)))
    np.testing.assert_allclose(smoothness_jit(dup, 4), smoothness_jit(pts, 3))
    np.testing.assert_allclose(curvature_jit(dup, 4), curvature_jit(pts, 3))
    for fn in (smoothness_jit, curvature_jit, length_jit):
        assert float(fn(all_same, 5)) == 0.0


def test_nan_vertex_is_not_a_zero_length_segment():
    """A NaN among the valid vertices makes the length NaN (padding NaN
    stays ignored)."""
    nan = float("nan")
    for pts in ([[2.0, 2.0], [5.0, 2.0], [nan, 6.0], [8.0, 6.0]],
                [[2.0, 2.0], [nan, nan], [8.0, 6.0]]):  # fmt: skip
        q = pad(pts)
        assert np.isnan(float(length_jit(q, len(pts))))
        m = path_metrics(GridMap.from_occupancy(np.zeros((12, 12))), q, 3)
        assert np.isnan(float(m.length)) and not bool(m.clearance_ok)
        # No figure hides it (the turn figures skip degenerate segments).
        for name in ("smoothness", "min_clearance", "max_curvature"):
            assert np.isnan(float(getattr(m, name))), name
        assert not bool(m.curvature_ok)
    # NaN padding after the valid vertices changes nothing.
    q = pad([[2.0, 2.0], [5.0, 2.0], [5.0, 6.0], [nan, nan]])
    m = path_metrics(GridMap.from_occupancy(np.zeros((12, 12))), q, 3)
    assert float(m.length) == 7.0 and float(m.max_curvature) > 0
    assert np.isfinite(float(m.smoothness))
    assert float(length_jit(pad([[2.0, 2.0], [5.0, 2.0]]), 2)) == 3.0


def sample_points(pts, count, samples):
    """The points min_clearance samples, in numpy."""
    p = np.asarray(pts[:count], np.float64)
    out = [p]
    t = np.arange(1, samples) / samples
    for a, b in zip(p[:-1], p[1:], strict=True):
        out.append(a + t[:, None] * (b - a))
    return np.concatenate(out)


@pytest.mark.parametrize("seed", range(6))
def test_min_clearance_is_a_certified_bound(seed):
    grid_map, occ = block_map()
    oracle = ObstacleOracle(occ, 0.5, (1.0, -2.0))
    rng = np.random.default_rng(200 + seed)
    count = int(rng.integers(1, 6))
    pts = pad(rng.uniform([1.0, -2.0], [13.0, 8.0], size=(count, 2)))
    got = float(clearance_jit(grid_map, pts, count, 8, 2))
    samples = sample_points(pts, count, 8)
    # Fixed-size sample array: one compile for every seed.
    padded = np.repeat(samples[:1], 64, axis=0)
    padded[: len(samples)] = samples
    bound = np.asarray(bound_jit(grid_map, padded.astype(np.float32), 2))
    np.testing.assert_allclose(got, bound.min(), rtol=1e-6)
    # The collision field's lookups give the same bits.
    field = collision_field(grid_map, 2)
    assert float(clearance_field_jit(grid_map, pts, count, field)) == got
    exact = oracle.distance(samples)
    assert got <= exact.min() + 1e-5
    # Within sqrt(2) cells of the truth (exact below 2 cells).
    assert got >= exact.min() - np.sqrt(2) * 0.5 - 1e-5


def test_min_clearance_edge_cases():
    grid_map, _ = block_map()
    pts = pad([[3.0, 3.0]])
    assert float(clearance_jit(grid_map, pts, 0, 8, 2)) == np.inf
    one = float(clearance_jit(grid_map, pts, 1, 8, 2))
    want = float(bound_jit(grid_map, pts[:1], 2)[0])
    assert one == pytest.approx(want)
    # A path through the block has clearance 0.
    cross = pad([[2.0, 3.0], [12.0, 3.0]])
    assert float(clearance_jit(grid_map, cross, 2, 8, 2)) == 0.0
    with pytest.raises(ValueError, match="samples_per_segment"):
        min_clearance(grid_map, jnp.asarray(pts), 1, samples_per_segment=0)
    with pytest.raises(ValueError, match="points"):
        path_length(jnp.zeros((3, 3)), 2)
    with pytest.raises(ValueError, match="count"):
        path_length(jnp.zeros((3, 2)), jnp.array([1, 2]))


def test_path_metrics_constraints():
    grid_map, _ = block_map()
    # Far from obstacles, gentle: both constraints hold.
    gentle = pad([[5.0, 0.0], [9.0, -0.2], [12.0, 0.0]])
    bounds = dict(min_clearance_m=0.5, max_curvature_per_m=0.3)
    m = metrics_jit(grid_map, gentle, 3, **bounds)
    assert isinstance(m, PathMetrics)
    assert bool(m.clearance_ok) and bool(m.curvature_ok)
    # A sharp corner: curvature fails; a tight bound on clearance fails.
    sharp = pad([[5.0, 0.0], [9.0, 0.0], [5.0, 0.5]])
    m = metrics_jit(grid_map, sharp, 3, **(bounds | {"min_clearance_m": 5.0}))
    assert not bool(m.curvature_ok)
    assert not bool(m.clearance_ok)
    # The bounds are traced: one compile serves any value.
    m2 = metrics_jit(
        grid_map, sharp, 3, **(bounds | {"max_curvature_per_m": 100.0})
    )
    assert bool(m2.curvature_ok)


def test_path_metrics_jit_matches_eager():
    grid_map, _ = block_map()
    rng = np.random.default_rng(5)
    pts = random_path(rng, 7)
    eager = path_metrics(grid_map, jnp.asarray(pts), 7)
    jitted = metrics_jit(grid_map, pts, 7)
    for a, b in zip(eager, jitted, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6)


def test_path_metrics_vmap_matches_loop():
    grid_map, _ = block_map()
    rng = np.random.default_rng(6)
    counts = np.array([0, 1, 2, 5, 9, P], np.int32)
    paths = np.stack([random_path(rng, int(c)) for c in counts])
    batched = jax.jit(jax.vmap(path_metrics, (None, 0, 0)))(
        grid_map, paths, counts
    )
    for i, c in enumerate(counts):
        one = metrics_jit(grid_map, paths[i], int(c))
        for a, b in zip(batched, one, strict=True):
            np.testing.assert_allclose(
                np.asarray(a)[i], np.asarray(b), rtol=1e-6
            )


@pytest.mark.parametrize(
    "fn", [path_length, smoothness, max_curvature], ids=lambda f: f.__name__
)
def test_scalar_metrics_jit_and_vmap(fn):
    rng = np.random.default_rng(7)
    counts = np.array([2, 4, 8], np.int32)
    paths = np.stack([random_path(rng, int(c)) for c in counts])
    batched = jax.vmap(fn)(paths, counts)
    for i, c in enumerate(counts):
        eager = fn(jnp.asarray(paths[i]), int(c))
        np.testing.assert_allclose(batched[i], eager, rtol=1e-6)
        np.testing.assert_allclose(jax.jit(fn)(paths[i], c), eager, rtol=1e-6)
