"""Neighbour search, dynamic k and Eq. 1 scoring against numpy."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprm import roadmap
from jaxprm.maps import GridMap

_DENSE = jax.jit(roadmap.dense_candidates, static_argnums=2)


def brute_knn(xy, valid, c):
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    usable = valid[:, None] & valid[None, :] & ~np.eye(len(xy), dtype=bool)
    d = np.where(usable, d, np.inf)
    return np.sort(d, axis=1)[:, :c], np.argsort(d, axis=1)[:, :c]


@pytest.mark.parametrize(
    ("shape", "k"), [((3, 40, 72), 21), ((7, 20), 20), ((2, 300), 12)]
)
def test_smallest_k_equals_a_stable_argsort(shape, k):
    # Rounded values give ties and inf entries sort last: both must come out
    # in index order, as a stable sort gives them. Width 300 takes TopK.
    rng = np.random.default_rng(shape[-1])
    x = np.round(rng.uniform(0, 30, size=shape)).astype(np.float32)
    x[rng.random(shape) < 0.4] = np.inf
    values, indices = jax.jit(roadmap.smallest_k, static_argnums=1)(
        jnp.asarray(x), k
    )
    order = np.argsort(x, axis=-1, kind="stable")[..., :k]
    assert np.array_equal(np.asarray(indices), order)
    assert np.array_equal(
        np.asarray(values), np.take_along_axis(x, order, axis=-1)
    )
    batched = jax.vmap(lambda row: roadmap.smallest_k(row, k))(jnp.asarray(x))
    assert np.array_equal(np.asarray(batched[1]), order)


def test_smallest_k_rejects_k_out_of_range():
    with pytest.raises(ValueError, match="k=5"):
        roadmap.smallest_k(jnp.zeros((2, 4)), 5)


@pytest.mark.parametrize(
    ("shape", "k"), [((3, 40, 72), 20), ((400, 288), 20), ((60, 12), 11)]
)
def test_smallest_k_packed_is_exact_where_distinct(shape, k):
    # Squared distances with inf entries. In a third of the rows the k-th
    # and (k+1)-th smallest are made to differ in the last bit only, in
    # another third the two smallest (where finite): the packed keys cannot
    # order those, so those rows must not be `distinct`; every distinct row
    # is the stable argsort's.
    rng = np.random.default_rng(shape[-1])
    x = (rng.uniform(0, 100, size=shape) ** 2).astype(np.float32)
    x[rng.random(shape) < 0.1] = np.inf
    rows = x.reshape(-1, shape[-1])
    order = np.argsort(rows, axis=-1, kind="stable")
    third = len(rows) // 3
    tied = np.zeros(len(rows), bool)
    for r, (a, b) in [
        (np.arange(third), (k - 1, k)),
        (third + np.arange(third), (0, 1)),
    ]:
        r = r[np.isfinite(rows[r, order[r, b]])]
        # One ulp away, in the last bit: the same truncated bits.
        rows[r, order[r, b]] = (rows[r, order[r, a]].view(np.int32) ^ 1).view(
            np.float32
        )
        tied[r] = True
    values, indices, distinct = jax.jit(
        roadmap.smallest_k_packed, static_argnums=1
    )(jnp.asarray(x), k)
    values, indices, distinct = (
        np.asarray(a).reshape(len(rows), -1)
        for a in (values, indices, distinct)
    )
    distinct = distinct[:, 0]
    assert tied.mean() > 0.3
    assert not distinct[tied].any()
    assert distinct[2 * third :].mean() > 0.9
    want = np.argsort(rows, axis=-1, kind="stable")[:, :k]
    assert np.array_equal(indices[distinct], want[distinct])
    assert np.array_equal(
        values[distinct], np.take_along_axis(rows, want, axis=-1)[distinct]
    )
    # Every row, distinct or not: the entries named, at their own values.
    assert np.array_equal(values, np.take_along_axis(rows, indices, axis=-1))


@pytest.mark.parametrize("seed", range(3))
def test_dense_candidates_equal_argsort(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, size=(300, 2)).astype(np.float32)
    valid = rng.random(300) > 0.1
    idx, dist, exact = _DENSE(jnp.asarray(xy), jnp.asarray(valid), 12)
    assert np.all(np.asarray(exact))
    ref_d, ref_i = brute_knn(xy.astype(np.float64), valid, 12)
    v = valid
    np.testing.assert_allclose(np.asarray(dist)[v], ref_d[v], rtol=1e-5)
    assert np.array_equal(np.asarray(idx)[v], ref_i[v])
    assert np.all(np.asarray(idx)[~v] == 300)


def _uneven_sample(rng, n, width):
    """A dense band (corridor sampling at its extreme) plus a sparse rest."""
    m = int(0.7 * n)
    t = rng.uniform(0, 1, m)
    band = np.stack([50 + 800 * t, 500 - 450 * t], 1)
    band += rng.normal(0, width, (m, 2))
    rest = rng.uniform(0, 1, (n - m, 2)) * [900, 550]
    return np.concatenate([band, rest]).astype(np.float32)


def test_blocked_search_settles_outliers_in_its_second_pass():
    # Sparse nodes beside a dense band: the first pass's blocks stop at M
    # nodes before reaching their C-th neighbour, the second pass (4 M
    # slots) settles them, so at most ties reach the full search, and the
    # rows equal the brute force's.
    rng = np.random.default_rng(7)
    n, c = 5000, 20
    xy = _uneven_sample(rng, n, 20.0)
    valid = rng.random(n) > 0.1
    full = jax.jit(
        roadmap.dense_candidates,
        static_argnums=2,
        static_argnames="full_search_rows",
    )
    idx, dist, exact = full(jnp.asarray(xy), jnp.asarray(valid), c)
    ref_d, ref_i = brute_knn(xy.astype(np.float64), valid, c)
    assert np.all(np.asarray(exact))
    assert np.array_equal(np.asarray(idx)[valid], ref_i[valid])
    np.testing.assert_allclose(np.asarray(dist)[valid], ref_d[valid], rtol=1e-5)
    # The same rows with the full search allowed a single chunk: the first
    # pass leaves hundreds unsettled here, so this holds only if the second
    # pass settles them.
    _, _, one_chunk = full(
        jnp.asarray(xy), jnp.asarray(valid), c, full_search_rows=1
    )
    assert np.all(np.asarray(one_chunk))


def test_bounded_full_search_flags_what_it_leaves():
    # A tight cluster of 3500 nodes: both passes' blocks hold too many to
    # settle them, so they need the full search. Bounded to one chunk, the
    # rest keep true neighbours from their blocks and say they are not
    # exact; the exact rows are the brute force's.
    rng = np.random.default_rng(8)
    n, c = 5000, 20
    xy = np.concatenate(
        [
            rng.normal([400, 300], 5.0, (3500, 2)),
            rng.uniform(0, 1, (n - 3500, 2)) * [900, 550],
        ]
    ).astype(np.float32)
    valid = np.ones(n, bool)
    f = jax.jit(
        roadmap.dense_candidates,
        static_argnums=2,
        static_argnames="full_search_rows",
    )
    idx, dist, exact = f(
        jnp.asarray(xy), jnp.asarray(valid), c, full_search_rows=32
    )
    idx, dist, exact = map(np.asarray, (idx, dist, exact))
    ref_d, ref_i = brute_knn(xy.astype(np.float64), valid, c)
    assert 32 < np.sum(~exact) < n
    assert np.array_equal(idx[exact], ref_i[exact])
    # The rest: other nodes at their true distances, ascending; sentinels
    # only where a block held fewer than C others (a few rows).
    rest = ~exact
    rows = np.nonzero(rest)[0]
    got = idx[rest]
    present = got < n
    assert present.mean() > 0.9
    assert np.all(got != rows[:, None])
    gap = xy[np.minimum(got, n - 1)] - xy[rows][:, None]
    true = np.linalg.norm(gap, axis=-1)
    np.testing.assert_allclose(dist[rest][present], true[present], rtol=1e-5)
    assert np.all(np.isinf(dist[rest][~present]))
    # Ascending up to the low bits the packed selection gives up (9 of the
    # squared distance's 24 at the second pass's 288 slots).
    d = dist[rest]
    assert np.all(d[:, 1:] >= d[:, :-1] * (1 - 2.0**-14))
    assert not np.array_equal(idx[rest], ref_i[rest])
    # Unbounded, every row is exact.
    idx_all, _, exact_all = f(jnp.asarray(xy), jnp.asarray(valid), c)
    assert np.all(np.asarray(exact_all))
    assert np.array_equal(np.asarray(idx_all), ref_i)


@pytest.mark.parametrize("seed", range(3))
def test_grid_candidates_equal_dense_where_exact(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    # Dense cluster plus sparse background, as corridor sampling gives.
    dense = rng.normal([50, 50], 5, size=(n // 2, 2))
    sparse = rng.uniform(0, 300, size=(n - n // 2, 2))
    xy = np.concatenate([dense, sparse]).astype(np.float32)
    valid = rng.random(n) > 0.05
    c = 10
    f = jax.jit(
        roadmap.grid_candidates,
        static_argnames=("n_candidates", "levels", "table", "capacity"),
    )
    idx, dist, exact = f(
        jnp.asarray(xy),
        jnp.asarray(valid),
        n_candidates=c,
        cell_size=1.0,
        levels=6,
        table=40,
        capacity=24,
    )
    d_idx, d_dist, _ = _DENSE(jnp.asarray(xy), jnp.asarray(valid), c)
    exact = np.asarray(exact)
    assert exact[valid].mean() > 0.8
    np.testing.assert_allclose(
        np.asarray(dist)[exact & valid], np.asarray(d_dist)[exact & valid]
    )
    # Any inexact node is reported: with one level and a tiny capacity
    # nearly all are, and never silently.
    _, dist1, exact1 = f(
        jnp.asarray(xy),
        jnp.asarray(valid),
        n_candidates=c,
        cell_size=2.0,
        levels=1,
        table=40,
        capacity=2,
    )
    wrong = ~np.isclose(np.asarray(dist1), np.asarray(d_dist)).all(1)
    assert not np.any(wrong & np.asarray(exact1) & valid)
    assert np.asarray(exact1)[valid].mean() < 0.5


def test_dynamic_k_matches_numpy():
    rng = np.random.default_rng(0)
    h = rng.uniform(0, 120, size=200).astype(np.float32)
    h_max = np.float32(100.0)
    for k in (3, 5, 10, 20):
        paper = np.maximum(np.floor(k * (1 - h / h_max)), 3)
        paper = np.minimum(paper, k).astype(np.int32)
        got = roadmap.dynamic_k(jnp.asarray(h), h_max, k, "paper")
        assert np.array_equal(np.asarray(got), paper)
        half = np.maximum(np.floor(k * (1 - h / h_max)), max(3, -(-k // 2)))
        half = np.minimum(half, k).astype(np.int32)
        got = roadmap.dynamic_k(jnp.asarray(h), h_max, k, "half")
        assert np.array_equal(np.asarray(got), half)
        fixed = roadmap.dynamic_k(jnp.asarray(h), h_max, k, "fixed")
        assert np.all(np.asarray(fixed) == k)


def test_eq1_scoring_matches_numpy():
    rng = np.random.default_rng(1)
    n, c, k_max = 50, 12, 6
    xy = rng.uniform(0, 10, size=(n, 2)).astype(np.float32)
    goal = np.array([9.0, 9.0], np.float32)
    valid = np.ones(n, bool)
    cand, dist, _ = roadmap.dense_candidates(
        jnp.asarray(xy), jnp.asarray(valid), c
    )
    h = np.abs(xy - goal).sum(1)  # Manhattan
    k_node = rng.integers(1, k_max + 1, size=n).astype(np.int32)
    nbr, _ = roadmap.select_neighbors(
        cand, dist, jnp.asarray(h), jnp.asarray(k_node), k_max, 0.5
    )
    nbr = np.asarray(nbr)
    cand, dist = np.asarray(cand), np.asarray(dist)
    for u in range(n):
        score = dist[u] + 0.5 * np.abs(h[cand[u]] - h[u])
        want = cand[u][np.argsort(score, kind="stable")[: k_node[u]]]
        got = nbr[u][nbr[u] < n]
        assert sorted(got.tolist()) == sorted(want.tolist())
        assert len(got) == k_node[u]


def test_count_undirected():
    n = 4
    nbr = np.array([[1, 2], [0, 4], [4, 4], [2, 4]], np.int32)
    weight = np.where(nbr < n, 1.0, np.inf).astype(np.float32)
    # Edges: 0-1 (twice), 0-2, 3-2.
    assert (
        int(roadmap.count_undirected(jnp.asarray(nbr), jnp.asarray(weight)))
        == 3
    )


def _pair_problem(seed):
    """A random map and the candidate table of random nodes on it."""
    rng = np.random.default_rng(seed)
    occ = rng.random((40, 60)) < 0.08
    grid_map = GridMap.from_occupancy(occ, 0.5)
    xy = rng.uniform([0, 0], [30, 20], size=(200, 2)).astype(np.float32)
    valid = jnp.asarray(rng.random(200) > 0.05)
    cand, _, _ = _DENSE(jnp.asarray(xy), valid, 12)
    return occ, grid_map, jnp.asarray(xy), cand


_CERTIFY = jax.jit(
    roadmap.certify_table,
    static_argnames=(
        "trace_steps", "dense_samples", "buffer_size", "window",
        "pair_capacity",
    ),
)  # fmt: skip
_KW = dict(trace_steps=8, dense_samples=32, buffer_size=2400, window=1)


def test_mirror_slots_match_brute_force():
    _, _, _, cand = _pair_problem(0)
    nbr = np.asarray(cand)
    mutual, back = (np.asarray(x) for x in roadmap.mirror_slots(cand))
    # The bitmap of the pairs a random half of the slots list.
    keep = np.random.default_rng(5).random(nbr.shape) < 0.5
    bits = roadmap._pair_bits(cand, jnp.asarray(keep))
    kept_back = np.asarray(roadmap._listed_back(bits, cand))
    n = nbr.shape[0]
    for i in range(n):
        for s, j in enumerate(nbr[i]):
            lists = j < n and i in nbr[j]
            assert mutual[i, s] == lists
            if lists:
                assert nbr[j, back[i, s]] == i
            kept = j < n and i in nbr[j][keep[j]]
            assert kept_back[i, s] == kept
    assert 0 < kept_back.sum() < mutual.sum()


def test_pair_bits_count_a_node_listed_twice_once():
    # Adding the bit of a node listed twice would set the next node's bit.
    nbr = jnp.asarray([[1, 1, 3], [0, 2, 4], [4, 4, 4], [0, 0, 4]], jnp.int32)
    keep = jnp.asarray([[True, True, False]] + [[True] * 3] * 3)
    bits = np.asarray(roadmap._pair_bits(nbr, keep))[:, 0]
    assert bits.tolist() == [0b0010, 0b0101, 0, 0b0001]


@pytest.mark.parametrize("by_bits", [True, False])
def test_count_undirected_against_a_set_of_pairs(by_bits, monkeypatch):
    if not by_bits:
        monkeypatch.setattr(roadmap, "_PAIR_BITMAP_MAX_NODES", 0)
    _, _, _, cand = _pair_problem(2)
    nbr = np.asarray(cand)
    n = nbr.shape[0]
    rng = np.random.default_rng(6)
    weight = np.where(rng.random(nbr.shape) < 0.7, 1.0, np.inf)
    weight = np.where(nbr < n, weight, np.inf).astype(np.float32)
    pairs = {
        (min(i, j), max(i, j))
        for i in range(n)
        for s, j in enumerate(nbr[i])
        if np.isfinite(weight[i, s])
    }
    count = jax.jit(roadmap.count_undirected)(cand, jnp.asarray(weight))
    assert int(count) == len(pairs)


@pytest.mark.parametrize(
    ("seed", "by_bits"), [(0, True), (1, True), (2, False)]
)
def test_paired_certificate_is_each_slots_own(seed, by_bits, monkeypatch):
    """Certified once per pair, every slot gets the verdict of its own
    check from the lower-index end: the unpaired check's verdict for that
    slot, or for its mirror slot. Pairs found through the bitmap of the
    listed pairs or by reading each neighbour's row."""
    if not by_bits:
        monkeypatch.setattr(roadmap, "_PAIR_BITMAP_MAX_NODES", 0)
    _, grid_map, xy, cand = _pair_problem(seed)
    free0, length0, _ = _CERTIFY(grid_map, xy, cand, 0.3, **_KW)
    paired = jax.jit(
        functools.partial(roadmap.certify_table, pair_capacity=2400, **_KW)
    )
    free1, length1, check = paired(grid_map, xy, cand, 0.3)
    assert not bool(check.overflow)
    nbr = np.asarray(cand)
    free0, free1 = np.asarray(free0), np.asarray(free1)
    mutual, back = (np.asarray(x) for x in roadmap.mirror_slots(cand))
    rows = np.arange(nbr.shape[0])[:, None]
    twin = mutual & (nbr < rows)
    assert twin.sum() > 500  # most pairs are listed from both ends
    assert np.array_equal(free1[~twin], free0[~twin])
    j, c = np.nonzero(twin)
    assert np.array_equal(free1[j, c], free0[nbr[j, c], back[j, c]])
    assert np.array_equal(np.asarray(length1), np.asarray(length0))


def test_paired_certificate_overflow_is_flagged_and_rejects():
    occ, grid_map, xy, cand = _pair_problem(1)
    capacity = 300
    free, _, check = _CERTIFY(
        grid_map, xy, cand, 0.3, pair_capacity=capacity, **_KW
    )
    assert bool(check.overflow)
    free = np.asarray(free)
    nbr = np.asarray(cand)
    # Only pairs among the first `capacity` distinct ones can be free.
    mutual, _ = (np.asarray(x) for x in roadmap.mirror_slots(cand))
    own = (nbr < nbr.shape[0]) & ~(mutual & (nbr < np.arange(200)[:, None]))
    checked = np.cumsum(own.reshape(-1)).reshape(own.shape) <= capacity
    assert free[own & ~checked].sum() == 0
    assert free.sum() > 0


def test_lengths_and_squared_distances_have_numpys_bits():
    # XLA on CPU contracts a * a + b * b into a fused multiply-add in some
    # fusions; the rounded products must keep plain float32 arithmetic in a
    # large vmapped, fused computation as well.
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 200, (16, 500, 10, 2)).astype(np.float32)
    b = rng.uniform(0, 200, (16, 500, 10, 2)).astype(np.float32)
    d = b - a
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    length = jax.jit(jax.vmap(lambda p, q: roadmap.segment_length(p, q) + 1))
    assert np.array_equal(np.asarray(length(a, b)), np.sqrt(d2) + np.float32(1))
    square = jax.jit(jax.vmap(lambda v: roadmap._squared_norm(v) * 2))
    assert np.array_equal(np.asarray(square(d)), d2 * np.float32(2))
