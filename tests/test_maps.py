"""Tests for jaxprm.maps: the distance field, lookups, frames and stacking."""

from __future__ import annotations

from pathlib import Path

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxprm import maps
from jaxprm.map_files import read_map_data
from jaxprm.maps import (
    GridMap,
    pixel_to_world,
    sdf_at,
    signed_distance_field,
    stack_maps,
    world_to_pixel,
)

MAPS = Path(__file__).resolve().parent.parent / "maps"
SHIPPED = sorted(
    p.name for p in MAPS.glob("*") if p.suffix in (".yaml", ".map")
)
TOL_CELLS = 1e-4
# Jitted once: eager lookups dispatch (and compile) op by op, which is slow.
sdf_at_jit = jax.jit(sdf_at)
pixel_to_world_jit = jax.jit(pixel_to_world)
world_to_pixel_jit = jax.jit(world_to_pixel)
# Most tests share this shape, so its distance field compiles once.
SHAPE = (12, 15)


def reference_sdf(occ: np.ndarray) -> np.ndarray:
    """scipy's exact EDT on an obstacle-padded grid, signed, in cells."""
    pad = np.pad(np.asarray(occ, bool), 1, constant_values=True)
    pos = ndi.distance_transform_edt(~pad)[1:-1, 1:-1]
    neg = ndi.distance_transform_edt(pad)[1:-1, 1:-1]
    return np.where(occ, -neg, pos)


def test_shipped_maps_exist():
    assert {"warehouse.yaml", "maze.map"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_sdf_matches_scipy_on_shipped_maps(name):
    occ = read_map_data(MAPS / name).occupancy
    got = np.asarray(signed_distance_field(jnp.asarray(occ)))
    np.testing.assert_allclose(got, reference_sdf(occ), rtol=0, atol=TOL_CELLS)


def _grids():
    # Sizes from a small set, so that shapes repeat and compiles are shared.
    sizes = st.sampled_from([1, 2, 3, 5, 8, 10])
    shapes = st.tuples(sizes, sizes)
    random = shapes.flatmap(lambda s: hnp.arrays(bool, s))
    lines = st.sampled_from([1, 2, 5, 16]).flatmap(
        lambda n: st.sampled_from([(1, n), (n, 1)]).flatmap(
            lambda s: hnp.arrays(bool, s)
        )
    )
    all_free = shapes.map(lambda s: np.zeros(s, bool))

    def one_free(s_ij):
        (h, w), i, j = s_ij
        occ = np.ones((h, w), bool)
        occ[i % h, j % w] = False
        return occ

    one = st.tuples(shapes, st.integers(0, 9), st.integers(0, 9)).map(one_free)
    return st.one_of(random, lines, all_free, one)


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(_grids())
def test_sdf_matches_scipy_on_random_grids(occ):
    got = np.asarray(signed_distance_field(jnp.asarray(occ)))
    if occ.all():
        # No free cell to measure to (scipy's EDT is undefined there): the
        # field documents -(H + W) everywhere.
        np.testing.assert_array_equal(got, -float(sum(occ.shape)))
    else:
        np.testing.assert_allclose(
            got, reference_sdf(occ), rtol=0, atol=TOL_CELLS
        )


def test_edt_arithmetic_fits_int32_at_the_largest_map():
    """The squared "no target" row distance plus the largest squared column
    offset (MAX_MAP_SIDE + 2 padded cells) stays below 2^31, and the
    sentinel exceeds every real row distance."""
    side = maps.MAX_MAP_SIDE + 2
    assert maps.NO_TARGET_CELLS > side
    assert maps.NO_TARGET_CELLS**2 + side**2 < 2**31
    # The sentinel in use: a grid with no target at all.
    got = np.asarray(maps._squared_edt(jnp.zeros((3, 5), bool)))
    assert (got >= 8**2).all()


def test_sdf_eager_matches_jit():
    occ = np.random.default_rng(0).random((4, 6)) < 0.3
    with jax.disable_jit():
        eager = np.asarray(signed_distance_field(jnp.asarray(occ)))
    jitted = np.asarray(signed_distance_field(jnp.asarray(occ)))
    np.testing.assert_array_equal(eager, jitted)


def test_sdf_vmap_matches_loop():
    rng = np.random.default_rng(1)
    occ = rng.random((5, *SHAPE)) < 0.25
    occ[0] = False  # all free
    occ[1] = True
    occ[1, 8, 5] = False  # one free cell
    batched = np.asarray(jax.vmap(signed_distance_field)(jnp.asarray(occ)))
    for i in range(occ.shape[0]):
        one = np.asarray(signed_distance_field(jnp.asarray(occ[i])))
        np.testing.assert_array_equal(batched[i], one)


def test_grid_map_sdf_in_metres():
    occ = np.random.default_rng(2).random(SHAPE) < 0.2
    m = GridMap.from_occupancy(occ, 0.25, (3.0, -1.0))
    np.testing.assert_allclose(
        np.asarray(m.sdf), 0.25 * reference_sdf(occ), rtol=0, atol=1e-5
    )


def _random_map(seed=3, shape=SHAPE, resolution=0.5, origin=(-2.0, 1.0)):
    occ = np.random.default_rng(seed).random(shape) < 0.25
    return GridMap.from_occupancy(occ, resolution, origin)


def test_sdf_at_cell_centres_equals_grid():
    m = _random_map()
    h, w = m.shape
    rows, cols = np.mgrid[:h, :w]
    pixels = np.stack([cols, rows], axis=-1)  # [H, W, 2] (column, row)
    xy = pixel_to_world_jit(m, pixels)
    got = sdf_at_jit(m, xy)
    np.testing.assert_allclose(
        np.asarray(got), np.asarray(m.sdf), rtol=0, atol=1e-5
    )


def test_sdf_at_eager_jit_and_vmap():
    m = _random_map()
    xy = np.random.default_rng(0).uniform(-2.0, 6.0, (7, 2)) + [[0.0, 1.0]]
    xy = jnp.asarray(xy, jnp.float32)
    with jax.disable_jit():
        eager = np.asarray(sdf_at(m, xy))
    jitted = np.asarray(sdf_at_jit(m, xy))
    np.testing.assert_allclose(eager, jitted, rtol=0, atol=1e-6)
    looped = np.array([float(sdf_at_jit(m, p)) for p in xy])
    mapped = np.asarray(jax.jit(jax.vmap(sdf_at, (None, 0)))(m, xy))
    np.testing.assert_allclose(mapped, looped, rtol=0, atol=1e-6)


def test_sdf_at_over_stacked_maps():
    maps = [_random_map(seed=s) for s in range(3)]
    batch = stack_maps(maps)
    xy = jnp.array([[1.0, 3.0], [0.3, 2.2]])
    got = jax.jit(jax.vmap(sdf_at, (0, None)))(batch, xy)
    for i, m in enumerate(maps):
        np.testing.assert_allclose(
            np.asarray(got[i]), np.asarray(sdf_at_jit(m, xy)), atol=1e-6
        )


def test_sdf_at_grad_matches_finite_differences():
    with jax.enable_x64(True):
        m = _random_map(seed=4)
        h, w = m.shape
        rng = np.random.default_rng(5)
        # Points strictly between cell centres (fractional pixel coordinates
        # in [0.1, 0.9]): the bilinear lookup is smooth there; it has kinks
        # on the lines through cell centres.
        n = 40
        cells = rng.integers(0, [w - 1, h - 1], size=(n, 2))
        pix = cells + rng.uniform(0.1, 0.9, size=(n, 2))
        xy = np.asarray(pixel_to_world_jit(m, jnp.asarray(pix, jnp.float64)))
        assert xy.dtype == np.float64
        grad = jax.jit(jax.vmap(jax.grad(lambda p: sdf_at_jit(m, p))))
        g = np.asarray(grad(jnp.asarray(xy)))
        eps = 1e-6
        fd = np.zeros_like(xy)
        for k in range(2):
            e = np.zeros(2)
            e[k] = eps
            plus = np.asarray(sdf_at_jit(m, jnp.asarray(xy + e)))
            minus = np.asarray(sdf_at_jit(m, jnp.asarray(xy - e)))
            fd[:, k] = (plus - minus) / (2 * eps)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)


def test_sdf_at_falls_off_outside_the_map():
    m = GridMap.from_occupancy(np.zeros(SHAPE, bool), 1.0, (0.0, 0.0))
    inside = float(sdf_at_jit(m, jnp.array([0.5, 6.0])))
    outside = float(sdf_at_jit(m, jnp.array([-2.5, 6.0])))
    assert outside == pytest.approx(inside - 3.0, abs=1e-5)
    g = jax.grad(lambda p: sdf_at_jit(m, p))(jnp.array([-2.5, 6.0]))
    assert np.all(np.isfinite(np.asarray(g)))


def test_pixel_world_convention_and_inverse():
    res, origin = 0.2, (1.5, -3.0)
    m = GridMap.from_occupancy(np.zeros(SHAPE, bool), res, origin)
    h, w = m.shape
    # Cell (column 0, row H-1) is the lower-left cell.
    ll = np.asarray(pixel_to_world_jit(m, jnp.array([0, h - 1])))
    np.testing.assert_allclose(
        ll, np.array(origin) + 0.5 * res, rtol=0, atol=1e-6
    )
    # Cell (0, 0) is the top-left one.
    tl = np.asarray(pixel_to_world_jit(m, jnp.array([0, 0])))
    np.testing.assert_allclose(
        tl, [origin[0] + 0.5 * res, origin[1] + (h - 0.5) * res], atol=1e-6
    )
    rng = np.random.default_rng(1)
    pix = jnp.asarray(rng.random((20, 2)) * [[w - 1.0, h - 1.0]], jnp.float32)
    back = world_to_pixel_jit(m, pixel_to_world_jit(m, pix))
    np.testing.assert_allclose(np.asarray(back), np.asarray(pix), atol=1e-5)
    xy = jnp.array([[2.0, -2.0], [3.1, -1.9]])
    again = pixel_to_world_jit(m, world_to_pixel_jit(m, xy))
    np.testing.assert_allclose(np.asarray(again), np.asarray(xy), atol=1e-5)


def test_stack_maps_pads_with_obstacles_and_keeps_sdf():
    rng = np.random.default_rng(6)
    h, w = SHAPE
    small = GridMap.from_occupancy(
        rng.random((h - 4, w)) < 0.2, 0.5, (1.0, 2.0)
    )
    narrow = GridMap.from_occupancy(
        rng.random((h, w - 5)) < 0.2, 1.0, (0.0, 0.0)
    )
    batch = stack_maps([small, narrow])
    assert batch.shape == SHAPE
    assert batch.batch_shape == (2,)
    occ = np.asarray(batch.occupancy)
    sdf = np.asarray(batch.sdf)
    # small: 4 rows added at the top (the lower-left corner stays put).
    assert occ[0, :4].all()
    np.testing.assert_array_equal(occ[0, 4:], np.asarray(small.occupancy))
    free = ~np.asarray(small.occupancy)
    np.testing.assert_allclose(
        sdf[0, 4:][free], np.asarray(small.sdf)[free], atol=1e-6
    )
    # narrow: 5 columns added at the right.
    assert occ[1, :, w - 5 :].all()
    np.testing.assert_array_equal(
        occ[1, :, : w - 5], np.asarray(narrow.occupancy)
    )
    free = ~np.asarray(narrow.occupancy)
    np.testing.assert_allclose(
        sdf[1, :, : w - 5][free], np.asarray(narrow.sdf)[free], atol=1e-6
    )
    np.testing.assert_allclose(np.asarray(batch.resolution), [0.5, 1.0])
    np.testing.assert_allclose(np.asarray(batch.origin), [[1, 2], [0, 0]])
    # World lookups agree with the unpadded maps.
    xy = jnp.array([[2.3, 3.1], [1.2, 2.6]])
    got = jax.jit(jax.vmap(sdf_at, (0, None)))(batch, xy)
    np.testing.assert_allclose(
        np.asarray(got[0]), np.asarray(sdf_at_jit(small, xy)), atol=1e-5
    )
    np.testing.assert_allclose(
        np.asarray(got[1]), np.asarray(sdf_at_jit(narrow, xy)), atol=1e-5
    )


def test_stack_maps_errors():
    with pytest.raises(ValueError, match="at least one map"):
        stack_maps([])
    batch = stack_maps([_random_map()])
    with pytest.raises(ValueError, match="already batched"):
        stack_maps([batch])


@pytest.mark.parametrize(
    "occ, match",
    [
        (np.zeros((3,), bool), "2-D"),
        (np.zeros((0, 4), bool), "zero size"),
        (np.array([[0.0, np.nan]]), "NaN"),
    ],
)
def test_from_occupancy_rejects_bad_grids(occ, match):
    with pytest.raises(ValueError, match=match):
        GridMap.from_occupancy(occ)


@pytest.mark.parametrize("res", [0.0, -1.0, float("nan"), "x"])
def test_from_occupancy_rejects_bad_resolution(res):
    with pytest.raises(ValueError, match="resolution"):
        GridMap.from_occupancy(np.zeros((2, 2), bool), res)
