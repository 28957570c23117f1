"""Graph search as a fixed-size Bellman relaxation (paper II.C(2)).

The roadmap is an [N, K] neighbour table (sentinel N for an absent edge)
with weights (inf where absent); every entry is an undirected edge. Each
sweep relaxes every edge in both directions at once: a gather for v -> u and
a scatter-min for u -> v. A*-style pruning drops a relaxation whose value
plus eta times the heuristic cannot beat the goal's current cost, so with an
admissible heuristic and eta = 1 the goal's cost is optimal, and with
eta > 1 it is at most eta times optimal (weighted A*). The canonical loop::

    g = inf; g[S] = 0
    while something changed and sweeps < max_sweeps:
        g = min(g, relax_all_edges(g))

Parents are recovered after convergence: the parent of v is a neighbour u
with g[u] < g[v] and g[u] + w(u, v) == g[v] in float32 (the same sum the
sweep computed), the smallest such index, so parent chains never cycle.
The search is discrete; no gradient flows through it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class SearchResult(NamedTuple):
    """Output of `relax`."""

    cost: jax.Array  # [N] float32, g values (inf where unreached)
    parent: jax.Array  # [N] int32, parent node, N where none
    sweeps: jax.Array  # [] int32, relaxation sweeps run
    converged: jax.Array  # [] bool, the last sweep changed nothing


class Path(NamedTuple):
    """A node path in a fixed-capacity padded array."""

    nodes: jax.Array  # [P] int32 node indices from source; padding repeats
    count: jax.Array  # [] int32, number of valid entries
    overflow: jax.Array  # [] bool, the path did not fit the capacity


def _relax_once(g, nbr, weight, heuristic, eta, target):
    """One Jacobi sweep over every edge in both directions.

    With `heuristic` None nothing is pruned.
    """
    if heuristic is None:
        bound = jnp.float32(jnp.inf)
        heuristic = jnp.zeros_like(g)
    else:
        bound = g[target]
    g_pad = jnp.concatenate([g, jnp.full((1,), jnp.inf, g.dtype)])
    # v -> u: gather the neighbour's cost.
    pull = g_pad[nbr] + weight  # [N, K]
    pull = jnp.where(pull + eta * heuristic[:, None] < bound, pull, jnp.inf)
    best = jnp.minimum(g, jnp.min(pull, axis=1))
    # u -> v: push this node's cost to the neighbour.
    push = g[:, None] + weight
    h_pad = jnp.concatenate([heuristic, jnp.zeros((1,), heuristic.dtype)])
    push = jnp.where(push + eta * h_pad[nbr] < bound, push, jnp.inf)
    return best.at[nbr.reshape(-1)].min(push.reshape(-1), mode="drop")


def relax(
    nbr: jax.Array,
    weight: jax.Array,
    source: int,
    target: int,
    heuristic: jax.Array | None = None,
    eta=1.0,
    max_sweeps: int | None = None,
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

    Returns:
      `SearchResult`. Without pruning, `cost` equals Dijkstra's distances.
    """
    n = nbr.shape[0]
    if max_sweeps is None:
        max_sweeps = max(n - 1, 1)
    weight = jnp.where(nbr < n, weight, jnp.inf)
    g0 = jnp.full((n,), jnp.inf, jnp.float32).at[source].set(0.0)
    eta = jnp.asarray(eta, jnp.float32)

    def cond(state):
        _, changed, sweeps = state
        return changed & (sweeps < max_sweeps)

    def body(state):
        g, _, sweeps = state
        g_new = _relax_once(g, nbr, weight, heuristic, eta, target)
        return g_new, jnp.any(g_new < g), sweeps + 1

    g, changed, sweeps = jax.lax.while_loop(
        cond, body, (g0, jnp.array(True), jnp.int32(0))
    )
    parent = parents(g, nbr, weight)
    return SearchResult(
        cost=g, parent=parent, sweeps=sweeps, converged=~changed
    )


def parents(g: jax.Array, nbr: jax.Array, weight: jax.Array) -> jax.Array:
    """Smallest-index neighbour u with g[u] < g[v] and g[u] + w == g[v].

    Args:
      g: [N] converged costs.
      nbr: [N, K] neighbour table (sentinel N).
      weight: [N, K] weights (inf where absent).

    Returns:
      [N] int32 parents, N where a node has none (the source, unreached).
    """
    n = nbr.shape[0]
    g_pad = jnp.concatenate([g, jnp.full((1,), jnp.inf, g.dtype)])
    g_nbr = g_pad[nbr]
    finite = jnp.isfinite(g)
    pull_ok = (g_nbr + weight == g[:, None]) & (g_nbr < g[:, None])
    pull_ok &= finite[:, None]
    from_pull = jnp.min(jnp.where(pull_ok, nbr, n), axis=1)
    push_ok = (g[:, None] + weight == g_nbr) & (g[:, None] < g_nbr)
    push_ok &= finite[:, None] & (nbr < n)
    sources = jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32)[:, None], nbr.shape)
    from_push = (
        jnp.full((n,), n, jnp.int32)
        .at[nbr.reshape(-1)]
        .min(jnp.where(push_ok, sources, n).reshape(-1), mode="drop")
    )
    return jnp.minimum(from_pull, from_push).astype(jnp.int32)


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
    """
    n = parent.shape[0]
    parent_pad = jnp.concatenate([parent, jnp.array([n], jnp.int32)])

    def step(node, _):
        return parent_pad[node], node

    last, backward = jax.lax.scan(step, jnp.int32(target), None, length=capacity)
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
