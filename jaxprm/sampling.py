"""Roadmap node sampling (paper II.C(1).1 and II.C(1).2).

Node 0 is the start S and node 1 the goal G. Of the remaining N - 2 nodes,
a fraction lies in the corridor between S and G (uniform along the segment
S-G, uniform across it within the corridor width) and the rest is uniform
over the map's rectangle. Every node is then checked against the map with
the certified point test; invalid nodes stay in place, masked out, so all
shapes are fixed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .collision import CollisionField, points_free
from .maps import GridMap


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
) -> Nodes:
    """Samples N nodes: S, G, the corridor share, then uniform ones.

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
    in_corridor = jnp.arange(n_free) < n_corridor
    free = jnp.where(in_corridor[:, None], corridor, uniform)
    xy = jnp.concatenate([start[None], goal[None], free], axis=0)
    xy = xy.astype(jnp.float32)
    valid = points_free(grid_map, xy, radius, window, field=field)
    return Nodes(xy=xy, valid=valid)
