"""Bellman relaxation against scipy's Dijkstra and path extraction."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from jaxprm import search

# Jitted once per shape: called eagerly, every operation outside the loops
# would compile on its own. (test_eager_equals_jit compares the two.)
relax = jax.jit(
    search.relax, static_argnums=(2, 3), static_argnames="max_sweeps"
)
extract_path = jax.jit(search.extract_path, static_argnums=(1, 2, 3))


def random_graph(rng, n=60, k=5, p_missing=0.3):
    nbr = rng.integers(0, n, size=(n, k))
    nbr[rng.random((n, k)) < p_missing] = n
    nbr[nbr == np.arange(n)[:, None]] = n
    weight = rng.uniform(0.1, 5.0, size=(n, k)).astype(np.float32)
    weight[nbr == n] = np.inf
    return nbr.astype(np.int32), weight


def scipy_costs(nbr, weight, source):
    n = nbr.shape[0]
    rows, cols = np.nonzero(nbr < n)
    u, v, w = rows, nbr[rows, cols], weight[rows, cols].astype(np.float64)
    # Undirected; keep the lighter of parallel edges.
    mat = np.full((n, n), np.inf)
    np.minimum.at(mat, (u, v), w)
    np.minimum.at(mat, (v, u), w)
    finite = np.isfinite(mat)
    graph = coo_matrix((mat[finite], np.nonzero(finite)), shape=(n, n))
    return dijkstra(graph.tocsr(), directed=True, indices=source)


@pytest.mark.parametrize("seed", range(5))
def test_costs_equal_dijkstra(seed):
    rng = np.random.default_rng(seed)
    nbr, weight = random_graph(rng)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    ref = scipy_costs(nbr, weight, 0)
    got = np.asarray(res.cost, np.float64)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)
    assert bool(res.converged)


@pytest.mark.parametrize("seed", range(5))
def test_path_cost_matches_and_chain_is_valid(seed):
    rng = np.random.default_rng(seed + 10)
    nbr, weight = random_graph(rng, p_missing=0.1)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    path = extract_path(res.parent, 0, 1, capacity=64)
    count = int(path.count)
    nodes = np.asarray(path.nodes)[:count]
    assert nodes[0] == 0 and nodes[-1] == 1
    ref = scipy_costs(nbr, weight, 0)
    if not np.isfinite(ref[1]):
        assert count == 0
        return
    # Sum the weights along the chain, each edge looked up in either table.
    total = np.float32(0.0)
    for u, v in zip(nodes[:-1], nodes[1:], strict=True):
        w_uv = weight[u][nbr[u] == v]
        w_vu = weight[v][nbr[v] == u]
        total = np.float32(
            total + min(w_uv.min(initial=np.inf), w_vu.min(initial=np.inf))
        )
    np.testing.assert_allclose(total, ref[1], rtol=1e-5)
    np.testing.assert_allclose(float(res.cost[1]), ref[1], rtol=1e-5)


def test_admissible_pruning_keeps_goal_cost():
    rng = np.random.default_rng(3)
    n = 80
    xy = rng.uniform(0, 10, size=(n, 2))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    nbr = np.argsort(d, axis=1)[:, :6].astype(np.int32)
    weight = np.take_along_axis(d, nbr, 1).astype(np.float32)
    h = np.linalg.norm(xy - xy[1], axis=1).astype(np.float32)
    plain = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    pruned = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1, jnp.asarray(h))
    np.testing.assert_allclose(pruned.cost[1], plain.cost[1], rtol=1e-6)
    # Weighted A*: at most eta times optimal.
    weighted = relax(
        jnp.asarray(nbr), jnp.asarray(weight), 0, 1, jnp.asarray(h), eta=2.0
    )
    assert float(weighted.cost[1]) <= 2.0 * float(plain.cost[1]) + 1e-4


def test_many_blocks_give_dijkstra_costs_and_valid_parents():
    # N = 3000 nodes make 188 blocks of 16 (more than the 64 blocks the
    # sweep was once capped at): every cost equals Dijkstra's, with and
    # without A* pruning at the goal, and every parent chain is a chain of
    # roadmap edges whose weights sum to at most the node's cost.
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(11)
    n, k = 3000, 6
    xy = rng.uniform(0, 100, size=(n, 2))
    d, nbr = cKDTree(xy).query(xy, k + 1)
    nbr, weight = nbr[:, 1:].astype(np.int32), d[:, 1:].astype(np.float32)
    h = np.linalg.norm(xy - xy[1], axis=1).astype(np.float32)
    plain = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    pruned = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1, jnp.asarray(h))
    ref = scipy_costs(nbr, weight, 0)
    got = np.asarray(plain.cost, np.float64)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)
    assert np.isfinite(ref[1]) and bool(plain.converged)
    np.testing.assert_allclose(float(pruned.cost[1]), ref[1], rtol=1e-5)
    parent = np.asarray(plain.parent)
    w = {}
    for u in range(n):
        for j in range(k):
            key = (min(u, nbr[u, j]), max(u, nbr[u, j]))
            w[key] = min(w.get(key, np.inf), float(weight[u, j]))
    for v in np.flatnonzero(fin)[1:]:
        u = parent[v]
        assert got[u] + w[(min(u, v), max(u, v))] <= got[v] * (1 + 1e-6)


def test_unreachable_and_overflow():
    # A chain 0-2-3-...-9-1 of 10 nodes and an isolated node.
    n = 11
    nbr = np.full((n, 1), n, np.int32)
    chain = [0, 2, 3, 4, 5, 6, 7, 8, 9, 1]
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        nbr[a, 0] = b
    weight = np.where(nbr < n, 1.0, np.inf).astype(np.float32)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    assert float(res.cost[1]) == 9.0 and np.isinf(float(res.cost[10]))
    full = extract_path(res.parent, 0, 1, capacity=10)
    assert int(full.count) == 10 and not bool(full.overflow)
    short = extract_path(res.parent, 0, 1, capacity=5)
    assert int(short.count) == 0 and bool(short.overflow)
    none = extract_path(res.parent, 0, 10, capacity=5)
    assert int(none.count) == 0 and not bool(none.overflow)
    capped = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1, max_sweeps=3)
    assert not bool(capped.converged) and int(capped.sweeps) == 3


@pytest.mark.parametrize("n", [2, 6])
def test_n_minus_one_sweeps_are_converged(n):
    # A chain 0-1-...-(n-1) in one block, visited in index order: every
    # sweep settles one more node, the last one in sweep n - 1, which
    # therefore still changes something.
    nbr = np.full((n, 2), n, np.int32)
    nbr[:-1, 0] = np.arange(1, n)
    nbr[1:, 1] = np.arange(n - 1)
    weight = np.where(nbr < n, 1.0, np.inf).astype(np.float32)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, n - 1)
    np.testing.assert_array_equal(res.cost, np.arange(n, dtype=np.float32))
    assert int(res.sweeps) == n - 1 and bool(res.converged)


def test_eager_equals_jit():
    rng = np.random.default_rng(42)
    nbr, weight = random_graph(rng, n=20, k=3)
    args = (jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    jitted = relax(*args)
    with jax.disable_jit():
        eager = search.relax(*args)
    np.testing.assert_array_equal(eager.cost, jitted.cost)
    np.testing.assert_array_equal(eager.parent, jitted.parent)


def smallest_index_parents(nbr, weight, cost, source):
    """[N] the u minimising cost[u] + w over every slot joining u and v
    (both directions), in float32, ties to the lower cost[u], then the
    smaller index; N for the source and unreached nodes."""
    n = nbr.shape[0]
    best = np.full(n, np.inf, np.float32)
    g_best = np.full(n, np.inf, np.float32)
    parent = np.full(n, n, np.int64)
    rows, cols = np.nonzero(nbr < n)
    for u, j in zip(rows, cols, strict=True):
        v, w = int(nbr[u, j]), np.float32(weight[u, j])
        for a, b in ((u, v), (v, u)):
            via, g = np.float32(cost[a]) + w, np.float32(cost[a])
            if (via, g, a) < (best[b], g_best[b], parent[b]):
                best[b], g_best[b], parent[b] = via, g, a
    parent[~np.isfinite(cost)] = n
    parent[source] = n
    return parent


def test_many_crowded_nodes_give_dijkstra_costs_and_smallest_parents():
    """More nodes with in-edges beyond the table than one chunk of the
    extra layers holds (30 of 40 hubs above the width 4, chunks of 16),
    up to 22 in-edges (5 extra layers): Dijkstra's costs and the
    smallest-index parents."""
    rng = np.random.default_rng(5)
    n, k = 400, 4
    nbr, weight = random_graph(rng, n=n, k=k, p_missing=0.1)
    hubs = np.arange(0, n, 10)  # 40 hubs
    assert len(hubs) > search._LAYER_ROWS
    lister = np.setdiff1d(np.arange(n), hubs)
    # The smaller of two draws: low hubs are listed most, high ones least.
    listed = hubs[
        np.minimum(
            rng.integers(0, 40, lister.size), np.arange(lister.size) % 40
        )
    ]
    nbr[lister, 0] = listed
    weight[lister, 0] = rng.uniform(0.1, 5.0, size=lister.size)
    ref = scipy_costs(nbr, weight, 3)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 3, 1)
    in_degree = np.bincount(nbr[lister, 0], minlength=n)[hubs]
    assert np.sum(in_degree > k) > search._LAYER_ROWS
    assert in_degree.max() > 4 * k
    got = np.asarray(res.cost, np.float64)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)
    assert np.array_equal(
        np.asarray(res.parent),
        smallest_index_parents(nbr, weight, np.asarray(res.cost), 3),
    )


def test_hub_with_many_in_edges_and_a_visiting_order():
    """In-edges beyond the pull table's width (relaxed in extra layers) and
    a heuristic visiting order still give Dijkstra's costs and parents."""
    rng = np.random.default_rng(11)
    nbr, weight = random_graph(rng, n=200, k=4, p_missing=0.2)
    nbr[1:, 0] = 7  # every node lists node 7: in-degree ~200 >> width 4
    weight[1:, 0] = rng.uniform(0.1, 5.0, size=199)
    h = rng.uniform(0.0, 0.05, size=200).astype(np.float32)  # admissible
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1, jnp.asarray(h))
    free = relax(
        jnp.asarray(nbr), jnp.asarray(weight), 0, 1, None, 1.0, None,
        priority=jnp.asarray(h),
    )  # fmt: skip
    ref = scipy_costs(nbr, weight, 0)
    got = np.asarray(free.cost, np.float64)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)
    # Admissible pruning keeps the target's cost.
    np.testing.assert_allclose(float(res.cost[1]), ref[1], rtol=1e-5)
    # Each parent attains its node's cost through a real edge.
    parent = np.asarray(free.parent)
    w_of = {}
    for u in range(200):
        for j in range(4):
            v = nbr[u, j]
            if v < 200:
                key = (min(u, v), max(u, v))
                w_of[key] = min(w_of.get(key, np.inf), float(weight[u, j]))
    for v in np.nonzero(fin)[0]:
        if v == 0:
            assert parent[v] == 200
            continue
        u = parent[v]
        edge = w_of[(min(u, v), max(u, v))]
        np.testing.assert_allclose(got[u] + edge, got[v], rtol=1e-5)


def _follow(parent, node, source):
    """The parent chain from node: (nodes, reached the source)."""
    n = parent.shape[0]
    chain = [node]
    while chain[-1] != source and parent[chain[-1]] < n and len(chain) <= n:
        chain.append(int(parent[chain[-1]]))
    return chain, chain[-1] == source


@pytest.mark.parametrize("twin_first", [False, True])
def test_sub_ulp_edges_never_make_a_parent_cycle(twin_first):
    """A positive weight below half an ulp of the cost (g + w == g in
    float32) joins two nodes of equal cost; neither may be the other's
    parent, whichever has the smaller index."""
    n = 6
    a, b = (3, 2) if twin_first else (2, 3)
    nbr = np.full((n, 2), n, np.int32)
    weight = np.full((n, 2), np.inf, np.float32)
    for u, v, w, slot in [
        (0, 4, 50.0, 0), (0, 5, 50.0, 1), (4, a, 50.0, 0), (5, b, 50.0, 0),
        (a, b, 1e-6, 1), (b, 1, 1.0, 1),
    ]:  # fmt: skip
        nbr[u, slot], weight[u, slot] = v, w
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    cost, parent = np.asarray(res.cost), np.asarray(res.parent)
    assert cost[a] == cost[b] == 100.0
    assert (parent[a], parent[b]) == (4, 5)
    path = extract_path(res.parent, 0, 1, 8)
    assert int(path.count) == 4 and not bool(path.overflow)
    assert np.asarray(path.nodes)[:4].tolist() == [0, 5, b, 1]


def test_sub_ulp_edges_in_a_crowded_graph_keep_chains_acyclic():
    """Costs of thousands of metres, 60 disjoint pairs of nodes joined by
    edges of 1e-5 (below half an ulp of those costs) and a crowded node
    (extra in-edge layers): the parents are the oracle's, costs never rise
    along a chain, and every chain ends at the source."""
    rng = np.random.default_rng(3)
    n, k = 300, 4
    nbr, weight = random_graph(rng, n=n, k=k, p_missing=0.1)
    weight = np.where(np.isfinite(weight), weight * 1000.0, np.inf)
    twins = rng.permutation(n)[:120].reshape(60, 2)
    nbr[twins[:, 0], 1] = twins[:, 1]
    weight[twins[:, 0], 1] = 1e-5
    listers = np.setdiff1d(np.arange(1, n, 3), [*twins.reshape(-1), 7])
    nbr[listers, 2] = 7  # node 7 has ~60 in-edges
    weight[listers, 2] = rng.uniform(100.0, 5000.0, listers.size)
    weight = weight.astype(np.float32)
    res = relax(jnp.asarray(nbr), jnp.asarray(weight), 0, 1)
    cost, parent = np.asarray(res.cost), np.asarray(res.parent)
    ref = scipy_costs(nbr, weight, 0)
    assert np.array_equal(np.isfinite(cost), np.isfinite(ref))
    # Some twins sit at equal float32 cost: the case that could cycle.
    fin = np.isfinite(cost[twins]).all(axis=1)
    assert (cost[twins[fin, 0]] == cost[twins[fin, 1]]).sum() > 5
    assert np.array_equal(parent, smallest_index_parents(nbr, weight, cost, 0))
    for v in np.nonzero(np.isfinite(cost))[0]:
        chain, reached = _follow(parent, int(v), 0)
        assert reached, (v, chain)
        assert (np.diff(cost[chain]) <= 0).all()


@pytest.mark.parametrize("e", [1, 33, 256, 257, 1008, 10000, 70000])
def test_prefix_sum_and_compaction_equal_numpy(e):
    """`_cumsum` (blocked triangular products, block about sqrt(e)) and
    `_compact` equal numpy's cumsum and nonzero at every size class."""
    rng = np.random.default_rng(e)
    x = rng.integers(0, 4, e).astype(np.int32)
    mask = rng.random(e) < 0.3
    size = max(1, e // 4)
    got = jax.jit(search._cumsum)(jnp.asarray(x))
    assert np.array_equal(np.asarray(got), np.cumsum(x))
    idx = jax.jit(search._compact, static_argnums=(1, 2))(
        jnp.asarray(mask), size, e
    )
    want = np.nonzero(mask)[0][:size]
    want = np.concatenate([want, np.full(size - len(want), e)])
    assert np.array_equal(np.asarray(idx), want)
