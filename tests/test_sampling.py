"""Node sampling: the medial (distance-field ridge) share."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracle import ObstacleOracle

import jaxprm
from jaxprm.map_files import load_map, reference_problem
from jaxprm.sampling import (
    medial_cells,
    sample_medial,
    sample_nodes,
    z_order,
)

MAPS = Path(__file__).resolve().parent.parent / "maps"


def corridor_map(width: int) -> jaxprm.GridMap:
    """A 40-column map whose free cells are rows 3 .. 3 + width - 1."""
    occ = np.ones((width + 6, 40), bool)
    occ[3 : 3 + width] = False
    return jaxprm.GridMap.from_occupancy(occ)


@pytest.mark.parametrize("width, middle", [(5, [5]), (6, [5, 6])])
def test_ridge_of_a_corridor_is_its_middle(width, middle):
    cells = np.asarray(medial_cells(corridor_map(width).sdf, 0.0))
    # Away from the closed ends, where the ridge branches to the corners.
    rows = np.nonzero(cells[:, 10:30].any(axis=1))[0]
    assert rows.tolist() == middle
    assert cells[middle, 10:30].all()


def test_ridge_cells_leave_room_for_the_robot():
    grid = corridor_map(6)
    sdf = np.asarray(grid.sdf)
    for radius in (0.0, 1.5, 2.5):
        cells = np.asarray(medial_cells(grid.sdf, radius))
        assert cells.any()
        assert (sdf[cells] >= radius).all()
    # No free cell is 3.5 cells from the walls of a 6-cell corridor.
    assert not np.asarray(medial_cells(grid.sdf, 3.5)).any()


def test_door_of_the_narrow_passage_is_on_the_ridge():
    grid = load_map(MAPS / "narrow_passage.yaml")
    cells = np.asarray(medial_cells(grid.sdf, 0.3))
    # The door: rows 12-19 of the wall at columns 59-60; its middle rows.
    assert cells[15:17, 59:61].all()
    assert not cells[12:15, 59:61].any() and not cells[17:20, 59:61].any()


def test_medial_points_lie_in_ridge_cells_and_cover_them():
    grid = corridor_map(5)
    cells = np.asarray(medial_cells(grid.sdf, 0.0))
    total = int(cells.sum())
    xy, has_ridge = sample_medial(jax.random.key(0), grid, 0.0, 2 * total)
    assert bool(has_ridge)
    pixel = np.rint(np.asarray(jaxprm.world_to_pixel(grid, xy))).astype(int)
    col, row = pixel[:, 0], pixel[:, 1]
    assert cells[row, col].all()
    covered = np.zeros_like(cells)
    covered[row, col] = True
    assert (covered == cells).all()


def _ridge_rank(grid, xy, radius=0.0):
    """Each point's ridge cell, numbered in Z-order (the sampler's)."""
    cells = np.asarray(medial_cells(grid.sdf, radius))
    pixel = np.rint(np.asarray(jaxprm.world_to_pixel(grid, xy))).astype(int)
    flat = pixel[:, 1] * cells.shape[1] + pixel[:, 0]
    order = z_order(*cells.shape)
    ridge = order[cells.reshape(-1)[order]]  # ridge cells in Z-order
    position = {int(c): i for i, c in enumerate(ridge)}
    return np.array([position[int(c)] for c in flat]), ridge.size


def test_z_order_visits_aligned_blocks_together():
    order = z_order(4, 6)
    assert sorted(order.tolist()) == list(range(24))
    # Each aligned 2 x 2 block of the first 4 x 4 cells is 4 in a row.
    row, col = np.divmod(order, 6)
    first = order[(row < 4) & (col < 4)]
    blocks = (first // 6 // 2) * 2 + first % 6 // 2
    assert blocks.tolist() == sorted(blocks.tolist())
    assert blocks.tolist() == [b for b in range(4) for _ in range(4)]


def test_used_points_are_spread_over_the_whole_ridge():
    grid = corridor_map(5)
    for used in (1, 3, 4, 10):
        xy, _ = sample_medial(jax.random.key(used), grid, 0.0, 10, used)
        rank, total = _ridge_rank(grid, np.asarray(xy)[:used])
        # Point j is drawn from run j of the `used` equal runs.
        np.testing.assert_array_equal(rank * used // total, np.arange(used))


def _nodes(grid, medial_fraction, radius=0.0, corridor_fraction=0.5):
    return sample_nodes(
        jax.random.key(3),
        grid,
        jnp.array([4.5, 5.5]),
        jnp.array([35.5, 5.5]),
        42,
        corridor_fraction,
        4.0,
        radius,
        medial_fraction=medial_fraction,
    )


def test_medial_nodes_take_the_slots_after_the_corridor():
    grid = corridor_map(5)
    plain = np.asarray(_nodes(grid, 0.0).xy)
    mixed = np.asarray(_nodes(grid, 0.25).xy)
    # Nodes 0, 1: S, G; 2 .. 21 corridor; 22 .. 31 medial; 32 .. 41 uniform.
    np.testing.assert_array_equal(mixed[:22], plain[:22])
    np.testing.assert_array_equal(mixed[32:], plain[32:])
    pixel = np.rint(np.asarray(jaxprm.world_to_pixel(grid, mixed[22:32])))
    cells = np.asarray(medial_cells(grid.sdf, 0.0))
    assert cells[pixel[:, 1].astype(int), pixel[:, 0].astype(int)].all()
    # A corridor share of 0.9 (36 of the 40 free slots) leaves the medial
    # share the last 4.
    crowded = np.asarray(_nodes(grid, 0.25, corridor_fraction=0.9).xy)
    plain = np.asarray(_nodes(grid, 0.0, corridor_fraction=0.9).xy)
    changed = (crowded != plain).any(axis=1)
    assert np.nonzero(changed)[0].tolist() == [38, 39, 40, 41]
    rank, total = _ridge_rank(grid, crowded[38:])
    np.testing.assert_array_equal(rank * 4 // total, np.arange(4))


def test_without_ridge_cells_the_medial_share_stays_uniform():
    grid = corridor_map(5)
    np.testing.assert_array_equal(
        np.asarray(_nodes(grid, 0.25, radius=4.0).xy),
        np.asarray(_nodes(grid, 0.0, radius=4.0).xy),
    )


def test_medial_share_connects_the_narrow_door():
    """PRM at N = 200 through the 0.8 m door, every path certified free by
    the oracle; the medial share is what finds the door."""
    path = MAPS / "narrow_passage.yaml"
    grid = load_map(path)
    start, goal = reference_problem(path)
    radius = 0.2
    keys = jax.random.split(jax.random.key(0), 4)
    config = jaxprm.PlannerConfig(
        n_nodes=200, method="prm", smoothing="none", medial_fraction=0.3
    )
    result = jaxprm.plan_batch(
        grid, [start] * 4, [goal] * 4, keys, config, radius=radius
    )
    assert np.asarray(result.success).all()
    oracle = ObstacleOracle(
        np.asarray(grid.occupancy),
        float(grid.resolution),
        np.asarray(grid.origin),
    )
    for i in range(4):
        points = np.asarray(result.waypoints(i))
        np.testing.assert_array_equal(points[0], np.float32(start))
        np.testing.assert_array_equal(points[-1], np.float32(goal))
        # Clear of the wall, so through the door.
        assert oracle.path_distance(points) > radius
