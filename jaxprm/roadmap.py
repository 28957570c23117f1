"""Roadmap construction: neighbours, dynamic k, Eq. 1 scoring, edge checks.

For every node u (paper II.C(1).3):

1. candidates: its C nearest valid nodes, from a dense N x N search for
   small N and a blocked grid search without the N x N term above
   (`dense_candidates`; exact, or flagged where a bound stops it), or
   from the older multi-level grid hash (`grid_candidates`);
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

The grid hash (`PlannerConfig(neighbor_search="grid")`, slower than the
blocked search and inexact for more nodes). Level l has cells of side
s * 2^l (s traced), hashed into a fixed table of T x T buckets and sorted
once; a node's candidates are the members of the 3 x 3 cells around it,
each read up to a fixed capacity. A node's search at a level is exact
when no bucket it reads overflowed and its C-th candidate lies within one
cell side (every closer node is then in the block). Each node takes the
finest exact level; a node exact at none is counted and flagged
(`KNN_OVERFLOW`), never silently approximated.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .collision import CollisionField, certify_segments, field_if_supported
from .maps import GridMap, round_product, sdf_at
from .search import _compact, _cumsum


class Roadmap(NamedTuple):
    """A fixed-size undirected roadmap."""

    nodes: jax.Array  # [N, 2] float32 world metres
    node_valid: jax.Array  # [N] bool
    nbr: jax.Array  # [N, K] int32 neighbour index, N where absent
    weight: jax.Array  # [N, K] float32 edge weight, inf where absent
    k_node: jax.Array  # [N] int32 connections asked for by each node
    # The last search on it (None where not kept), for warm starts:
    cost: jax.Array | None = None  # [N] float32 cost from `source`, inf
    parent: jax.Array | None = None  # [N] int32 parent towards source, N
    source: jax.Array | None = None  # [] int32 node searched from (0 or 1)
    # What the edges were certified and weighed with (None where unknown),
    # so a replan may keep the verdicts of edges far from any change:
    radius: jax.Array | None = None  # [] float32 robot radius, metres
    mu: jax.Array | None = None  # [] float32 clearance weight of the weights
    map_key: jax.Array | None = None  # [2] uint32 `maps.map_fingerprint`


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


# Rows per tile of `smallest_k`: each tile is reduced along its own major
# axis, which XLA on CPU vectorises well while the tile stays in cache.
_SELECT_TILE = 1024
# Widest rows `smallest_k` selects from by rounds of minima; XLA's TopK is
# faster above (measured on CPU for k of 11 to 41).
_SELECT_MAX_ROUNDS_WIDTH = 256


def smallest_k(x: jax.Array, k: int):
    """The k smallest entries of each row of x, ascending, ties to the
    lower index: `-jax.lax.top_k(-x, k)[0]` and `jax.lax.top_k(-x, k)[1]`.

    For rows of up to `_SELECT_MAX_ROUNDS_WIDTH` entries, by k rounds of a
    minimum over the row on the entries' float32 bits (for x >= 0 they
    order as the values do, inf last); a taken entry is set above every
    float. XLA's TopK on CPU is 1.2-6x slower at those widths
    (`experiments/bench_select.py`) and is used for wider rows. Neither
    does arithmetic, so the result has the same bits in every batch shape.

    Args:
      x: [..., M] float32, >= 0 or inf (no NaN).
      k: static, 1 <= k <= M.

    Returns:
      (values [..., k] float32, indices [..., k] int32).
    """
    m = x.shape[-1]
    if not 1 <= k <= m:
        raise ValueError(f"k={k} must be in [1, {m}]")
    if m > _SELECT_MAX_ROUNDS_WIDTH:
        neg, idx = jax.lax.top_k(-x, k)
        # Later slices can stop XLA from recognising TopK, and its fallback
        # sorts every row in full.
        barrier = jax.lax.optimization_barrier
        return barrier(-neg), barrier(idx.astype(jnp.int32))
    bits = jax.lax.bitcast_convert_type(x.astype(jnp.float32), jnp.int32)
    lows, firsts = _row_minima(bits, k, unique=False)
    return jax.lax.bitcast_convert_type(lows, jnp.float32), firsts


def smallest_k_packed(x: jax.Array, k: int):
    """`smallest_k` with one row minimum per round instead of two, exact
    where it says so.

    Each key is an entry's float32 bits with its low b = ceil(log2 M) bits
    replaced by the entry's index, so one minimum gives both and every key
    is distinct. Entries whose values agree in all but those b bits come
    out by index, not value: k + 1 entries are selected, and where their
    truncated bits strictly increase (ignoring inf), the first k are
    exactly `smallest_k`'s (an entry out of place shares its truncated bits
    with one it passes); `distinct` says where. The values returned are the
    entries' own.

    Args:
      x: [..., M] float32, >= 0 or inf (no NaN).
      k: static, 1 <= k < M.

    Returns:
      (values [..., k] float32, indices [..., k] int32, distinct [...] bool).
    """
    m = x.shape[-1]
    if not 1 <= k < m:
        raise ValueError(f"k={k} must be in [1, {m - 1}]")
    b = max(1, math.ceil(math.log2(m)))
    bits = jax.lax.bitcast_convert_type(x.astype(jnp.float32), jnp.int32)
    slot = jax.lax.broadcasted_iota(jnp.int32, bits.shape, bits.ndim - 1)
    keys = (bits & ~((1 << b) - 1)) | slot
    lows, _ = _row_minima(keys, k + 1, unique=True)
    idx = lows & ((1 << b) - 1)
    values = jnp.take_along_axis(x, idx[..., :k], axis=-1)
    finite = lows < jnp.int32(0x7F800000)  # below the bits of inf
    rising = (lows[..., 1:] >> b) > (lows[..., :-1] >> b)
    distinct = jnp.all(rising | ~finite[..., 1:], axis=-1)
    return values, idx[..., :k], distinct


def _row_minima(keys: jax.Array, k: int, *, unique: bool):
    """The k smallest int32 keys of each row, ascending, by k rounds of a
    row minimum, with their positions (ties to the lower one) unless the
    keys are `unique` (positions: None).

    Rows are reduced in tiles of `_SELECT_TILE` along their major axis
    (contiguous lanes). A taken key is set to the largest int32.
    """
    m = keys.shape[-1]
    shape = keys.shape[:-1] + (k,)
    rows = keys.reshape(-1, m)
    r = rows.shape[0]
    tile = max(1, min(r, _SELECT_TILE))
    n_tiles = -(-r // tile)
    rows = jnp.pad(rows, ((0, n_tiles * tile - r), (0, 0)))
    keys = rows.reshape(n_tiles, tile, m).transpose(0, 2, 1)  # [tiles, M, T]
    iota = jnp.arange(m, dtype=jnp.int32)[None, :, None]
    taken = jnp.int32(2**31 - 1)
    # A loop, not k unrolled rounds: the same kernels serve every round,
    # so XLA generates code for one round instead of k.
    empty = jnp.zeros((n_tiles, k, tile), jnp.int32)

    def one_round(i, state):
        keys, lows, firsts = state
        low = jnp.min(keys, axis=1, keepdims=True)
        lows = jax.lax.dynamic_update_slice(lows, low, (0, i, 0))
        if unique:
            return jnp.where(keys == low, taken, keys), lows, firsts
        first = jnp.min(jnp.where(keys == low, iota, m), axis=1, keepdims=True)
        firsts = jax.lax.dynamic_update_slice(firsts, first, (0, i, 0))
        return jnp.where(iota == first, taken, keys), lows, firsts

    no_firsts = empty[:, :0]  # unique keys: positions are not kept
    _, lows, firsts = jax.lax.fori_loop(
        0, k, one_round, (keys, empty, no_firsts if unique else empty)
    )

    def gather(out):
        out = out.transpose(0, 2, 1)
        return out.reshape(n_tiles * tile, k)[:r].reshape(shape)

    return gather(lows), None if unique else gather(firsts)


def _squared_norm(d: jax.Array) -> jax.Array:
    """dx * dx + dy * dy of [..., 2], with numpy's float32 bits.

    Every search path gets the same bits (see `maps.round_product`).
    """
    squares = round_product(d * d)
    return squares[..., 0] + squares[..., 1]


def segment_length(a: jax.Array, b: jax.Array) -> jax.Array:
    """|b - a| of [..., 2] points, with the same bits in every batch shape.

    The squares are rounded before they are added (`maps.round_product`),
    so an edge weight does not depend on how a batch is split.
    """
    squares = round_product((b - a) * (b - a))
    return jnp.sqrt(squares[..., 0] + squares[..., 1])


def _dense_rows(xy, valid, rows, n_candidates):
    """The full N x N search, for the given rows (node indices; None: all)."""
    n = xy.shape[0]
    if rows is None:
        rows = jnp.arange(n)
        xy_rows, valid_rows = xy, valid
    else:
        xy_rows, valid_rows = xy[rows], valid[rows]
    d2 = _squared_norm(xy_rows[:, None, :] - xy[None, :, :])
    usable = (
        valid_rows[:, None]
        & valid[None, :]
        & (jnp.arange(n)[None, :] != rows[:, None])
    )
    d2 = jnp.where(usable, d2, jnp.inf)
    near, idx = smallest_k(d2, n_candidates)
    present = jnp.isfinite(near)
    return (
        jnp.where(present, idx, n).astype(jnp.int32),
        jnp.where(present, jnp.sqrt(near), jnp.inf),
    )


# Candidates read per node by the blocked search, per wanted candidate.
_BLOCK_SLOTS_PER_CANDIDATE = 3.2
# Largest half-width, in cells, of a node's block.
_MAX_BLOCK_HALF_WIDTH = 12
# The second pass, for the nodes the first could not settle: this many
# times the slots, twice the half-width, in chunks of this many nodes (its
# cost per node grows as slots times half-width). Up to _SECOND_PASS_MIN
# nodes the full search of those few costs no more and compiles faster.
_SECOND_PASS_SCALE = 4
_SECOND_PASS_CHUNK = 32
_SECOND_PASS_MIN = 4096
# Rows per chunk of the exact fallback.
_FALLBACK_CHUNK = 32


def dense_candidates(
    xy: jax.Array,
    valid: jax.Array,
    n_candidates: int,
    *,
    full_search_rows: int | None = None,
):
    """The C nearest valid nodes of every node, exactly where it says so.

    The result is that of a full N x N search (`jax.lax.top_k` of minus
    the squared distances: sorted by distance, ties to the lower index).
    For larger N it is computed without the N x N matrix: the nodes are
    bucketed into a uniform grid over their bounding box, each node reads
    the largest square block of cells around it that holds at most M
    nodes (a summed-area table of the cell counts picks it), and keeps its
    C nearest there. Every node outside a block of half-width j cells is
    more than j cell sides away, so the block's answer is exact when its
    C-th distance is below that (or the block holds every node) and no two
    of its first C + 1 distances tie (`smallest_k_packed` selects them,
    and its `distinct` flag is stricter than no tie). The nodes this
    leaves unsettled (sparse outliers next to dense regions, regions
    denser than the average) get a second pass on the same grid with 4 M
    slots and blocks up to twice as wide, in chunks of 32 nodes, only as
    many as needed (above 4096 nodes; below, the full search takes them).
    What remains (ties; clusters of more than 4 M nodes within a few
    cells) is searched in full, in chunks of 32 rows. Uniform and
    corridor sampling leave a handful of ties at N = 1e3 to 1e5; a tight
    cluster of thousands of nodes leaves thousands, and the full search
    grows as N^2: `full_search_rows` bounds it, and the nodes beyond the
    bound keep the C nearest of the nodes their block read (true
    neighbours, not necessarily the nearest; ascending up to the low bits
    of `smallest_k_packed`) with `exact` False.

    Args:
      xy: [N, 2] node positions.
      valid: [N] bool.
      n_candidates: static C < N.
      full_search_rows: static bound on the nodes searched in full
        (rounded up to whole chunks of 32); None: no bound, every node
        exact.

    Returns:
      (idx [N, C] int32 with sentinel N, dist [N, C] float32, inf where
      absent; exact [N] bool, True where the row is the full search's,
      and for every invalid node).
    """
    n = xy.shape[0]
    c = n_candidates
    m = 8 * math.ceil(_BLOCK_SLOTS_PER_CANDIDATE * (c + 1) / 8)
    if n <= 2 * m:
        idx, dist = _dense_rows(xy, valid, None, c)
        return idx, dist, jnp.ones((n,), bool)
    return _blocked_candidates(xy, valid, c, m, full_search_rows)


class _BlockGrid(NamedTuple):
    """Nodes bucketed into a uniform grid (see `dense_candidates`)."""

    side: int  # static cells per axis
    cell_side: jax.Array  # [] metres
    cx: jax.Array  # [N] int32 cell column of each node
    cy: jax.Array  # [N] int32 cell row
    order: jax.Array  # [N] int32 nodes sorted by cell, then index
    first: jax.Array  # [side^2 + 1] int32 start of each cell in order
    table: jax.Array  # [side + 1, side + 1] int32 summed-area table


def _block_grid(xy, valid) -> _BlockGrid:
    """Buckets the valid nodes into a grid of about 4 N cells."""
    n = xy.shape[0]
    side = max(4, math.ceil(2.0 * math.sqrt(n)))
    big = jnp.float32(jnp.inf)
    lo = jnp.min(jnp.where(valid[:, None], xy, big), axis=0)
    hi = jnp.max(jnp.where(valid[:, None], xy, -big), axis=0)
    cell_side = jnp.maximum(jnp.max(hi - lo) / side, 1e-6)
    # No valid node: any finite frame will do.
    cell_side = jnp.where(jnp.isfinite(cell_side), cell_side, 1.0)
    lo = jnp.where(jnp.isfinite(lo), lo, 0.0)
    k = jnp.floor((xy - lo[None]) / cell_side)
    k = jnp.where(valid[:, None], jnp.clip(k, 0, side - 1), 0).astype(jnp.int32)
    cx, cy = k[:, 0], k[:, 1]
    cell = jnp.where(valid, cy * side + cx, side * side)
    n_keys = side * side + 1
    if n_keys * n < 2**31:
        # One int32 sort of (cell, index) keys: fast on CPU, where argsort
        # calls a comparator per pair.
        order = jnp.sort(cell * n + jnp.arange(n, dtype=jnp.int32)) % n
    else:
        order = jnp.argsort(cell, stable=True)
    counts = jnp.zeros((n_keys,), jnp.int32).at[cell].add(1)
    first = jnp.concatenate([jnp.zeros((1,), jnp.int32), _cumsum(counts[:-1])])
    # Summed-area table of the cell counts, by two triangular products.
    tri = jnp.tril(jnp.ones((side, side), jnp.float32))
    grid = counts[:-1].reshape(side, side).astype(jnp.float32)
    hp = jax.lax.Precision.HIGHEST
    sat = jnp.dot(jnp.dot(tri, grid, precision=hp), tri.T, precision=hp)
    table = jnp.pad(sat.astype(jnp.int32), ((1, 0), (1, 0)))
    return _BlockGrid(
        side, cell_side, cx, cy, order.astype(jnp.int32), first, table
    )


def _block_rows(xy, valid, grid: _BlockGrid, rows, c, m, j_max):
    """The blocked search for some nodes (see `dense_candidates`).

    Args:
      rows: [R] int32 node indices (< N).
      c: static C; m: static slots read per node; j_max: static largest
        half-width in cells.

    Returns:
      (idx [R, C] int32, sentinel N; dist [R, C] float32; exact [R] bool,
      where the block's answer is the full search's).
    """
    n = xy.shape[0]
    side, table = grid.side, grid.table
    j_max = min(j_max, side)
    cx, cy = grid.cx[rows], grid.cy[rows]
    # The largest half-width j whose block holds at most m nodes.
    js = jnp.arange(1, j_max + 1, dtype=jnp.int32)[None, :]
    r0 = jnp.clip(cy[:, None] - js, 0, side - 1)
    r1 = jnp.clip(cy[:, None] + js, 0, side - 1) + 1
    c0 = jnp.clip(cx[:, None] - js, 0, side - 1)
    c1 = jnp.clip(cx[:, None] + js, 0, side - 1) + 1
    block = table[r1, c1] - table[r0, c1] - table[r1, c0] + table[r0, c0]
    j = jnp.sum(block <= m, axis=1, dtype=jnp.int32)  # counts grow with j
    half = jnp.maximum(j, 1)

    # The block is 2j + 1 runs of the sorted order, one per cell row.
    t = jnp.arange(2 * j_max + 1, dtype=jnp.int32)[None, :]
    row = cy[:, None] - half[:, None] + t
    run_ok = (t <= 2 * half[:, None]) & (row >= 0) & (row < side)
    row = jnp.clip(row, 0, side - 1) * side
    col0 = jnp.clip(cx - half, 0, side - 1)[:, None]
    col1 = jnp.clip(cx + half, 0, side - 1)[:, None] + 1
    begin = grid.first[row + col0]
    # Where even the 3 x 3 block holds more than m nodes (j = 0), its first
    # m in the sorted order: true neighbours, not exact.
    run = jnp.where(run_ok, grid.first[row + col1] - begin, 0)
    runs = 2 * j_max + 1
    hp = jax.lax.Precision.HIGHEST
    ends = jnp.dot(
        run.astype(jnp.float32),
        jnp.triu(jnp.ones((runs, runs), jnp.float32)),
        precision=hp,
    ).astype(jnp.int32)
    total = ends[:, -1]
    slot = jnp.arange(m, dtype=jnp.int32)
    # Slot q lies in run t = #{s: ends[s] <= q}, at position begin[t] + q -
    # (ends[t] - run[t]) of the order: q + offset[t]. offset[t] is summed up
    # from its steps over the runs ending at or before q, in the same pass
    # as the count (no gathers of [R, M] indices).
    offset = begin - (ends - run)
    step = offset[:, 1:] - offset[:, :-1]
    passed = ends[:, None, :-1] <= slot[None, :, None]
    pos = (
        slot[None, :]
        + offset[:, :1]
        + jnp.sum(jnp.where(passed, step[:, None, :], 0), axis=-1)
    )
    member = slot[None, :] < total[:, None]
    cand = jnp.where(member, grid.order[jnp.clip(pos, 0, n - 1)], n)

    xy_pad = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])
    d2 = _squared_norm(xy[rows][:, None, :] - xy_pad[cand])
    usable = member & (cand != rows[:, None]) & valid[rows][:, None]
    d2 = jnp.where(usable, d2, jnp.inf)
    # Distinct: no two of the first C + 1 distances tie.
    near, pick, distinct = smallest_k_packed(d2, c)
    idx = jnp.take_along_axis(cand, pick, 1)
    present = jnp.isfinite(near)
    reach = half.astype(jnp.float32) * grid.cell_side * (1.0 - 1e-4)
    covered = jnp.sqrt(near[:, c - 1]) < reach
    n_valid = jnp.sum(valid, dtype=jnp.int32)
    exact = (j > 0) & distinct & (covered | (total == n_valid))
    return (
        jnp.where(present, idx, n).astype(jnp.int32),
        jnp.where(present, jnp.sqrt(near), jnp.inf),
        exact,
    )


def _blocked_candidates(xy, valid, c, m, full_search_rows):
    """`dense_candidates` by square blocks of a grid; see there."""
    n = xy.shape[0]
    grid = _block_grid(xy, valid)
    every = jnp.arange(n, dtype=jnp.int32)
    out_idx, out_dist, exact = _block_rows(
        xy, valid, grid, every, c, m, _MAX_BLOCK_HALF_WIDTH
    )
    exact = exact | ~valid
    chunk = _FALLBACK_CHUNK

    # The second pass: more slots and wider blocks, in chunks, only as
    # many as there are unsettled nodes.
    scale = _SECOND_PASS_SCALE
    if n > max(scale * m, _SECOND_PASS_MIN):
        rows_per = min(_SECOND_PASS_CHUNK, n)
        again = _compact(~exact, -(-n // rows_per) * rows_per, n)
        out_idx, out_dist, exact = _rows_in_chunks(
            lambda sel: _block_rows(
                xy, valid, grid, sel, c, scale * m, 2 * _MAX_BLOCK_HALF_WIDTH
            ),
            again,
            jnp.sum(~exact, dtype=jnp.int32),
            rows_per,
            (out_idx, out_dist, exact),
        )

    # The rest by the full search, only as many chunks as needed.
    n_chunks = -(-n // chunk)
    if full_search_rows is not None:
        n_chunks = min(n_chunks, max(1, -(-full_search_rows // chunk)))
    rows = _compact(~exact, n_chunks * chunk, n)
    n_run = jnp.minimum(jnp.sum(~exact, dtype=jnp.int32), n_chunks * chunk)
    out_idx, out_dist = _rows_in_chunks(
        lambda sel: _dense_rows(xy, valid, sel, c),
        rows,
        n_run,
        chunk,
        (out_idx, out_dist),
    )
    exact = exact.at[jnp.where(jnp.arange(rows.shape[0]) < n_run, rows, n)].set(
        True, mode="drop"
    )
    return out_idx, out_dist, exact


def _rows_in_chunks(search, rows, count, chunk, out):
    """Runs a row search on the first `count` entries of `rows`, by chunks.

    Args:
      search: [chunk] int32 node indices (< N) -> arrays with those rows.
      rows: [R] int32 node indices, padded with N (R a multiple of chunk).
      count: [] int32 entries to search; only the chunks holding them run.
      out: [N, ...] arrays the results are written into (padding dropped).

    Returns:
      `out` with the searched rows replaced.
    """
    n = out[0].shape[0]

    def step(i, out):
        sel = jax.lax.dynamic_slice(rows, (i * chunk,), (chunk,))
        got = search(jnp.minimum(sel, n - 1))
        return tuple(
            o.at[sel].set(g, mode="drop") for o, g in zip(out, got, strict=True)
        )

    return jax.lax.fori_loop(0, (count + chunk - 1) // chunk, step, out)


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
    d2 = jnp.where(self_or_absent, jnp.inf, _squared_norm(diff))
    d2 = jnp.where(valid[:, None], d2, jnp.inf)
    near, pick = smallest_k(d2, n_candidates)
    idx = jnp.take_along_axis(cand, pick, axis=1)
    present = jnp.isfinite(near)
    dist = jnp.where(present, jnp.sqrt(near), jnp.inf)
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
    best, pick = smallest_k(score, k_max)
    nbr = jnp.take_along_axis(cand, pick, axis=1)
    keep = jnp.isfinite(best) & (jnp.arange(k_max)[None, :] < k_node[:, None])
    return jnp.where(keep, nbr, n).astype(jnp.int32), pick.astype(jnp.int32)


def _phi(grid_map: GridMap, xy: jax.Array) -> jax.Array:
    res = grid_map.resolution
    return res / jnp.maximum(sdf_at(grid_map, xy), res)


def _edge_mean(end_a, mid, end_b):
    """Mean of an edge's values at its ends and midpoint; the ends are
    added first, so both directions of an edge get the same bits."""
    return ((end_a + end_b) + mid) / 3.0


def table_segments(xy: jax.Array, nbr: jax.Array):
    """The segments of a neighbour table, flattened.

    Args:
      xy: [N, 2] node positions, metres.
      nbr: [N, K] int32 neighbour table, sentinel N (the origin stands in).

    Returns:
      (a [N * K, 2], b [N * K, 2], length [N * K] float32 metres).
    """
    n, k = nbr.shape
    xy_pad = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])
    a = jnp.broadcast_to(xy[:, None, :], (n, k, 2)).reshape(-1, 2)
    b = xy_pad[nbr].reshape(-1, 2)
    return a, b, segment_length(a, b)


# Largest N whose tables are paired through a bitmap of the listed pairs
# (N * ceil(N / 32) words: 2 MiB per roadmap at this N); above, by reading
# each neighbour's row (`mirror_slots`).
_PAIR_BITMAP_MAX_NODES = 4096


def _pair_bits(nbr: jax.Array, keep: jax.Array) -> jax.Array:
    """[N, ceil(N / 32)] uint32, bit j of row i set where row i of the
    table lists j in a slot where `keep` holds.
    """
    n, k = nbr.shape
    words = -(-n // 32)
    # A node that a row lists again in a kept slot is set once.
    earlier = jnp.asarray(np.tril(np.ones((1, k, k), bool), -1))  # t < s
    again = jnp.any(
        (nbr[:, :, None] == nbr[:, None, :]) & keep[:, None, :] & earlier,
        axis=-1,
    )
    keep = keep & ~again & (nbr < n)
    rows = jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32)[:, None], (n, k))
    col = jnp.where(keep, nbr, 32 * words)  # past the row: dropped
    bit = jnp.left_shift(jnp.uint32(1), (col & 31).astype(jnp.uint32))
    # Distinct bits, so adding them sets them.
    return (
        jnp.zeros((n, words), jnp.uint32)
        .at[rows, col >> 5]
        .add(bit, mode="drop")
    )


def _listed_back(bits: jax.Array, nbr: jax.Array) -> jax.Array:
    """[N, K] bool: slot (i, s) is present and `bits` row nbr[i, s] has i."""
    n = nbr.shape[0]
    me = jnp.arange(n, dtype=jnp.int32)[:, None]
    word = bits[jnp.minimum(nbr, n - 1), me >> 5]
    return (((word >> (me & 31).astype(jnp.uint32)) & 1) == 1) & (nbr < n)


def _listed_back_where(nbr: jax.Array, flag: jax.Array | None) -> jax.Array:
    """[N, K] bool: slot (i, s) is present and node nbr[i, s] lists i in a
    slot where `flag` holds (None: in any slot); by a bitmap of the pairs
    up to `_PAIR_BITMAP_MAX_NODES`, else by reading the neighbour's row."""
    n, k = nbr.shape
    if n <= _PAIR_BITMAP_MAX_NODES:
        if flag is None:
            flag = jnp.ones((n, k), bool)
        return _listed_back(_pair_bits(nbr, flag), nbr)
    listed, back = mirror_slots(nbr)
    if flag is None:
        return listed
    return listed & flag[jnp.minimum(nbr, n - 1), back]


def mirror_slots(nbr: jax.Array):
    """Where a neighbour table lists a pair from both ends.

    Args:
      nbr: [N, K] int32 neighbour table, sentinel N.

    Returns:
      (mutual [N, K] bool: node nbr[i, s] lists i too;
      back [N, K] int32: the column where it does, 0 where not mutual).
    """
    n, k = nbr.shape
    nbr_pad = jnp.concatenate([nbr, jnp.full((1, k), n, nbr.dtype)])
    match = nbr_pad[nbr] == jnp.arange(n, dtype=nbr.dtype)[:, None, None]
    mutual = jnp.any(match, axis=-1) & (nbr < n)
    return mutual, jnp.argmax(match, axis=-1).astype(jnp.int32)


def certify_table(
    grid_map: GridMap,
    xy: jax.Array,
    nbr: jax.Array,
    radius,
    *,
    trace_steps: int,
    dense_samples: int,
    buffer_size: int,
    window: int,
    field: CollisionField | None = None,
    pair_capacity: int | None = None,
):
    """Certifies every neighbour-table edge (`collision.certify_segments`).

    Args:
      xy: [N, 2] node positions, metres.
      nbr: [N, K] int32 neighbour table, sentinel N.
      field: optional `collision.collision_field(grid_map, window)`; built
        here when not given (once per call: pass it to reuse it).
      pair_capacity: optional static P. A pair that both of its nodes list
        is then certified once, from its lower-index end, and both slots
        get that verdict: the first P such distinct pairs (row-major) are
        checked, the rest are not free and set the overflow flag. None:
        every slot is checked from its own row.

    Returns:
      (free [N, K] bool, length [N, K] float32 metres, SegmentCheck:
      `buffered` and `overflow` of the check, `free` of the flattened
      slots). Absent slots and coincident nodes are not free.
    """
    n, k = nbr.shape
    e = n * k
    a, b, length = table_segments(xy, nbr)
    # Coincident nodes would give zero-weight edges and parent cycles.
    present = (nbr < n).reshape(-1) & (length > 1e-3 * grid_map.resolution)
    if field is None:
        field = field_if_supported(grid_map, window)
    certify = dict(
        trace_steps=trace_steps,
        dense_samples=dense_samples,
        window=window,
        field=field,
    )
    if pair_capacity is None:
        check = certify_segments(
            grid_map, a, b, radius, buffer_size=buffer_size, active=present,
            **certify,
        )  # fmt: skip
        return check.free.reshape(n, k), length.reshape(n, k), check
    p = max(1, min(pair_capacity, e))
    mutual = _listed_back_where(nbr, None)
    twin = (mutual & (nbr < jnp.arange(n)[:, None])).reshape(-1)
    own = present & ~twin
    slots = _compact(own, p, e)
    slot_c = jnp.minimum(slots, e - 1)
    check = certify_segments(
        grid_map, a[slot_c], b[slot_c], radius,
        buffer_size=min(buffer_size, p), active=slots < e, **certify,
    )  # fmt: skip
    free = jnp.zeros((e,), bool).at[slots].set(check.free, mode="drop")
    free = free.reshape(n, k)
    # A twin takes the verdict of its pair's slot in the lower row.
    twin_free = _listed_back_where(nbr, free)
    free = jnp.where(twin.reshape(n, k), twin_free, free)
    overflow = check.overflow | (jnp.sum(own, dtype=jnp.int32) > p)
    return (
        free,
        length.reshape(n, k),
        check._replace(free=free.reshape(-1), overflow=overflow),
    )


def edge_weights(grid_map: GridMap, xy, nbr, length, mu) -> jax.Array:
    """Eq. 2's clearance-weighted lengths length * (1 + mu * phi) of a table.

    phi = res / max(d, res), d the distance field, is averaged over the two
    ends and the midpoint (at the nodes once, at the midpoints per edge):
    dimensionless, in (0, 1], 1 next to obstacles.

    Args:
      xy: [N, 2] node positions, metres.
      nbr: [N, K] int32 neighbour table, sentinel N.
      length: [N, K] edge lengths, metres.
      mu: [] potential weight (traced).

    Returns:
      [N, K] float32 (absent slots get phi = 1; mask them yourself).
    """
    n, k = nbr.shape
    rows = jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32)[:, None], (n, k))
    return slot_weights(grid_map, xy, rows, nbr, length, mu)


def slot_weights(grid_map: GridMap, xy, rows, nbr, length, mu) -> jax.Array:
    """Eq. 2's clearance-weighted lengths of chosen slots (`edge_weights`).

    Args:
      xy: [N, 2] node positions, metres.
      rows: [...] int32 node of each slot (< N).
      nbr: [...] int32 its neighbour, sentinel N.
      length: [...] edge lengths, metres.
      mu: [] potential weight (traced).

    Returns:
      [...] float32, as `edge_weights` gives for the same slots.
    """
    xy_pad = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])
    phi_node = jnp.concatenate(
        [_phi(grid_map, xy), jnp.ones((1,), jnp.float32)]
    )
    phi = _edge_mean(
        phi_node[rows],
        _phi(grid_map, 0.5 * (xy[rows] + xy_pad[nbr])),
        phi_node[nbr],
    )
    return length * (1.0 + mu * phi)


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
    field: CollisionField | None = None,
):
    """Certifies every neighbour-table edge and weighs the free ones.

    `certify_table`, then `edge_weights` of every slot.

    Returns:
      (weight [N, K] float32, inf where absent or not certified,
      SegmentCheck of the flattened slots).
    """
    free, length, check = certify_table(
        grid_map,
        xy,
        nbr,
        radius,
        trace_steps=trace_steps,
        dense_samples=dense_samples,
        buffer_size=buffer_size,
        window=window,
        field=field,
    )
    weight = edge_weights(grid_map, xy, nbr, length, mu)
    return jnp.where(free, weight, jnp.inf), check


def count_undirected(nbr: jax.Array, weight: jax.Array) -> jax.Array:
    """Number of distinct undirected edges with finite weight."""
    n = nbr.shape[0]
    ok = jnp.isfinite(weight) & (nbr < n)
    # Mutual: the neighbour lists this node too, with a finite weight.
    mutual = _listed_back_where(nbr, ok)
    # A mutual pair is listed twice; count it once, from its smaller end.
    dup = ok & mutual & (nbr < jnp.arange(n)[:, None])
    return jnp.sum(ok, dtype=jnp.int32) - jnp.sum(dup, dtype=jnp.int32)
