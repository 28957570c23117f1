"""The segment certificate and point bounds against the exact oracle."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import ObstacleOracle

from jaxprm.collision import (
    cell_margin,
    certify_segments,
    clearance_lower_bound,
    points_free,
)
from jaxprm.maps import GridMap

RES, ORIGIN = 0.5, (1.0, -2.0)

# Jitted once per shape and static argument: called eagerly, every
# operation outside the loops would compile on its own.
certify = jax.jit(
    certify_segments,
    static_argnames=(
        "trace_steps",
        "dense_samples",
        "buffer_size",
        "window",
        "exact_chunk",
    ),
)


def make_map(seed, h=30, w=40, density=0.15):
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < density
    occ[10, :] = True
    occ[12, :] = True
    occ[11, :] = False  # a corridor one cell wide
    return occ, GridMap.from_occupancy(occ, RES, ORIGIN)


@pytest.mark.parametrize("seed", range(3))
def test_clearance_bound_never_exceeds_truth(seed):
    occ, m = make_map(seed)
    oracle = ObstacleOracle(occ, RES, ORIGIN)
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0, -3], [22, 14], size=(4000, 2)).astype(np.float32)
    lb = np.asarray(jax.jit(clearance_lower_bound)(m, jnp.asarray(pts)))
    truth = oracle.distance(pts)
    assert np.all(lb <= truth + 1e-5)
    # Exact within the window (one cell here).
    near = truth < 0.9 * RES
    np.testing.assert_allclose(lb[near], truth[near], atol=1e-5)
    # Within sqrt(2) cells elsewhere.
    assert np.all(truth - lb <= np.sqrt(2) * RES + 1e-5)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("radius", [0.0, 0.125, 0.6])
def test_segments_never_accept_collisions(seed, radius):
    occ, m = make_map(seed)
    oracle = ObstacleOracle(occ, RES, ORIGIN)
    rng = np.random.default_rng(100 + seed)
    a = rng.uniform([0, -3], [22, 14], size=(1500, 2)).astype(np.float32)
    b = (a + rng.normal(size=a.shape) * 3).astype(np.float32)
    check = certify(m, jnp.asarray(a), jnp.asarray(b), radius, buffer_size=1500)
    free = np.asarray(check.free)
    truth = np.array(
        [
            oracle.segment_distance(p, q) > radius
            for p, q in zip(a, b, strict=True)
        ]
    )
    assert not np.any(free & ~truth)
    if radius < RES:
        # Below one cell the exact window makes the check tight.
        assert free.sum() >= 0.8 * truth.sum()


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("radius", [0.0, 0.6])
@pytest.mark.parametrize("trace_steps", [0, 8])
def test_segments_clear_by_a_margin_are_free(seed, radius, trace_steps):
    """Completeness: with room in the buffer, a segment whose clearance
    exceeds the radius by the certificate's own slack is free, so neither
    the probe nor the tracing rejects what the exact stage would accept
    (without tracing, every segment meets the probe and the exact stage).

    The slack: half a sample spacing (32 samples) and 2.2 cells, the most
    the distance-field bound can fall below the true distance.
    """
    occ, m = make_map(seed, h=60, w=80, density=0.01)
    oracle = ObstacleOracle(occ, RES, ORIGIN)
    rng = np.random.default_rng(200 + seed)
    a = rng.uniform([1, -2], [41, 28], size=(1500, 2)).astype(np.float32)
    b = (a + rng.normal(size=a.shape) * 3).astype(np.float32)
    check = certify(m, a, b, radius, buffer_size=1500, trace_steps=trace_steps)
    free = np.asarray(check.free)
    length = np.linalg.norm(b - a, axis=1)
    slack = 0.5 * length / 31 + 2.2 * RES
    clear = oracle.segment_distances(a, b) > radius + slack
    assert clear.sum() > 100  # the property is exercised
    assert free[clear].all()


@pytest.mark.parametrize("buffer_size", [600, 30])
def test_exact_chunk_changes_no_result(buffer_size):
    """Chunking of the exact stage is bookkeeping: the same bits for every
    chunk size, with the buffer roomy (600) or overflowing (30)."""
    occ, m = make_map(4)
    rng = np.random.default_rng(4)
    a = rng.uniform([0, -3], [22, 14], size=(600, 2)).astype(np.float32)
    b = (a + rng.normal(size=a.shape) * 3).astype(np.float32)
    checks = [
        certify(m, a, b, 0.125, buffer_size=buffer_size, exact_chunk=chunk)
        for chunk in (1, 7, 16, 512)
    ]
    assert int(checks[0].buffered) > 40  # several chunks of 16 and of 7
    assert bool(checks[0].overflow) == (buffer_size == 30)
    for check in checks[1:]:
        for got, want in zip(check, checks[0], strict=True):
            assert np.array_equal(np.asarray(got), np.asarray(want))


def test_one_cell_corridor_passable_for_quarter_cell_radius():
    occ, m = make_map(0)
    y = ORIGIN[1] + (occ.shape[0] - 11 - 0.5) * RES
    a = np.array([[ORIGIN[0] + 0.6, y]], np.float32)
    b = np.array([[ORIGIN[0] + 0.5 * 39.5 - 0.3, y]], np.float32)
    short_b = np.array([[ORIGIN[0] + 6.0, y]], np.float32)
    r = 0.25 * RES
    assert bool(certify(m, a, short_b, r).free[0])
    assert bool(certify(m, a, b, r, dense_samples=256).free[0])
    # A radius of half a cell no longer fits.
    assert not bool(certify(m, a, short_b, 0.5 * RES).free[0])


def test_buffer_overflow_rejects_and_flags():
    occ, m = make_map(1)
    y = ORIGIN[1] + (occ.shape[0] - 11 - 0.5) * RES
    a = np.tile(np.array([[ORIGIN[0] + 0.6, y]], np.float32), (4, 1))
    b = np.tile(np.array([[ORIGIN[0] + 6.0, y]], np.float32), (4, 1))
    r = 0.25 * RES
    roomy = certify(m, a, b, r, buffer_size=4)
    tight = certify(m, a, b, r, buffer_size=2)
    assert np.asarray(roomy.free).all() and not bool(roomy.overflow)
    assert bool(tight.overflow) and np.asarray(tight.free).sum() == 2


def test_off_map_and_nonfinite_points_are_not_free():
    occ = np.zeros((10, 10), bool)
    m = GridMap.from_occupancy(occ)
    pts = jnp.array([[-1.0, 5.0], [5.0, 11.0], [jnp.nan, 5.0], [5.0, 5.0]])
    assert np.asarray(points_free(m, pts, 0.1)).tolist() == [
        False,
        False,
        False,
        True,
    ]
    seg = certify(
        m,
        jnp.array([[5.0, 5.0], [5.0, 5.0]]),
        jnp.array([[5.0, 12.0], [jnp.inf, 5.0]]),
        0.1,
    )
    assert not np.asarray(seg.free).any()


def test_wide_maps_keep_a_margin_for_float32_cell_coordinates():
    """At 16000 cells float32 cell coordinates round by about 1.5e-3 cells,
    more than the 1e-3 kept on small maps: disks whose radius is their
    exact clearance, rounded up, must still never be certified."""
    assert cell_margin((897, 550)) == cell_margin((1048, 3)) == 1e-3
    assert cell_margin((3, 16000)) > 8e-3
    shape, res, origin = (3, 16000), 0.37, (-2900.0, 11.0)
    occ = np.random.default_rng(5).random(shape) < 0.3
    m = GridMap.from_occupancy(occ, res, origin)
    oracle = ObstacleOracle(occ, float(m.resolution), np.asarray(m.origin))
    rng = np.random.default_rng(1)
    n = 40_000
    cells = np.floor(rng.random((n, 2)) * [shape[1], shape[0]]) + 0.5
    xy = np.asarray(origin) + (cells + rng.normal(0, 0.3, (n, 2))) * res
    xy = xy.astype(np.float32)
    exact = oracle.distance(xy.astype(np.float64))
    radius = exact.astype(np.float32)
    radius = np.where(radius < exact, np.nextafter(radius, np.inf), radius)
    free = jax.jit(jax.vmap(lambda p, r: points_free(m, p, r)))(xy, radius)
    assert not np.asarray(free).any()
    # Well inside the margin the same points are certified.
    ok = jax.jit(jax.vmap(lambda p, r: points_free(m, p, r)))(
        xy, np.maximum(radius - 0.05 * res, 0.0)
    )
    assert np.asarray(ok)[exact > 0.1 * res].mean() > 0.5


def test_traced_negative_radius_is_zero_and_nan_certifies_nothing():
    occ, m = make_map(4)
    oracle = ObstacleOracle(occ, RES, ORIGIN)
    rng = np.random.default_rng(4)
    pts = jnp.asarray(rng.uniform([1.0, -2.0], [21.0, 13.0], (200, 2)))
    inside = oracle.distance(np.asarray(pts)) == 0
    assert inside.any()
    free_at = jax.jit(lambda r: points_free(m, pts, r))
    zero = np.asarray(free_at(0.0))
    assert not zero[inside].any()
    np.testing.assert_array_equal(np.asarray(free_at(-1.0)), zero)
    assert not np.asarray(free_at(jnp.nan)).any()
    ends = jnp.roll(pts, 1, axis=0)
    segments_at = jax.jit(lambda r: certify_segments(m, pts, ends, r).free)
    zero = np.asarray(segments_at(0.0))
    assert zero.any() and not zero.all()
    np.testing.assert_array_equal(np.asarray(segments_at(-3.0)), zero)
    assert not np.asarray(segments_at(jnp.nan)).any()


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    density=st.floats(0.0, 0.5),
    radius=st.floats(0.0, 1.5),
)
def test_random_maps_property(seed, density, radius):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 16, size=2)
    occ = rng.random((h, w)) < density
    res = float(rng.choice([0.25, 1.0]))
    m = GridMap.from_occupancy(occ, res)
    oracle = ObstacleOracle(occ, res)
    span = np.array([w, h]) * res
    a = rng.uniform(-0.2 * span, 1.2 * span, size=(64, 2)).astype(np.float32)
    b = rng.uniform(-0.2 * span, 1.2 * span, size=(64, 2)).astype(np.float32)
    free = np.asarray(certify(m, a, b, radius).free)
    for i in np.nonzero(free)[0]:
        assert oracle.segment_distance(a[i], b[i]) > radius
