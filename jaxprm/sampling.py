"""Roadmap node sampling (paper II.C(1).1 and II.C(1).2).

Node 0 is the start S and node 1 the goal G. Of the remaining N - 2 nodes,
a fraction lies in the corridor between S and G (uniform along the segment
S-G, uniform across it within the corridor width), an optional fraction on
the distance field's ridge (the medial axis: door centres and the middle
of gaps, where uniform samples rarely fall) and the rest is uniform over
the map's rectangle. Every node is then checked against the map with the
certified point test; invalid nodes stay in place, masked out, so all
shapes are fixed.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .collision import CollisionField, points_free
from .maps import GridMap, pixel_to_world

# The four grid directions (row step, column step) along which a ridge cell
# is a local maximum of the distance field.
_RIDGE_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


class Nodes(NamedTuple):
    """Sampled roadmap nodes."""

    xy: jax.Array  # [N, 2] float32, world metres; 0 is S, 1 is G
    valid: jax.Array  # [N] bool, the disk of the robot is certified free


def map_bounds(
    grid_map: GridMap, map_size: jax.Array | None = None
) -> tuple[jax.Array, jax.Array]:
    """World (x, y) of the lower-left and upper-right corners, metres.

    map_size: optional [2] float32 (width, height) in cells, for a map that
    was padded at the top and right (`maps.stack_maps`); default its shape.
    """
    h, w = grid_map.shape
    if map_size is None:
        map_size = jnp.array([w, h], jnp.float32)
    lo = grid_map.origin
    hi = lo + map_size * grid_map.resolution
    return lo, hi


def medial_cells(sdf: jax.Array, radius) -> jax.Array:
    """Cells on the distance field's ridge with room for the robot.

    A cell is on the ridge where, along one of the four grid directions
    (row, column and both diagonals), its distance is at least that of both
    neighbours and above one of them: the middle of a corridor or door
    (both middle cells of an even width), not a cell beside a straight
    wall, whose distance is flat along it.

    Args:
      sdf: [H, W] signed distance field, metres.
      radius: [] robot radius, metres; cells nearer an obstacle are left
        out.

    Returns:
      [H, W] bool.
    """
    h, w = sdf.shape
    padded = jnp.pad(sdf, 1, constant_values=-jnp.inf)

    def shifted(dr, dc):
        return padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]

    ridge = jnp.zeros((h, w), bool)
    for dr, dc in _RIDGE_DIRECTIONS:
        before, after = shifted(-dr, -dc), shifted(dr, dc)
        at_least = (sdf >= before) & (sdf >= after)
        ridge |= at_least & ((sdf > before) | (sdf > after))
    return ridge & (sdf >= radius)


@functools.cache
def z_order(h: int, w: int) -> np.ndarray:
    """Row-major indices of the H x W cells, ordered by Morton code.

    The code interleaves the bits of row and column, so the cells of
    every aligned 2^k x 2^k block are consecutive.

    Returns:
      [H * W] int32, a permutation.
    """
    row, col = np.divmod(np.arange(h * w, dtype=np.int64), w)
    code = np.zeros(h * w, np.int64)
    for bit in range(max(h, w).bit_length()):
        code |= ((row >> bit) & 1) << (2 * bit + 1)
        code |= ((col >> bit) & 1) << (2 * bit)
    return np.argsort(code, kind="stable").astype(np.int32)


def sample_medial(
    key: jax.Array, grid_map: GridMap, radius, count: int, used=None
) -> tuple[jax.Array, jax.Array]:
    """`count` points spread over the cells of `medial_cells`.

    The ridge cells, in Z-order (`z_order`: nearby cells mostly come
    together, in every direction), are cut into `used` equal runs and one
    cell is drawn uniformly from each (stratified sampling), so every
    stretch of 2 R / used consecutive ridge cells (R of them in all)
    holds one of the first `used` points, and with `used` >= 2 R every
    cell holds one. A short door or gap gets its share, where independent
    draws could all miss it, and a ridge running along the columns as
    many as one along the rows (in row-major order one row's cells would
    share a run). Each point is a uniform position inside its cell.

    Args:
      used: [] int, 1 <= used <= count (traced; default count): how many
        of the points are used. Points from index `used` on are
        meaningless.

    Returns:
      ([count, 2] float32 world metres, [] bool: the map has ridge cells;
      where it has none the points are meaningless).
    """
    h, w = grid_map.shape
    order = jnp.asarray(z_order(h, w))
    cells = medial_cells(grid_map.sdf, radius).reshape(-1)[order]
    cdf = jnp.cumsum(cells, dtype=jnp.int32)
    total = cdf[-1]
    key_cell, key_offset = jax.random.split(key)
    used = count if used is None else jnp.clip(used, 1, count)
    stratum = jnp.arange(count, dtype=jnp.float32)
    u = jax.random.uniform(key_cell, (count,))
    width = total.astype(jnp.float32) / jnp.asarray(used, jnp.float32)
    rank = jnp.floor((stratum + u) * width)
    rank = jnp.minimum(rank.astype(jnp.int32), jnp.maximum(total - 1, 0))
    # The first cell whose running count exceeds the rank: ridge cell
    # number rank + 1.
    index = jnp.searchsorted(cdf, rank, side="right")
    index = order[jnp.minimum(index, h * w - 1)]
    pixels = jnp.stack([index % w, index // w], axis=-1).astype(jnp.float32)
    offset = jax.random.uniform(key_offset, (count, 2), minval=-0.5, maxval=0.5)
    xy = pixel_to_world(grid_map, pixels + offset).astype(jnp.float32)
    return xy, total > 0


def sample_nodes(
    key: jax.Array,
    grid_map: GridMap,
    start: jax.Array,
    goal: jax.Array,
    n_nodes: int,
    corridor_fraction,
    corridor_width,
    radius,
    window: int = 1,
    *,
    field: CollisionField | None = None,
    map_size: jax.Array | None = None,
    medial_fraction: float = 0.0,
) -> Nodes:
    """Samples N nodes: S, G, the corridor share, medial ones, uniform ones.

    Args:
      key: PRNG key.
      grid_map: a single map.
      start: [2] world metres.
      goal: [2] world metres.
      n_nodes: static N >= 2.
      corridor_fraction: [] share of the N - 2 free nodes placed in the
        corridor (0 gives classical uniform sampling).
      corridor_width: [] full width of the corridor, metres.
      radius: [] robot radius, metres.
      window: static exact-window half-width of the point test, in cells.
      field: optional `collision.collision_field(grid_map, window)` (the
        same nodes, faster).
      map_size: optional [2] (width, height) in cells the uniform samples
        cover (see `map_bounds`).
      medial_fraction: static share of the N - 2 free nodes drawn from
        `medial_cells` (0 draws none and costs nothing). They follow the
        corridor share, so a corridor share above 1 - medial_fraction
        leaves fewer, still spread over the whole ridge; on a map without
        ridge cells they stay uniform.

    Returns:
      `Nodes`, with S and G validated like every other node.
    """
    n_free = n_nodes - 2
    key_along, key_across, key_uniform = jax.random.split(key, 3)
    lo, hi = map_bounds(grid_map, map_size)
    uniform = jax.random.uniform(
        key_uniform, (n_free, 2), minval=lo[None], maxval=hi[None]
    )
    along = jax.random.uniform(key_along, (n_free, 1))
    across = jax.random.uniform(
        key_across, (n_free, 1), minval=-0.5, maxval=0.5
    )
    axis = goal - start
    normal = jnp.stack([-axis[1], axis[0]]) / jnp.maximum(
        jnp.linalg.norm(axis), 1e-12
    )
    corridor = (
        start[None]
        + along * axis[None]
        + across * corridor_width * normal[None]
    )
    n_corridor = jnp.round(corridor_fraction * n_free).astype(jnp.int32)
    slot = jnp.arange(n_free)
    free = uniform
    n_medial = round(medial_fraction * n_free)
    if n_medial > 0:
        # The slots the corridor leaves (traced), spread over all the ridge.
        used = jnp.minimum(n_medial, n_free - n_corridor)
        medial, has_ridge = sample_medial(
            jax.random.fold_in(key, 1), grid_map, radius, n_medial, used
        )
        # Medial points fill the slots after the corridor share.
        rank = jnp.clip(slot - n_corridor, 0, n_medial - 1)
        in_medial = (slot >= n_corridor) & (slot < n_corridor + n_medial)
        free = jnp.where((in_medial & has_ridge)[:, None], medial[rank], free)
    in_corridor = slot < n_corridor
    free = jnp.where(in_corridor[:, None], corridor, free)
    xy = jnp.concatenate([start[None], goal[None], free], axis=0)
    xy = xy.astype(jnp.float32)
    valid = points_free(grid_map, xy, radius, window, field=field)
    return Nodes(xy=xy, valid=valid)
