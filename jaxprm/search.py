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

A node's parent is updated whenever its cost improves, to the neighbour that
gave the improvement (the smallest index on ties); with positive weights the
parent pointers never form a cycle. Pruning by an inadmissible heuristic can
leave a node's cost above the sum along its parent chain (an upstream node
improved later and the update was pruned); the planner therefore measures
the extracted path itself.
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


def _relax_once(g, parent, nbr, weight, heuristic, eta, target):
    """One Jacobi sweep over every edge in both directions.

    Returns the new costs and parents; a node's parent changes only when its
    cost improves, to the smallest-index neighbour giving the new cost. With
    `heuristic` None nothing is pruned.
    """
    n = g.shape[0]
    if heuristic is None:
        bound = jnp.float32(jnp.inf)
        heuristic = jnp.zeros_like(g)
    else:
        bound = g[target]
    g_pad = jnp.concatenate([g, jnp.full((1,), jnp.inf, g.dtype)])
    # v -> u: gather the neighbour's cost.
    pull = g_pad[nbr] + weight  # [N, K]
    pull = jnp.where(pull + eta * heuristic[:, None] < bound, pull, jnp.inf)
    pull_best = jnp.min(pull, axis=1)
    pull_from = jnp.min(
        jnp.where(pull == pull_best[:, None], nbr, n), axis=1
    ).astype(jnp.int32)
    improved = pull_best < g
    best = jnp.where(improved, pull_best, g)
    parent = jnp.where(improved, pull_from, parent)
    # u -> v: push this node's cost to the neighbour.
    push = g[:, None] + weight
    h_pad = jnp.concatenate([heuristic, jnp.zeros((1,), heuristic.dtype)])
    push = jnp.where(push + eta * h_pad[nbr] < bound, push, jnp.inf)
    flat_nbr, flat_push = nbr.reshape(-1), push.reshape(-1)
    pushed = best.at[flat_nbr].min(flat_push, mode="drop")
    pushed_pad = jnp.concatenate([pushed, jnp.full((1,), jnp.inf, g.dtype)])
    winner = (flat_push == pushed_pad[flat_nbr]) & (flat_nbr < n)
    sources = jnp.repeat(jnp.arange(n, dtype=jnp.int32), nbr.shape[1])
    push_from = (
        jnp.full((n,), n, jnp.int32)
        .at[flat_nbr]
        .min(jnp.where(winner, sources, n), mode="drop")
    )
    by_push = pushed < best
    parent = jnp.where(by_push, jnp.minimum(push_from, n), parent)
    # On an exact tie between pull and push keep the smaller index.
    tie = (pushed == best) & improved & (push_from < parent)
    parent = jnp.where(tie, push_from, parent)
    return pushed, parent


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
    parent0 = jnp.full((n,), n, jnp.int32)
    eta = jnp.asarray(eta, jnp.float32)

    def cond(state):
        _, _, changed, sweeps = state
        return changed & (sweeps < max_sweeps)

    def body(state):
        g, parent, _, sweeps = state
        g_new, parent = _relax_once(
            g, parent, nbr, weight, heuristic, eta, target
        )
        return g_new, parent, jnp.any(g_new < g), sweeps + 1

    g, parent, changed, sweeps = jax.lax.while_loop(
        cond, body, (g0, parent0, jnp.array(True), jnp.int32(0))
    )
    return SearchResult(
        cost=g, parent=parent, sweeps=sweeps, converged=~changed
    )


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
