"""Graph search as a fixed-size Bellman relaxation (paper II.C(2)).

The roadmap is an [N, K] neighbour table (sentinel N for an absent edge)
with weights (inf where absent); every entry is an undirected edge. A
sweep relaxes every edge in both directions. A*-style pruning drops a
relaxation whose value plus eta times the heuristic cannot beat the goal's
current cost, so with an admissible heuristic and eta = 1 the goal's cost is
optimal, and with eta > 1 it is at most eta times optimal (weighted A*). The
canonical loop::

    g = inf; g[S] = 0
    while something changed and sweeps < max_sweeps:
        for each block of nodes, in order:
            g[block] = min(g[block], relax_edges_into(block, g))

How it runs fast on a CPU. Each node pulls from a symmetric table: its own K
slots plus the slots of the edges other nodes list towards it (a reverse table
built once per call by one integer sort, with an exact overflow list for the
rare node that has more in-edges than the table holds; only those nodes are
gathered for the extra in-edges, 16 at a time). A sweep is then gathers only,
no scatter, beyond those few nodes. The nodes are visited in blocks of 16, in
order of decreasing priority (the heuristic by default: far from the target
first; by index without one), in the same order every sweep, each block reading
the costs the blocks before it just wrote (block Gauss-Seidel): a cost travels
along many edges per sweep instead of one, so a few sweeps replace dozens. The
block size stays 16 at every N: a cap on the number of blocks (64 once) made
each block a Jacobi sweep over up to N / 64 nodes, and at N = 1e5 took over 500
sweeps instead of about 30. Sweeping backwards on alternate sweeps needed more
sweeps on the reference problem, so every sweep runs forwards. With one block
(N <= 16) this is the plain Jacobi sweep.

After convergence each node's parent is the neighbour u minimising
g(u) + w(u, v) (ties to the lower g(u), then the smaller index); with
positive weights the parent pointers never form a cycle (see `relax` for
weights below float32's resolution of the costs). Without pruning the
costs equal Dijkstra's (any order of relaxations converges to them).
Pruning by an inadmissible heuristic can leave a node's cost above the sum
along its parent chain (an upstream node improved later and the update was
pruned); the planner therefore measures the extracted path itself.
The search is discrete; no gradient flows through it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .maps import concrete_array


def _cumsum(x: jax.Array) -> jax.Array:
    """Inclusive prefix sum of a 1-D int32 array of small counts.

    By products with triangular 0/1 matrices, blocked (exact in float32
    below 2^24). XLA on CPU turns `jnp.cumsum` into a scan of many small
    kernels, slow to compile; this is one or two matrix products.
    """
    e = x.shape[0]
    hp = jax.lax.Precision.HIGHEST
    # Blocks of about sqrt(e): the products cost e * block operations.
    block = int(np.clip(2 ** round(np.log2(max(e, 1)) / 2), 32, 256))
    if e <= 256:
        tri = np.triu(np.ones((e, e), np.float32))
        return jnp.dot(x.astype(jnp.float32), tri, precision=hp).astype(
            jnp.int32
        )
    nb = -(-e // block)
    rows = jnp.pad(x, (0, nb * block - e)).reshape(nb, block)
    tri = np.triu(np.ones((block, block), np.float32))
    within = jnp.dot(rows.astype(jnp.float32), tri, precision=hp).astype(
        jnp.int32
    )
    totals = within[:, -1]
    offsets = _cumsum(totals) - totals
    return (within + offsets[:, None]).reshape(-1)[:e]


def _compact(mask: jax.Array, size: int, fill: int) -> jax.Array:
    """`jnp.nonzero(mask, size=size, fill_value=fill)[0]` of a 1-D mask.

    The same indices (increasing, then `fill`), from `_cumsum` and one
    scatter: fewer kernels to compile than `jnp.nonzero`.
    """
    e = mask.shape[0]
    rank = _cumsum(mask.astype(jnp.int32)) - 1
    at = jnp.where(mask & (rank < size), rank, size)
    return (
        jnp.full((size,), fill, jnp.int32)
        .at[at]
        .set(jnp.arange(e, dtype=jnp.int32), mode="drop")
    )


class SearchResult(NamedTuple):
    """Output of `relax`."""

    cost: jax.Array  # [N] float32, g values (inf where unreached)
    parent: jax.Array  # [N] int32, parent node, N where none
    sweeps: jax.Array  # [] int32, relaxation sweeps run
    # [] bool, the last sweep changed nothing or N - 1 sweeps ran (as many as
    # any shortest path has edges: Bellman-Ford's bound)
    converged: jax.Array


class Path(NamedTuple):
    """A node path in a fixed-capacity padded array."""

    nodes: jax.Array  # [P] int32 node indices from source; padding repeats
    count: jax.Array  # [] int32, number of valid entries
    overflow: jax.Array  # [] bool, the path did not fit the capacity


# Nodes per block of the Gauss-Seidel sweep: blocks = ceil(N / this).
_BLOCK_NODES = 16
# Positions per chunk of the in-edge layers beyond the pull table: only the
# nodes with more in-edges than the table holds are gathered, this many at a
# time (rare: on the reference problem, none in fresh roadmaps and at most
# one in a repaired one).
_LAYER_ROWS = 16


class _Table(NamedTuple):
    """The symmetric pull table in visiting order (see `_pull_table`)."""

    src: jax.Array  # [M, W] int32 source position (M: none)
    orig: jax.Array  # [M, W] int32 source node index (N: none)
    weight: jax.Array  # [M, W] float32 (inf: none)
    first: jax.Array  # [M + 1] int32 start of each position's in-edges
    n_in: jax.Array  # [M] int32 in-edges of each position
    edge_src: jax.Array  # [N * K + 1] int32 in-edges sorted by target:
    edge_orig: jax.Array  # source position, source node index,
    edge_weight: jax.Array  # weight (the last entry is "none")
    layers: jax.Array  # [] int32 layers of in-edges beyond the table
    crowded: jax.Array  # [C] int32 positions with in-edges beyond it, then M
    crowded_chunks: jax.Array  # [] int32 chunks of _LAYER_ROWS among them


def _sort_order(key: jax.Array, bound: int) -> jax.Array:
    """argsort of int32 keys in [0, bound), stable, by one int32 sort.

    Packs (key, index) into one int32 where it fits: XLA sorts a single
    int32 array fast on CPU, while argsort calls a comparator per pair.
    """
    n = key.shape[0]
    if bound * n < 2**31:
        return (jnp.sort(key * n + jnp.arange(n, dtype=jnp.int32)) % n).astype(
            jnp.int32
        )
    return jnp.argsort(key, stable=True).astype(jnp.int32)


def _visit_order(priority: jax.Array) -> jax.Array:
    """Node indices by decreasing priority (ties and non-finite: by index).

    The order only sets how fast the sweeps converge, never the result, so
    the priority is quantised to fit the packed sort.
    """
    n = priority.shape[0]
    levels = max(1, min(2**20, (2**31 - 1) // max(n, 1)))
    ok = jnp.isfinite(priority)
    hi = jnp.max(jnp.where(ok, priority, -jnp.inf))
    lo = jnp.min(jnp.where(ok, priority, jnp.inf))
    span = jnp.where(hi > lo, hi - lo, 1.0)
    q = jnp.floor((hi - priority) / span * (levels - 1))
    q = jnp.where(ok, jnp.clip(q, 0, levels - 1), levels - 1)
    return _sort_order(q.astype(jnp.int32), levels)


def _pull_table(nbr, weight, order, m, reverse_width):
    """Forward plus reverse slots of every node, rows in visiting order.

    Row p lists the edges into node order[p]: its own K slots, then up to
    `reverse_width` slots that other nodes list towards it (found by one
    sort of the slots by target). A slot whose reverse is already one of
    the target's own slots (same source, same weight) is left out: it
    would relax the same thing twice. In-edges beyond the width stay in
    the sorted list, and are relaxed in layers of `reverse_width` (none
    in most roadmaps).
    """
    n, k = nbr.shape
    e = n * k
    pos_of = (
        jnp.full((n + 1,), m, jnp.int32)
        .at[order]
        .set(jnp.arange(n, dtype=jnp.int32))
    )
    nbr_pad = jnp.concatenate([nbr, jnp.full((1, k), n, nbr.dtype)])
    w_pad = jnp.concatenate([weight, jnp.full((1, k), jnp.inf, weight.dtype)])
    u = jnp.arange(n, dtype=nbr.dtype)[:, None, None]
    mirrored = jnp.any(
        (nbr_pad[nbr] == u) & (w_pad[nbr] == weight[..., None]), axis=-1
    )
    usable = (nbr < n) & jnp.isfinite(weight) & ~mirrored
    # Targets as positions; m for none, sorted to the end.
    target = jnp.where(usable, pos_of[jnp.minimum(nbr, n)], m).reshape(-1)
    edge = _sort_order(target, m + 1)
    n_in = jnp.zeros((m + 1,), jnp.int32).at[target].add(1)[:m]
    first = jnp.concatenate([jnp.zeros((1,), jnp.int32), _cumsum(n_in)])
    edge_orig = jnp.concatenate([edge // k, jnp.array([n], jnp.int32)])
    flat_w = jnp.concatenate([weight.reshape(-1), jnp.array([jnp.inf])])
    edge_weight = jnp.concatenate(
        [flat_w[edge], jnp.array([jnp.inf], jnp.float32)]
    )
    edge_orig = jnp.where(jnp.isfinite(edge_weight), edge_orig, n)
    table_rows = _in_edge_layer(
        first, n_in, edge_orig, edge_weight, 0, reverse_width, e
    )
    fwd_orig = jnp.pad(
        jnp.where(nbr < n, nbr, n)[order],
        ((0, m - n), (0, 0)),
        constant_values=n,
    )
    fwd_w = jnp.pad(
        weight[order], ((0, m - n), (0, 0)), constant_values=jnp.inf
    )
    orig = jnp.concatenate([fwd_orig, table_rows[0]], axis=1)
    w = jnp.concatenate([fwd_w, table_rows[1]], axis=1)
    max_in = jnp.max(n_in)
    layers = jnp.maximum(max_in - 1, 0) // reverse_width
    beyond = n_in > reverse_width
    n_chunks = -(-m // _LAYER_ROWS)
    crowded = _compact(beyond, n_chunks * _LAYER_ROWS, m)
    crowded_chunks = -(-jnp.sum(beyond, dtype=jnp.int32) // _LAYER_ROWS)
    return _Table(
        src=pos_of[orig],
        orig=orig,
        weight=w,
        first=first,
        n_in=n_in,
        edge_src=pos_of[edge_orig],
        edge_orig=edge_orig,
        edge_weight=edge_weight,
        layers=layers.astype(jnp.int32),
        crowded=crowded,
        crowded_chunks=crowded_chunks,
    )


def _layer_rows(table, layer, chunk, k, e):
    """One chunk of the crowded positions and their in-edges of one layer.

    Returns (rows [_LAYER_ROWS] int32 positions, M where none;
    at [_LAYER_ROWS, K] int32 indices into the sorted in-edges of layer
    `layer` + 1, K per layer, e where none).
    """
    rows = jax.lax.dynamic_slice(
        table.crowded, (chunk * _LAYER_ROWS,), (_LAYER_ROWS,)
    )
    n_in = jnp.pad(table.n_in, (0, 1))[rows]
    r = (layer + 1) * k + jnp.arange(k, dtype=jnp.int32)[None, :]
    held = r < n_in[:, None]
    return rows, jnp.where(held, table.first[rows][:, None] + r, e)


def _in_edge_layer(first, n_in, edge_orig, edge_weight, layer, width, e):
    """In-edges [layer * width, (layer + 1) * width) of every position.

    Returns (orig [M, width], weight [M, width]); N / inf where absent.
    """
    r = layer * width + jnp.arange(width, dtype=jnp.int32)[None, :]
    held = r < n_in[:, None]
    at = jnp.where(held, first[:-1, None] + r, e)
    return edge_orig[at], edge_weight[at]


def _check_node(name: str, node, n: int) -> None:
    """Raises ValueError for a concrete node index outside [0, n)."""
    value = concrete_array(node, None)
    if value is None:
        return
    if value.shape != () or not np.issubdtype(value.dtype, np.integer):
        raise ValueError(f"{name}={node!r} must be an integer node index")
    if not 0 <= int(value) < n:
        raise ValueError(f"{name}={int(value)} must be in [0, {n})")


def _check_per_node(name: str, values, n: int) -> None:
    if values is not None and np.shape(values) != (n,):
        raise ValueError(
            f"{name} must have shape [{n}] (one per node), got "
            f"{np.shape(values)}"
        )


def _check_relax_inputs(nbr, weight, source, target, eta, max_sweeps, per_node):
    """Raises ValueError for inputs `relax` cannot search (concrete values
    are checked; traced ones are the caller's to validate)."""
    if np.ndim(nbr) != 2 or np.shape(weight) != np.shape(nbr):
        raise ValueError(
            f"nbr and weight must both be [N, K], got {np.shape(nbr)} and "
            f"{np.shape(weight)}"
        )
    n = np.shape(nbr)[0]
    _check_node("source", source, n)
    _check_node("target", target, n)
    for name, values in per_node.items():
        _check_per_node(name, values, n)
    if max_sweeps is not None and (
        not isinstance(max_sweeps, int | np.integer) or max_sweeps < 1
    ):
        raise ValueError(f"max_sweeps={max_sweeps!r} must be an int >= 1")
    w, table = concrete_array(weight), concrete_array(nbr, None)
    if w is not None and table is not None:
        bad = (table < n) & (np.isnan(w) | (w <= 0))
        if np.any(bad):
            shown = w.reshape(-1)[np.argmax(bad.reshape(-1))]
            raise ValueError(f"weight={shown:g} must be > 0 (inf: no edge)")
    e = concrete_array(eta)
    if e is not None:
        good = np.ravel(np.isfinite(e) & (e >= 1))
        if not good.all():
            shown = np.ravel(e)[np.argmin(good)]
            raise ValueError(f"eta={shown:g} must be finite and >= 1")


def relax(
    nbr: jax.Array,
    weight: jax.Array,
    source: int,
    target: int,
    heuristic: jax.Array | None = None,
    eta=1.0,
    max_sweeps: int | None = None,
    *,
    priority: jax.Array | None = None,
    g_init: jax.Array | None = None,
) -> SearchResult:
    """Single-source shortest paths by capped Bellman relaxation.

    Args:
      nbr: [N, K] int32 neighbour table, N (sentinel) for no edge.
      weight: [N, K] float32 edge weights, inf for no edge; > 0 elsewhere.
      source: start node index.
      target: goal node index (pruning bound).
      heuristic: optional [N] float32 estimate of the cost to the target;
        None disables pruning, giving Dijkstra's costs at every node
        (zeros still prune nodes costlier than the target).
      eta: [] heuristic weight >= 1 (traced).
      max_sweeps: static cap on sweeps (default N - 1, always enough).
      priority: optional [N] float32 visiting order, largest first (default
        the heuristic; by index without one). It changes only how many
        sweeps are needed, never the costs: pass the distance to the target
        when searching without a heuristic (classical PRM).
      g_init: optional [N] float32 warm start: upper bounds on the costs
        (inf where unknown; the source is set to 0). The result is the
        cold-start one only when every finite g_init[v] is at least the
        cost of some path from the source to v in this roadmap (e.g. old
        costs after edges were only added, or whose parent chain is intact
        with no heavier edge); a value below that can persist. Default
        None: the cold start, bit for bit.

    Returns:
      `SearchResult`. Without pruning, `cost` equals Dijkstra's distances.
      `parent[v]` is the neighbour u minimising cost[u] + w(u, v) (on
      ties the one of lower cost, then the smallest index; N for the
      source and unreached nodes), so along every parent chain the costs
      fall strictly, the chain ends at the source and its length is at
      most cost[v]. A positive weight below half a unit in the last place
      of the cost it is added to (float32: below 3e-5 at a cost of 1000)
      leaves that cost unchanged; two nodes so joined never point at each
      other, but a chain through three or more can cycle, which
      `extract_path` reports as overflow. The planner's edges are at least
      1e-3 cell long, so this needs costs above about 1.7e4 cells.

    Raises:
      ValueError: for nbr and weight not both [N, K], a concrete source or
        target outside [0, N), heuristic, priority or g_init not [N], a
        concrete weight that is NaN or <= 0 or a concrete eta below 1.
    """
    _check_relax_inputs(
        nbr,
        weight,
        source,
        target,
        eta,
        max_sweeps,
        dict(heuristic=heuristic, priority=priority, g_init=g_init),
    )
    nbr, weight = jnp.asarray(nbr), jnp.asarray(weight)
    n, k = nbr.shape
    if max_sweeps is None:
        max_sweeps = max(n - 1, 1)
    nbr = nbr.astype(jnp.int32)
    weight = jnp.where(nbr < n, weight, jnp.inf).astype(jnp.float32)
    eta = jnp.asarray(eta, jnp.float32)
    n_blocks = max(1, -(-n // _BLOCK_NODES))
    block = -(-n // n_blocks)
    m = block * n_blocks
    if heuristic is None:
        prune_h = jnp.zeros((n,), jnp.float32)
    else:
        prune_h = jnp.asarray(heuristic, jnp.float32)
    if priority is None:
        priority = heuristic
    if priority is None:
        order = jnp.arange(n, dtype=jnp.int32)
    else:
        order = _visit_order(jnp.asarray(priority, jnp.float32))
    table = _pull_table(nbr, weight, order, m, k)
    e = n * k
    h_pos = jnp.pad(prune_h[order], (0, m - n))
    h_pad = jnp.pad(h_pos, (0, 1))
    pos_of = (
        jnp.zeros((n,), jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))
    )
    src_pos = pos_of[source]
    dst_pos = pos_of[target]
    width = table.src.shape[1]

    def bound_of(g):
        if heuristic is None:
            return jnp.float32(jnp.inf)
        return g[dst_pos]

    def relax_block(b, g, bound):
        start = b * block
        src = jax.lax.dynamic_slice(table.src, (start, 0), (block, width))
        w = jax.lax.dynamic_slice(table.weight, (start, 0), (block, width))
        hb = jax.lax.dynamic_slice(h_pos, (start,), (block,))
        old = jax.lax.dynamic_slice(g, (start,), (block,))
        pull = g[src] + w
        keep = pull + eta * hb[:, None] < bound
        best = jnp.min(jnp.where(keep, pull, jnp.inf), axis=1)
        new = jnp.minimum(best, old)
        return jax.lax.dynamic_update_slice(g, new, (start,))

    def relax_layer(layer, g, bound):
        """One layer of the crowded positions' extra in-edges, all read
        from the same g (a Jacobi step; each position is written once)."""

        def chunk(c, g_out):
            rows, at = _layer_rows(table, layer, c, k, e)
            pull = g[table.edge_src[at]] + table.edge_weight[at]
            keep = pull + eta * h_pad[rows][:, None] < bound
            best = jnp.min(jnp.where(keep, pull, jnp.inf), axis=1)
            return g_out.at[rows].min(best)

        return jax.lax.fori_loop(0, table.crowded_chunks, chunk, g)

    def sweep(g):
        """One pass over all blocks, then over the extra in-edge layers."""
        bound = bound_of(g)
        before = g
        g = jax.lax.fori_loop(
            0, n_blocks, lambda i, g: relax_block(i, g, bound), g
        )
        g = jax.lax.fori_loop(
            0, table.layers, lambda i, g: relax_layer(i, g, bound), g
        )
        return g, jnp.any(g < before)

    def cond(state):
        _, changed, sweeps = state
        return changed & (sweeps < max_sweeps)

    def body(state):
        g, _, sweeps = state
        g, changed = sweep(g)
        return g, changed, sweeps + 1

    # Position m holds inf for the "none" slots.
    g0 = jnp.full((m + 1,), jnp.inf, jnp.float32).at[src_pos].set(0.0)
    if g_init is not None:
        warm = jnp.asarray(g_init, jnp.float32)[order]
        warm = jnp.pad(warm, (0, m + 1 - n), constant_values=jnp.inf)
        g0 = jnp.minimum(g0, warm).at[src_pos].set(0.0)
    g, changed, sweeps = jax.lax.while_loop(
        cond, body, (g0, jnp.array(True), jnp.int32(0))
    )
    parent = _parents(g, table, src_pos, n, m, k, e)
    return SearchResult(
        cost=g[pos_of],
        parent=parent[pos_of],
        sweeps=sweeps,
        converged=~changed | (sweeps >= n - 1),
    )


def _best_of(g_from, weight, orig, n):
    """Row minima of g_from + weight, with the g_from and the smallest orig
    of the entry attaining each: the least via, then the least g_from."""
    via = g_from + weight
    best = jnp.min(via, axis=1)
    tight = via == best[:, None]
    g_best = jnp.min(jnp.where(tight, g_from, jnp.inf), axis=1)
    first = tight & (g_from == g_best[:, None])
    frm = jnp.min(jnp.where(first, orig, n), axis=1)
    return best, g_best, frm


def _parents(g, table, src_pos, n, m, k, e):
    """Each reached node's best neighbour: argmin of g(u) + w(u, v).

    Ties go to the neighbour of lower cost, then to the smaller node index;
    N for the source and unreached nodes. Then g(parent) + w <= g(v) along
    every chain, so costs never rise along it and, with weights that
    change the costs they are added to, fall strictly: chains are acyclic,
    end at the source and cost at most g(v). A positive weight below half
    a unit in the last place of g(u) leaves g(u) + w == g(u) in float32;
    preferring the lower-cost neighbour keeps two such nodes from pointing
    at each other.
    """
    best, g_best, frm = _best_of(g[table.src], table.weight, table.orig, n)
    # One extra entry for the "none" position M of the crowded list.
    best = jnp.pad(best, (0, 1), constant_values=jnp.inf)
    g_best = jnp.pad(g_best, (0, 1), constant_values=jnp.inf)
    frm = jnp.pad(frm, (0, 1), constant_values=n)

    def chunk(i, c, state):
        best, g_best, frm = state
        rows, at = _layer_rows(table, i, c, k, e)
        b2, g2, f2 = _best_of(
            g[table.edge_src[at]],
            table.edge_weight[at],
            table.edge_orig[at],
            n,
        )
        b1, g1, f1 = best[rows], g_best[rows], frm[rows]
        # (via, g, index) compared in that order.
        second = (b2 < b1) | (
            (b2 == b1) & ((g2 < g1) | ((g2 == g1) & (f2 < f1)))
        )
        return (
            best.at[rows].set(jnp.where(second, b2, b1)),
            g_best.at[rows].set(jnp.where(second, g2, g1)),
            frm.at[rows].set(jnp.where(second, f2, f1)),
        )

    def layer(i, state):
        return jax.lax.fori_loop(
            0, table.crowded_chunks, lambda c, s: chunk(i, c, s), state
        )

    best, _, frm = jax.lax.fori_loop(
        0, table.layers, layer, (best, g_best, frm)
    )
    best, frm = best[:m], frm[:m]
    reached = jnp.isfinite(g[:m]) & jnp.isfinite(best)
    not_source = jnp.arange(m) != src_pos
    return jnp.where(reached & not_source, frm, n).astype(jnp.int32)


def extract_path(
    parent: jax.Array, source: int, target: int, capacity: int
) -> Path:
    """Follows parents from target back to source into a padded array.

    Args:
      parent: [N] int32 parents (N for none).
      source: start node.
      target: goal node.
      capacity: static P, the most nodes a path may hold.

    Returns:
      `Path` from source to target; count 0 when the target is not reached
      or the path is longer than P (then `overflow` is set).

    Raises:
      ValueError: for parent not [N], a concrete source or target outside
        [0, N) or a capacity below 1.
    """
    if np.ndim(parent) != 1:
        raise ValueError(f"parent must be [N], got shape {np.shape(parent)}")
    n = np.shape(parent)[0]
    _check_node("source", source, n)
    _check_node("target", target, n)
    if not isinstance(capacity, int | np.integer) or capacity < 1:
        raise ValueError(f"capacity={capacity!r} must be an int >= 1")
    parent = jnp.asarray(parent, jnp.int32)
    parent_pad = jnp.concatenate([parent, jnp.array([n], jnp.int32)])

    def step(node, _):
        return parent_pad[node], node

    last, backward = jax.lax.scan(
        step, jnp.int32(target), None, length=capacity
    )
    # backward[i] is the i-th node from the target; the source ends it.
    is_source = backward == source
    reached = jnp.any(is_source)
    count = jnp.where(reached, jnp.argmax(is_source) + 1, 0).astype(jnp.int32)
    # Neither source nor the end of the chain within capacity: too long.
    overflow = ~reached & (last != n) & (backward[-1] != n)
    i = jnp.arange(capacity)
    forward = backward[jnp.clip(count - 1 - i, 0, capacity - 1)]
    forward = jnp.where(i < count, forward, jnp.int32(target))
    return Path(nodes=forward.astype(jnp.int32), count=count, overflow=overflow)
