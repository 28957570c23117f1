"""Shared test helpers: small maps and tolerances keyed by dtype."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from jaxprm.maps import GridMap

# Tolerances by dtype, relaxed on accelerators by the caller if needed.
TOLERANCE = {np.float32: 1e-5, np.float64: 1e-10}


def room_map(h=40, w=60, res=0.5, origin=(0.0, 0.0), wall_col=None):
    """A walled room with an optional inner wall that has a gap."""
    occ = np.zeros((h, w), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    if wall_col is not None:
        occ[: h // 2, wall_col] = True
    return GridMap.from_occupancy(occ, res, origin), occ


def seven_problems():
    """Two 24 x 24 maps (a wall and its mirror image) and 7 problems on
    them: (maps, starts [7, 2], goals [7, 2], keys [7], radius [7])."""
    import jax

    occ = np.zeros((24, 24), bool)
    occ[12, :17] = True
    maps = (GridMap.from_occupancy(occ), GridMap.from_occupancy(occ[::-1]))
    b = 7
    rng = np.random.default_rng(3)
    starts = np.array([2.0, 2.0]) + rng.uniform(0, 2, (b, 2))
    goals = np.array([21.0, 21.0]) - rng.uniform(0, 2, (b, 2))
    keys = jax.random.split(jax.random.key(5), b)
    radius = rng.uniform(0.1, 0.4, b)
    return maps, starts, goals, keys, radius


def random_block_map(rng, h=40, w=50, n_blocks=12, res=1.0):
    occ = np.zeros((h, w), bool)
    for _ in range(n_blocks):
        r0, c0 = rng.integers(0, h - 3), rng.integers(0, w - 3)
        occ[r0 : r0 + rng.integers(1, 8), c0 : c0 + rng.integers(1, 8)] = True
    return occ


def roadmap_dijkstra(rm, source=0):
    """scipy Dijkstra costs from `source` on a roadmap's undirected edges."""
    nbr = np.asarray(rm.nbr)
    w = np.asarray(rm.weight, np.float64)
    n = nbr.shape[0]
    ok = (nbr < n) & np.isfinite(w)
    u, j = np.nonzero(ok)
    v = nbr[u, j]
    mat = np.full((n, n), np.inf)
    np.minimum.at(mat, (u, v), w[u, j])
    np.minimum.at(mat, (v, u), w[u, j])
    fin = np.isfinite(mat)
    graph = coo_matrix((mat[fin], np.nonzero(fin)), shape=(n, n)).tocsr()
    return dijkstra(graph, indices=source)
