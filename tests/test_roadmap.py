"""Neighbour search, dynamic k and Eq. 1 scoring against numpy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprm import roadmap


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


@pytest.mark.parametrize("seed", range(3))
def test_dense_candidates_equal_argsort(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, size=(300, 2)).astype(np.float32)
    valid = rng.random(300) > 0.1
    idx, dist = roadmap.dense_candidates(
        jnp.asarray(xy), jnp.asarray(valid), 12
    )
    ref_d, ref_i = brute_knn(xy.astype(np.float64), valid, 12)
    v = valid
    np.testing.assert_allclose(np.asarray(dist)[v], ref_d[v], rtol=1e-5)
    assert np.array_equal(np.asarray(idx)[v], ref_i[v])
    assert np.all(np.asarray(idx)[~v] == 300)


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
    d_idx, d_dist = roadmap.dense_candidates(
        jnp.asarray(xy), jnp.asarray(valid), c
    )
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
    cand, dist = roadmap.dense_candidates(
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
