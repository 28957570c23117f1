"""Roadmap construction: neighbours, dynamic k, Eq. 1 scoring, edge checks.

For every node u (paper II.C(1).3):

1. candidates: its C nearest valid nodes, from a dense N x N search for
   small N or a multi-level grid hash for large N;
2. its number of connections k_u: the paper's rule
   k_u = max(floor(k_nb * (1 - h_u / h_max)), 3), or a variant that keeps
   at least ceil(k_nb / 2) (see `PlannerConfig.k_rule`); classical PRM uses
   k_u = k_nb;
3. the k_u candidates of lowest score = dist(u, v) + 0.5 * |h(v) - h_u|
   (paper Eq. 1; classical PRM: the k_u nearest);
4. each chosen edge is certified free through the distance field
   (`collision.certify_segments`) and weighted by its length times
   (1 + mu * phi), phi the clearance potential of Eq. 2's last line.

The edge table is [N, K_max] with sentinel N and a validity mask; each entry
is an undirected edge.

The grid hash. Level l has cells of side s * 2^l (s traced), hashed into a
fixed table of T x T buckets and sorted once; a node's candidates are the
members of the 3 x 3 cells around it, each read up to a fixed capacity. A
node's search at a level is exact when no bucket it reads overflowed and its
C-th candidate lies within one cell side (every closer node is then in the
block). Each node takes the finest exact level; a node exact at none is
counted and flagged (`KNN_OVERFLOW`), never silently approximated.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .collision import certify_segments
from .maps import GridMap, sdf_at


class Roadmap(NamedTuple):
    """A fixed-size undirected roadmap."""

    nodes: jax.Array  # [N, 2] float32 world metres
    node_valid: jax.Array  # [N] bool
    nbr: jax.Array  # [N, K] int32 neighbour index, N where absent
    weight: jax.Array  # [N, K] float32 edge weight, inf where absent
    k_node: jax.Array  # [N] int32 connections asked for by each node


class RoadmapStats(NamedTuple):
    """Counters and flags of roadmap construction."""

    knn_inexact: jax.Array  # [] int32 nodes whose candidates may be inexact
    knn_overflow: jax.Array  # [] bool, knn_inexact > 0
    edges_checked: jax.Array  # [] int32 directed edge slots certified
    edges_buffered: jax.Array  # [] int32 slots that needed the exact stage
    edge_overflow: jax.Array  # [] bool, the exact-stage buffer overflowed


def heuristic(xy: jax.Array, goal: jax.Array, kind: str) -> jax.Array:
    """Heuristic distance to the goal, metres.

    Args:
      xy: [..., 2] world points.
      goal: [2] world point.
      kind: static, "euclidean" or "manhattan".

    Returns:
      [...] float32.
    """
    d = xy - jnp.broadcast_to(goal, xy.shape)
    if kind == "euclidean":
        return jnp.sqrt(jnp.sum(d * d, axis=-1))
    if kind == "manhattan":
        return jnp.sum(jnp.abs(d), axis=-1)
    raise ValueError(f"heuristic={kind!r} must be 'euclidean' or 'manhattan'")


def dynamic_k(h: jax.Array, h_max, k_nb, rule: str) -> jax.Array:
    """Connections per node, paper II.C(1).3.

    Args:
      h: [N] heuristic of each node.
      h_max: [] heuristic of the start.
      k_nb: [] int32 base number of neighbours.
      rule: static; "paper": max(floor(k_nb * (1 - h / h_max)), 3);
        "half": the same with a floor of max(3, ceil(k_nb / 2));
        "fixed": k_nb for every node (classical PRM).

    Returns:
      [N] int32, each at most k_nb.
    """
    k_nb = jnp.asarray(k_nb, jnp.int32)
    if rule == "fixed":
        return jnp.broadcast_to(k_nb, h.shape)
    ratio = 1.0 - h / jnp.maximum(h_max, 1e-12)
    k = jnp.floor(k_nb.astype(jnp.float32) * ratio).astype(jnp.int32)
    if rule == "paper":
        floor = jnp.int32(3)
    elif rule == "half":
        floor = jnp.maximum(3, (k_nb + 1) // 2)
    else:
        raise ValueError(f"k_rule={rule!r} must be 'paper', 'half' or 'fixed'")
    return jnp.minimum(jnp.maximum(k, floor), k_nb)


def dense_candidates(xy: jax.Array, valid: jax.Array, n_candidates: int):
    """The C nearest valid nodes of every node by a full N x N search.

    Args:
      xy: [N, 2] node positions.
      valid: [N] bool.
      n_candidates: static C < N.

    Returns:
      (idx [N, C] int32 with sentinel N, dist [N, C] float32, inf where
      absent).
    """
    n = xy.shape[0]
    d = xy[:, None, :] - xy[None, :, :]
    d2 = jnp.sum(d * d, axis=-1)
    usable = valid[:, None] & valid[None, :] & ~jnp.eye(n, dtype=bool)
    d2 = jnp.where(usable, d2, jnp.inf)
    neg, idx = jax.lax.top_k(-d2, n_candidates)
    present = jnp.isfinite(neg)
    return (
        jnp.where(present, idx, n).astype(jnp.int32),
        jnp.where(present, jnp.sqrt(-neg), jnp.inf),
    )


def _grid_level(xy, valid, n_candidates, cell, table, capacity):
    """Candidates from one grid-hash level; also whether each is exact."""
    n = xy.shape[0]
    n_buckets = table * table
    cell_xy = jnp.floor(xy / cell).astype(jnp.int32)
    bucket = jnp.mod(cell_xy[:, 0], table) + table * jnp.mod(
        cell_xy[:, 1], table
    )
    bucket = jnp.where(valid, bucket, n_buckets)
    order = jnp.argsort(bucket, stable=True).astype(jnp.int32)
    first = jnp.searchsorted(
        bucket[order], jnp.arange(n_buckets + 1), side="left"
    ).astype(jnp.int32)
    counts = first[1:] - first[:-1]
    offsets = jnp.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    around = cell_xy[:, None, :] + offsets[None]  # [N, 9, 2]
    around_bucket = jnp.mod(around[..., 0], table) + table * jnp.mod(
        around[..., 1], table
    )
    slot = jnp.arange(capacity)[None, None, :]
    pos = first[around_bucket][..., None] + slot  # [N, 9, cap]
    member = slot < counts[around_bucket][..., None]
    cand = order[jnp.clip(pos, 0, n - 1)]
    cand = jnp.where(member, cand, n).reshape(n, -1)
    self_or_absent = (cand == jnp.arange(n)[:, None]) | (cand == n)
    xy_pad = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])
    diff = xy_pad[cand] - xy[:, None, :]
    d2 = jnp.where(self_or_absent, jnp.inf, jnp.sum(diff * diff, axis=-1))
    d2 = jnp.where(valid[:, None], d2, jnp.inf)
    neg, pick = jax.lax.top_k(-d2, n_candidates)
    idx = jnp.take_along_axis(cand, pick, axis=1)
    present = jnp.isfinite(neg)
    dist = jnp.where(present, jnp.sqrt(-neg), jnp.inf)
    full = jnp.any(counts[around_bucket] > capacity, axis=1)
    exact = ~full & (dist[:, -1] <= cell)
    return jnp.where(present, idx, n).astype(jnp.int32), dist, exact


def grid_candidates(
    xy: jax.Array,
    valid: jax.Array,
    n_candidates: int,
    cell_size,
    *,
    levels: int,
    table: int,
    capacity: int,
):
    """The C nearest valid nodes of every node by a multi-level grid hash.

    Args:
      xy: [N, 2] node positions, metres.
      valid: [N] bool.
      n_candidates: static C.
      cell_size: [] side of the finest cells, metres (traced).
      levels: static number of levels, each twice as coarse.
      table: static buckets per axis of the hash table (>= 3).
      capacity: static members read per bucket.

    Returns:
      (idx [N, C], dist [N, C], exact [N] bool). Where `exact` holds the
      candidates equal those of `dense_candidates` (up to ties).
    """
    n = xy.shape[0]
    idx = jnp.full((n, n_candidates), n, jnp.int32)
    dist = jnp.full((n, n_candidates), jnp.inf, jnp.float32)
    done = jnp.zeros((n,), bool)
    # Coarsest first, so finer exact levels overwrite it.
    for level in reversed(range(levels)):
        cell = cell_size * (2.0**level)
        i, d, ok = _grid_level(xy, valid, n_candidates, cell, table, capacity)
        take = ok | (level == levels - 1) & ~done
        idx = jnp.where(take[:, None], i, idx)
        dist = jnp.where(take[:, None], d, dist)
        done = done | ok
    return idx, dist, done | ~valid


def select_neighbors(
    cand: jax.Array,
    cand_dist: jax.Array,
    h: jax.Array,
    k_node: jax.Array,
    k_max: int,
    score_weight,
):
    """The k_u candidates of lowest Eq. 1 score for every node.

    Args:
      cand: [N, C] candidate indices (sentinel N).
      cand_dist: [N, C] distances (inf where absent).
      h: [N] heuristic of each node.
      k_node: [N] int32 connections per node (<= k_max).
      k_max: static K.
      score_weight: [] weight of |h(v) - h_u| (0.5 in the paper; 0 gives
        the nearest neighbours).

    Returns:
      (nbr [N, K] int32, sentinel N beyond k_u or where absent;
      pick [N, K] int32, the candidate column of each entry).
    """
    n = cand.shape[0]
    h_pad = jnp.concatenate([h, jnp.zeros((1,), h.dtype)])
    score = cand_dist + score_weight * jnp.abs(h_pad[cand] - h[:, None])
    score = jnp.where(jnp.isfinite(cand_dist), score, jnp.inf)
    neg, pick = jax.lax.top_k(-score, k_max)
    nbr = jnp.take_along_axis(cand, pick, axis=1)
    keep = jnp.isfinite(neg) & (jnp.arange(k_max)[None, :] < k_node[:, None])
    return jnp.where(keep, nbr, n).astype(jnp.int32), pick.astype(jnp.int32)


def clearance_potential(grid_map: GridMap, a: jax.Array, b: jax.Array):
    """Mean of phi = res / max(d, res) at an edge's ends and midpoint.

    Args:
      a: [..., 2], b: [..., 2] world metres.

    Returns:
      [...] dimensionless potential in (0, 1]; 1 next to obstacles.
    """
    pts = jnp.stack([a, 0.5 * (a + b), b], axis=-2)
    d = sdf_at(grid_map, pts)
    res = grid_map.resolution
    return jnp.mean(res / jnp.maximum(d, res), axis=-1)


def certify_edges(
    grid_map: GridMap,
    xy: jax.Array,
    nbr: jax.Array,
    radius,
    mu,
    *,
    trace_steps: int,
    dense_samples: int,
    buffer_size: int,
    window: int,
):
    """Certifies every neighbour-table edge and weighs the free ones.

    Returns:
      (weight [N, K] float32, inf where absent or not certified,
      SegmentCheck of the flattened slots).
    """
    n, k = nbr.shape
    present = nbr < n
    a = jnp.broadcast_to(xy[:, None, :], (n, k, 2)).reshape(-1, 2)
    b = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])[nbr].reshape(-1, 2)
    length = jnp.sqrt(jnp.sum((b - a) ** 2, axis=-1))
    # Coincident nodes would give zero-weight edges and parent cycles.
    present = present.reshape(-1) & (length > 1e-3 * grid_map.resolution)
    check = certify_segments(
        grid_map,
        a,
        b,
        radius,
        trace_steps=trace_steps,
        dense_samples=dense_samples,
        buffer_size=buffer_size,
        window=window,
        active=present,
    )
    weight = length * (1.0 + mu * clearance_potential(grid_map, a, b))
    weight = jnp.where(check.free, weight, jnp.inf)
    return weight.reshape(n, k), check


def count_undirected(nbr: jax.Array, weight: jax.Array) -> jax.Array:
    """Number of distinct undirected edges with finite weight."""
    n = nbr.shape[0]
    ok = jnp.isfinite(weight) & (nbr < n)
    nbr_pad = jnp.concatenate([nbr, jnp.full((1, nbr.shape[1]), n, nbr.dtype)])
    ok_pad = jnp.concatenate([ok, jnp.zeros((1, nbr.shape[1]), bool)])
    back = nbr_pad[nbr]  # [N, K, K]: the neighbour's own table
    mutual = jnp.any(
        (back == jnp.arange(n)[:, None, None]) & ok_pad[nbr], axis=-1
    )
    # A mutual pair is listed twice; count it once, from its smaller end.
    dup = ok & mutual & (nbr < jnp.arange(n)[:, None])
    return jnp.sum(ok, dtype=jnp.int32) - jnp.sum(dup, dtype=jnp.int32)
