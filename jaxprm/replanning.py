"""Replanning on a changed map by repairing a kept roadmap.

A plan made with `PlannerConfig(keep_roadmap=True)` hands back its roadmap
(`PlanResult.roadmap`: nodes, edge table, weights and the costs of its
search). When the map changes (a pallet is dropped, a door opens, the robot
has moved on), `replan` reuses it instead of planning from scratch:

1. every node and every edge is re-certified against the new map in one
   vectorised pass (`roadmap.certify_edges`, the planner's certificate), and
   the weights are recomputed from the new distance field; edges that fail
   are removed, so a blocked edge is never used. Given `previous_map`, the
   map the roadmap was certified on (checked by `maps.map_fingerprint`),
   only the edges whose certificate or weight reads a cell where the
   distance field changed are re-certified and re-weighed (at most
   `recheck_capacity` slots per roadmap; more, in any roadmap of the batch
   (of its chunk of `PlannerConfig.batch_chunk` problems), and every edge
   is). The other edges read only unchanged cells, so their
   old verdicts and weights are the ones a full pass would compute: the
   result is the same, bit for bit (unless an exact-stage buffer overflows,
   which is flagged either way);
2. repair: `repair_nodes` fresh samples are drawn around the blocked edges
   (where the old roadmap lost connectivity) and, given `previous_map`, in
   cells that were occupied and are now free; they take the slots of nodes
   that are invalid or isolated, so the roadmap keeps its size N and one
   compile serves every later replan. Their candidate edges (the C nearest
   nodes) are certified and the k_u best by Eq. 1 kept, as in planning. A
   moved start or goal (nodes 0 and 1) gets its edges rebuilt the same way;
3. search: the Bellman relaxation runs from the goal towards the start (the
   start is where the robot is, the goal usually stays; from the start
   instead when the roadmap's last search ran from there and the start has
   not moved), warm-started from the previous costs where that is sound
   (see `_warm_start`);
4. the path is extracted, shortcut, smoothed and certified exactly as in
   `planner.plan`, and the repaired roadmap (with its new costs) is returned
   for the next replan.

Canonical loop of a robot on a changing map::

    config = ReplanConfig(PlannerConfig(n_nodes=1000, keep_roadmap=True))
    result = plan(map0, start, goal, key, config.planner)
    rm = result.roadmap
    for new_map in maps:
        key, sub = jax.random.split(key)
        out = replan(rm, new_map, position, goal, sub, config)
        rm = out.roadmap
        position = ...  # advance along out.waypoints()

Everything is fixed-shape and vmapped over the batch (`replan_batch`);
changing a `ReplanConfig` field recompiles, the keyword parameters are
traced.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import roadmap, search, sharding, xla_options
from .collision import certify_segments, field_if_supported, points_free
from .maps import GridMap, check_single_map, map_fingerprint
from .planner import (
    PlannerConfig,
    PlanResult,
    _buffer_size,
    _check_endpoint,
    _finish_plan,
    _host_path,
    _prepare_maps,
    _xy,
    prepare_batch,
    single_key,
)
from .roadmap import Roadmap

# Side, in cells, of the blocks in which freed cells are looked for.
_FREED_BLOCK = 8
# Tries per repair sample to land in a freed cell of its block.
_FREED_TRIES = 4
# Side, in cells, of the blocks in which distance-field changes are counted.
_CHANGE_BLOCK = 4
# The vmap axis of a chunk of replans (a chunk-wide choice of re-check).
_BATCH_AXIS = "replan_batch"
# Near edge slots re-certified per round of the local re-check.
_RECHECK_ROUND = 128
# Smallest batch that re-checks locally by default (`ReplanConfig`): the
# map comparison and fingerprints are paid once per call, the savings per
# problem (`experiments/ab_compare.py --replan`, 2-core CPU, ms a replan
# without -> with: 8.8 -> 9.8 at batch 1, 5.6 -> 5.5 at batch 4).
LOCAL_RECHECK_BATCH = 4


@dataclasses.dataclass(frozen=True)
class ReplanConfig:
    """Static configuration of `replan`; changing a field recompiles.

    Attributes:
      planner: the `PlannerConfig` the roadmaps were built with (n_nodes
        and k_max must match them; its method, heuristic, k_rule, path and
        smoothing settings are used again; "lazy-prm" replans like "prm",
        since every edge is certified anyway).
      repair_nodes: R, fresh samples per replan (>= 0), placed in the slots
        of invalid or isolated nodes (fewer where fewer slots are free).
      warm_start: reuse the previous search costs where that is sound.
      recheck_capacity: edge slots per roadmap re-certified when a
        `previous_map` is given and only part of the field changed; 0
        re-certifies every edge always. None: N * K // 8 for batches of
        `LOCAL_RECHECK_BATCH` or more, 0 below, where comparing the maps
        costs more than the re-check saves.
      compiler_options: XLA options the replan compiles with, as in
        `PlannerConfig.compiler_options`, whose own options serve
        `plan_batch` only: with `FAST_COMPILE` replans ran 2.1x slower and
        compiled no faster (README "Performance").
    """

    planner: PlannerConfig = PlannerConfig(keep_roadmap=True)
    repair_nodes: int = 32
    warm_start: bool = True
    recheck_capacity: int | None = None
    compiler_options: xla_options.OptionPairs = ()

    def __post_init__(self):
        if not isinstance(self.planner, PlannerConfig):
            raise ValueError("planner must be a PlannerConfig")
        pairs = xla_options.as_option_pairs(self.compiler_options)
        object.__setattr__(self, "compiler_options", pairs)
        r = self.repair_nodes
        if not isinstance(r, int | np.integer) or isinstance(r, bool):
            raise ValueError(f"repair_nodes={r!r} must be an int")
        if not 0 <= r <= self.planner.n_nodes - 2:
            raise ValueError(
                f"repair_nodes={r} must be in [0, n_nodes - 2 = "
                f"{self.planner.n_nodes - 2}]"
            )
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"warm_start={self.warm_start!r} must be a bool")
        c = self.recheck_capacity
        slots = self.planner.n_nodes * self.planner.k_max
        if c is not None and (
            not isinstance(c, int | np.integer)
            or isinstance(c, bool)
            or not 0 <= c <= slots
        ):
            raise ValueError(
                f"recheck_capacity={c!r} must be None or an int in [0, "
                f"n_nodes * k_max = {slots}]"
            )

    def recheck_slots(self, batch: int) -> int:
        """The static re-check capacity for a batch of this size."""
        if self.recheck_capacity is not None:
            return int(self.recheck_capacity)
        if batch < LOCAL_RECHECK_BATCH:
            return 0
        return self.planner.n_nodes * self.planner.k_max // 8


class ReplanResult(NamedTuple):
    """What a replan returns; every field gains a leading axis in a batch."""

    plan: PlanResult  # the new plan; plan.roadmap is the repaired roadmap
    blocked_edges: jax.Array  # int32 old edge slots that failed re-checking
    repaired_nodes: jax.Array  # int32 repair samples placed (valid or not)
    warm_started: jax.Array  # bool, the search started from old costs
    sweeps: jax.Array  # int32 relaxation sweeps
    rechecked_edges: jax.Array  # int32 old edge slots re-certified
    local_recheck: jax.Array  # bool, only edges near changes re-certified

    @property
    def roadmap(self) -> Roadmap:
        """The repaired roadmap, to pass to the next `replan`."""
        return self.plan.roadmap

    @property
    def success(self) -> jax.Array:
        return self.plan.success

    def waypoints(self, i: int | None = None) -> np.ndarray:
        """The final path of problem i as an (n, 2) numpy array, metres."""
        p = self.plan
        return _host_path(p.path, p.path_count, p.success, i)

    def __len__(self) -> int:  # NamedTuple length would count fields
        return int(np.asarray(self.plan.success).size)


class _Params(NamedTuple):
    k: jax.Array
    radius: jax.Array
    eta: jax.Array
    mu: jax.Array
    score_weight: jax.Array
    weights: object


def _change_table(previous_map, grid_map):
    """Summed-area table of the blocks where the distance field changed.

    Returns:
      [HB + 1, WB + 1] float32: entry (i, j) counts the changed blocks of
      _CHANGE_BLOCK^2 cells above row block i and left of column block j
      (exact: at most HB * WB < 2^24).
    """
    side = _CHANGE_BLOCK
    h, w = grid_map.shape
    hb, wb = -(-h // side), -(-w // side)
    changed = previous_map.sdf != grid_map.sdf
    changed = jnp.pad(changed, ((0, hb * side - h), (0, wb * side - w)))
    # Columns, then rows: XLA reduces one axis at a time faster on CPU.
    blocks = changed.reshape(hb * side, wb, side).any(axis=2)
    blocks = blocks.reshape(hb, side, wb).any(axis=1)
    rows = np.tril(np.ones((hb + 1, hb), np.float32), -1)
    cols = np.triu(np.ones((wb, wb + 1), np.float32), 1)
    hp = jax.lax.Precision.HIGHEST
    return jnp.dot(
        jnp.dot(rows, blocks.astype(jnp.float32), precision=hp),
        cols,
        precision=hp,
    )


def _near_change(table, grid_map, xy, nbr, margin):
    """[N, K] True where an edge's bounding box, grown by `margin` cells,
    meets a block whose distance field changed.

    Every cell a segment's certificate or weight reads lies within
    `margin` cells of the segment, so an edge that is False here reads
    only unchanged cells.
    """
    n, k = nbr.shape
    h, w = grid_map.shape
    res = grid_map.resolution
    col = (xy[:, 0] - grid_map.origin[0]) / res
    row = h - (xy[:, 1] - grid_map.origin[1]) / res
    col_pad = jnp.concatenate([col, jnp.zeros((1,), col.dtype)])
    row_pad = jnp.concatenate([row, jnp.zeros((1,), row.dtype)])
    col_b, row_b = col_pad[nbr], row_pad[nbr]
    col_a = jnp.broadcast_to(col[:, None], (n, k))
    row_a = jnp.broadcast_to(row[:, None], (n, k))

    def block(x, size):
        cell = jnp.clip(jnp.floor(x), 0, size - 1).astype(jnp.int32)
        return cell // _CHANGE_BLOCK

    c0 = block(jnp.minimum(col_a, col_b) - margin, w)
    c1 = block(jnp.maximum(col_a, col_b) + margin, w) + 1
    r0 = block(jnp.minimum(row_a, row_b) - margin, h)
    r1 = block(jnp.maximum(row_a, row_b) + margin, h) + 1
    count = table[r1, c1] - table[r0, c1] - table[r1, c0] + table[r0, c0]
    return count > 0


def _recheck_edges(
    grid_map, xy, nbr, old_weight, keep, near, p, cfg, capacity, certify
):
    """Re-certifies and re-weighs only the kept slots where `near` holds.

    Those slots (at most `capacity`) are certified in rounds of
    `_RECHECK_ROUND`, as many as the roadmap of the batch with the most
    needs (one count for the whole batch, so the loop is not masked per
    problem): a small change costs one round, not the whole capacity.

    Returns:
      (weight [N, K] float32, inf where absent or blocked; overflow []).
    """
    n, k = nbr.shape
    e = n * k
    near_slots = (keep & near).reshape(-1)
    size = min(_RECHECK_ROUND, capacity)
    n_rounds = -(-capacity // size)
    slots = search._compact(near_slots, n_rounds * size, e)
    count = jnp.sum(near_slots, dtype=jnp.int32)
    rounds = jax.lax.pmax(
        jnp.minimum((count + size - 1) // size, n_rounds), _BATCH_AXIS
    )
    # The lengths of the whole table, as a full pass computes them: XLA may
    # round a gathered subset's arithmetic differently.
    table_length = roadmap.table_segments(xy, nbr)[2]

    def one_round(i, state):
        fresh, overflow = state
        part = jax.lax.dynamic_slice(slots, (i * size,), (size,))
        slot_c = jnp.minimum(part, e - 1)
        rows = slot_c // k
        cols = nbr.reshape(-1)[slot_c]
        length = table_length[slot_c]
        present = (part < e) & (length > 1e-3 * grid_map.resolution)
        check = certify_segments(
            grid_map,
            xy[rows],
            xy[jnp.minimum(cols, n - 1)],
            p.radius,
            buffer_size=size,
            active=present,
            **certify,
        )
        w = roadmap.slot_weights(grid_map, xy, rows, cols, length, p.mu)
        w = jnp.where(check.free, w, jnp.inf)
        fresh = jax.lax.dynamic_update_slice(fresh, w, (i * size,))
        return fresh, overflow | check.overflow

    fresh, overflow = jax.lax.fori_loop(
        0,
        rounds,
        one_round,
        (jnp.full((n_rounds * size,), jnp.inf), jnp.array(False)),
    )
    weight = jnp.where(keep & ~near, old_weight, jnp.inf).reshape(-1)
    weight = weight.at[slots].set(fresh, mode="drop")
    return weight.reshape(n, k), overflow


def _freed_blocks(previous_map, grid_map):
    """Cells and blocks where an obstacle of the previous map vanished.

    Returns:
      (cells [H, W] bool, blocks [HB * WB] bool, row-major blocks of
      _FREED_BLOCK^2 cells, True where any of their cells was freed).
    """
    side = _FREED_BLOCK
    h, w = grid_map.shape
    hb, wb = -(-h // side), -(-w // side)
    cells = previous_map.occupancy & ~grid_map.occupancy
    padded = jnp.pad(cells, ((0, hb * side - h), (0, wb * side - w)))
    blocks = padded.reshape(hb, side, wb, side).any(axis=(1, 3))
    return cells, blocks.reshape(-1)


def _nth_true(rank, n):
    """Index of the n-th (from 0) True of a mask, from its inclusive prefix
    count `rank` (ints; n < rank[-1])."""
    return jnp.searchsorted(rank, n, side="right").astype(jnp.int32)


def _repair_seeds(key, blocked, freed_blocks, count):
    """`count` seeds drawn uniformly, with replacement, from the blocked edge
    slots (row-major, [0, N * K)) and then the freed blocks (N * K + block).

    Integer arithmetic only, so the same bits vmapped or not. Ranks are
    prefix counts: over rows, then within the picked rows, rather than a
    compaction of every slot.

    Returns:
      (seed [R] int32, placed [R] bool): placed is False where there was no
      seed (nothing changed).
    """
    n, k = blocked.shape
    per_row = jnp.sum(blocked, axis=1, dtype=jnp.int32)
    row_rank = search._cumsum(per_row)
    n_blocked = row_rank[-1]
    if freed_blocks is None:
        n_freed = jnp.int32(0)
    else:
        freed_rank = search._cumsum(freed_blocks.astype(jnp.int32))
        n_freed = freed_rank[-1]
    n_seeds = n_blocked + n_freed
    pick = jax.random.randint(key, (count,), 0, jnp.maximum(n_seeds, 1))
    row = jnp.minimum(_nth_true(row_rank, pick), n - 1)
    within = pick - (row_rank[row] - per_row[row])
    # in_row[r, c]: blocked slots of the picked row up to column c.
    upto = np.arange(k)[:, None] >= np.arange(k)[None, :]  # [K, K]
    in_row = jnp.sum(blocked[row][:, None, :] & upto[None], axis=2)
    col = jnp.sum(in_row <= within[:, None], axis=1, dtype=jnp.int32)
    seed = row * k + jnp.minimum(col, k - 1)
    if freed_blocks is not None:
        block = _nth_true(freed_rank, pick - n_blocked)
        seed = jnp.where(pick < n_blocked, seed, n * k + block)
    placed = jnp.broadcast_to(n_seeds > 0, (count,))
    return seed, placed


def _repair_points(keys, grid_map, freed_cells, xy, old_nbr, seed):
    """Repair samples at the seeds of `_repair_seeds`.

    Around a blocked edge slot: a point along the edge, spread by its
    length. In a freed block: the first of a few uniform tries that lands
    in a freed cell.

    Args:
      keys: (along, jitter, block) PRNG keys.
      freed_cells: [H, W] bool from `_freed_blocks`, or None.
      seed: [R] int32.

    Returns:
      [R, 2] float32 points, metres.
    """
    k_along, k_jitter, k_block = keys
    n, k = old_nbr.shape
    count = seed.shape[0]
    e = n * k
    slot = jnp.minimum(seed, e - 1)
    a = xy[slot // k]
    b = xy[jnp.minimum(old_nbr.reshape(-1)[slot], n - 1)]
    t = jax.random.uniform(k_along, (count, 1))
    length = jnp.sqrt(jnp.sum((b - a) ** 2, axis=-1))
    spread = jnp.maximum(length, 4.0 * grid_map.resolution)
    jitter = jax.random.normal(k_jitter, (count, 2)) * spread[:, None]
    points = a + t * (b - a) + 0.5 * jitter
    if freed_cells is not None:
        side = _FREED_BLOCK
        h, w = grid_map.shape
        wb = -(-w // side)
        blk = jnp.maximum(seed - e, 0)
        row0 = (blk // wb) * side
        col0 = (blk % wb) * side
        u = jax.random.uniform(k_block, (count, _FREED_TRIES, 2)) * side
        col = col0[:, None] + u[..., 0]
        row = row0[:, None] + u[..., 1]
        ci = jnp.clip(jnp.floor(col).astype(jnp.int32), 0, w - 1)
        ri = jnp.clip(jnp.floor(row).astype(jnp.int32), 0, h - 1)
        first = jnp.argmax(freed_cells[ri, ci], axis=1)
        col = jnp.take_along_axis(col, first[:, None], 1)[:, 0]
        row = jnp.take_along_axis(row, first[:, None], 1)[:, 0]
        res = grid_map.resolution
        free_xy = jnp.stack(
            [
                grid_map.origin[0] + col * res,
                grid_map.origin[1] + (h - row) * res,
            ],
            axis=-1,
        )
        points = jnp.where((seed >= e)[:, None], free_xy, points)
    return points.astype(jnp.float32)


def _warm_start(nbr, weight, old_cost, old_parent, valid, source):
    """Old costs that are sound upper bounds in the new roadmap; inf else.

    A node keeps its old cost g(v) when every node u on its old parent
    chain (up to `source`) is still joined to its parent p by an edge of
    the new roadmap with g(p) + w_new(p, u) <= g(u). Then g(v) is at least
    the cost of that chain in the new roadmap, hence at least the new
    distance, which is all the relaxation needs (`search.relax`, g_init).
    Chains are checked by pointer doubling, in log2(N) steps.
    """
    n, k = nbr.shape
    idx = jnp.arange(n, dtype=jnp.int32)
    par = jnp.where(idx == source, source, old_parent).astype(jnp.int32)
    par_c = jnp.minimum(par, n - 1)
    # The new weight of the edge to the parent, listed in either row.
    own = jnp.min(jnp.where(nbr == par[:, None], weight, jnp.inf), axis=1)
    back = jnp.min(
        jnp.where(nbr[par_c] == idx[:, None], weight[par_c], jnp.inf), axis=1
    )
    w_par = jnp.minimum(own, back)
    cost_p = old_cost[par_c]
    ok = (
        valid
        & (par < n)
        & jnp.isfinite(old_cost)
        & jnp.isfinite(w_par)
        & (cost_p + w_par <= old_cost)
    )
    ok = ok | (idx == source)
    good = jnp.concatenate([ok, jnp.zeros((1,), bool)])
    anc = jnp.concatenate([jnp.minimum(par, n), jnp.array([n], jnp.int32)])
    for _ in range(max(1, math.ceil(math.log2(n))) + 1):
        good = good & good[anc]
        anc = anc[anc]
    keep = good[:n] & (anc[:n] == source)
    return jnp.where(keep, old_cost, jnp.inf)


def _replan_one(
    key,
    rm: Roadmap,
    grid_map,
    previous_map,
    start,
    goal,
    p,
    config: ReplanConfig,
    capacity: int,
):
    """Replans one problem; every argument but config and capacity (the
    static re-check capacity, 0 for none) is traced."""
    cfg = config.planner
    n, k_max = rm.nbr.shape
    c = cfg.candidates
    r_count = config.repair_nodes
    astar = cfg.method == "astar-prm"
    start = start.astype(jnp.float32)
    goal = goal.astype(jnp.float32)
    # As in the planner: a non-finite endpoint is flagged invalid, and a
    # finite stand-in keeps NaN and inf out of every returned array.
    start_finite = jnp.all(jnp.isfinite(start))
    goal_finite = jnp.all(jnp.isfinite(goal))
    anchor = grid_map.origin.astype(jnp.float32)
    start = jnp.where(start_finite, start, anchor)
    goal = jnp.where(goal_finite, goal, anchor)
    field = field_if_supported(grid_map, cfg.window)
    certify = dict(
        trace_steps=cfg.trace_steps,
        dense_samples=cfg.dense_samples,
        window=cfg.window,
        field=field,
    )
    idx = jnp.arange(n, dtype=jnp.int32)

    # 1. Nodes and the new start and goal.
    old_xy = rm.nodes.astype(jnp.float32)
    start_moved = jnp.any(old_xy[0] != start)
    goal_moved = jnp.any(old_xy[1] != goal)
    xy = old_xy.at[0].set(start).at[1].set(goal)
    still_free = points_free(grid_map, xy, p.radius, cfg.window, field=field)
    same = jnp.all(start == goal)
    valid = rm.node_valid & still_free
    start_ok = still_free[0] & start_finite
    goal_ok = still_free[1] & ~same & goal_finite
    valid = valid.at[0].set(start_ok).at[1].set(goal_ok)

    # 2. Re-certify every old edge in the new map.
    old_nbr = rm.nbr.astype(jnp.int32)
    had = (old_nbr < n) & jnp.isfinite(rm.weight)
    moved = jnp.zeros((n + 1,), bool).at[0].set(start_moved)
    moved = moved.at[1].set(goal_moved)
    valid_pad = jnp.concatenate([valid, jnp.zeros((1,), bool)])
    keep = had & valid[:, None] & valid_pad[old_nbr]
    keep = keep & ~moved[old_nbr] & ~moved[:n, None]

    def full_check():
        w, check = roadmap.certify_edges(
            grid_map,
            xy,
            jnp.where(keep, old_nbr, n),
            p.radius,
            p.mu,
            buffer_size=_buffer_size(cfg, n * k_max),
            **certify,
        )
        return w, check.overflow, jnp.sum(keep, dtype=jnp.int32)

    local = previous_map is not None and rm.map_key is not None and capacity > 0
    if local:
        margin = cfg.window + 2
        near = _near_change(
            _change_table(previous_map, grid_map), grid_map, xy, old_nbr,
            margin,
        )  # fmt: skip
        n_near = jnp.sum(keep & near, dtype=jnp.int32)
        same = (
            jnp.all(map_fingerprint(previous_map) == rm.map_key)
            & (p.radius == rm.radius)
            & (p.mu == rm.mu)
        )
        fits = same & (n_near <= capacity)
        # One choice for the whole chunk.
        use_local = jax.lax.pmin(fits.astype(jnp.int32), _BATCH_AXIS) > 0
        # Otherwise every kept edge, by the same rounds (a `lax.cond`
        # between the two passes cost more than it saved).
        recheck = jnp.where(use_local, near, True)
        weight, edge_overflow = _recheck_edges(
            grid_map, xy, old_nbr, rm.weight, keep, recheck, p, cfg,
            n * k_max, certify,
        )  # fmt: skip
        rechecked = jnp.sum(keep & recheck, dtype=jnp.int32)
    else:
        use_local = jnp.array(False)
        weight, edge_overflow, rechecked = full_check()
    free = jnp.isfinite(weight)
    # A moved endpoint's edges are rebuilt, not blocked.
    blocked = had & ~free & ~moved[old_nbr] & ~moved[:n, None]
    nbr = jnp.where(free, old_nbr, n)
    weight = jnp.where(free, weight, jnp.inf)

    # 3. Repair samples into the slots of invalid or isolated nodes.
    degree = jnp.sum(free, axis=1, dtype=jnp.int32)
    degree = degree + jnp.zeros((n + 1,), jnp.int32).at[nbr].add(1)[:n]
    recycle = (~valid | (degree == 0)) & (idx >= 2)
    if r_count > 0:
        slots = search._compact(recycle, r_count, n)
        k_pick, *k_points = jax.random.split(key, 4)
        if previous_map is None:
            freed_cells = freed_blocks = None
        else:
            freed_cells, freed_blocks = _freed_blocks(previous_map, grid_map)
        seed, placed = _repair_seeds(k_pick, blocked, freed_blocks, r_count)
        # One problem at a time: vmapped, XLA fuses the sample arithmetic
        # differently per batch shape and the points' bits would follow.
        points = sharding.one_problem_at_a_time(_repair_points)(
            tuple(k_points), grid_map, freed_cells, old_xy, old_nbr, seed
        )
        placed = placed & (slots < n)
        slots = jnp.where(placed, slots, n)
        xy = xy.at[slots].set(points, mode="drop")
        fresh = points_free(grid_map, points, p.radius, cfg.window, field=field)
        valid = valid.at[slots].set(fresh & placed, mode="drop")
        # Their old rows go (they were empty or invalid anyway).
        clear = jnp.zeros((n + 1,), bool).at[slots].set(True)[:n]
        nbr = jnp.where(clear[:, None], n, nbr)
        weight = jnp.where(clear[:, None], jnp.inf, weight)
        repaired = jnp.sum(placed, dtype=jnp.int32)
    else:
        slots = jnp.zeros((0,), jnp.int32)
        repaired = jnp.int32(0)

    # 4. Rows to (re)build: a moved start or goal, and the repair nodes.
    rows = jnp.concatenate(
        [
            jnp.where(start_moved, 0, n)[None],
            jnp.where(goal_moved, 1, n)[None],
            slots,
        ]
    ).astype(jnp.int32)
    rows_c = jnp.minimum(rows, n - 1)
    h = roadmap.heuristic(xy, goal, cfg.heuristic)
    cand, cand_dist = roadmap._dense_rows(xy, valid, rows_c, c)
    a = jnp.broadcast_to(xy[rows_c][:, None, :], cand.shape + (2,))
    b = xy[jnp.minimum(cand, n - 1)]
    length = roadmap.segment_length(a, b)
    present = (
        (cand < n) & (rows < n)[:, None] & (length > 1e-3 * grid_map.resolution)
    )
    e_rows = rows.shape[0] * c
    row_check = certify_segments(
        grid_map,
        a.reshape(-1, 2),
        b.reshape(-1, 2),
        p.radius,
        buffer_size=_buffer_size(cfg, e_rows),
        active=present.reshape(-1),
        **certify,
    )
    ok = row_check.free.reshape(cand.shape)
    row_index = jnp.broadcast_to(rows_c[:, None], cand.shape)
    cand_w = roadmap.slot_weights(grid_map, xy, row_index, cand, length, p.mu)
    cand_w = jnp.where(ok, cand_w, jnp.inf)
    if astar:
        k_rows = roadmap.dynamic_k(h, h[0], p.k, cfg.k_rule)[rows_c]
        score_weight = p.score_weight
    else:
        k_rows = jnp.broadcast_to(p.k, rows.shape).astype(jnp.int32)
        score_weight = jnp.float32(0.0)
    h_pad = jnp.concatenate([h, jnp.zeros((1,), h.dtype)])
    score = cand_dist + score_weight * jnp.abs(h_pad[cand] - h[rows_c][:, None])
    score = jnp.where(ok, score, jnp.inf)
    best, pick = roadmap.smallest_k(score, k_max)
    take = jnp.isfinite(best) & (jnp.arange(k_max)[None, :] < k_rows[:, None])
    row_nbr = jnp.where(take, jnp.take_along_axis(cand, pick, 1), n)
    row_w = jnp.where(take, jnp.take_along_axis(cand_w, pick, 1), jnp.inf)
    nbr = nbr.at[rows].set(row_nbr.astype(jnp.int32), mode="drop")
    weight = weight.at[rows].set(row_w, mode="drop")
    k_node = rm.k_node.at[rows].set(k_rows, mode="drop")

    # 5. Search from the goal (or from an unchanged start, to reuse a
    # plan's costs), warm-started where sound.
    if config.warm_start and rm.cost is not None:
        old_source = rm.source.astype(jnp.int32)
        from_goal = (old_source == 1) & ~goal_moved
        from_start = (old_source == 0) & ~start_moved
        warm = from_goal | from_start
        source = jnp.where(from_start, 0, 1).astype(jnp.int32)
    else:
        warm = jnp.array(False)
        source = jnp.int32(1)
    target = 1 - source
    h_target = roadmap.heuristic(xy, xy[target], cfg.heuristic)
    h_search = h_target if astar else jnp.zeros_like(h_target)
    eta = p.eta if astar else jnp.float32(1.0)
    if config.warm_start and rm.cost is not None:
        g_init = _warm_start(
            nbr,
            weight,
            rm.cost.astype(jnp.float32),
            rm.parent,
            valid,
            source,
        )
        g_init = jnp.where(warm, g_init, jnp.inf)
    else:
        g_init = None
    found = search.relax(
        nbr,
        weight,
        source,
        target,
        h_search,
        eta,
        max_sweeps=cfg.max_sweeps,
        priority=h_target,
        g_init=g_init,
    )
    node_path = search.extract_path(
        found.parent, source, target, cfg.path_capacity
    )
    # From the goal: reverse, so the path runs start to goal.
    i = jnp.arange(cfg.path_capacity)
    last = jnp.maximum(node_path.count - 1, 0)
    rev = node_path.nodes[jnp.clip(last - i, 0, cfg.path_capacity - 1)]
    rev = jnp.where(i < node_path.count, rev, jnp.int32(1))
    path_nodes = jnp.where(source == 1, rev, node_path.nodes)

    cost = found.cost[target]
    result = _finish_plan(
        grid_map, xy, valid, nbr, weight, node_path._replace(nodes=path_nodes),
        found, cost, h_search, eta, start_ok, goal_ok, p, cfg,
        edge_overflow=edge_overflow | row_check.overflow,
        kept_roadmap=Roadmap(
            xy, valid, nbr, weight, k_node, found.cost, found.parent, source,
            jnp.asarray(p.radius, jnp.float32), jnp.asarray(p.mu, jnp.float32),
            map_fingerprint(grid_map),
        ),
        field=field,
    )  # fmt: skip
    return ReplanResult(
        plan=result,
        blocked_edges=jnp.sum(blocked, dtype=jnp.int32),
        repaired_nodes=repaired,
        warm_started=warm,
        sweeps=found.sweeps,
        rechecked_edges=rechecked,
        local_recheck=use_local,
    )


def _replan_vmapped(
    keys,
    roadmaps,
    grid_maps,
    previous_maps,
    starts,
    goals,
    params,
    config,
    axes,
):
    map_axis, prev_axis = axes
    capacity = config.recheck_slots(keys.shape[0])
    # The local or full re-check is chosen chunk by chunk (the same bits
    # either way).
    return sharding.vmap_in_chunks(
        lambda key, rm, m, pm, s, g, p: _replan_one(
            key, rm, m, pm, s, g, p, config, capacity
        ),
        (keys, roadmaps, grid_maps, previous_maps, starts, goals, params),
        (0, 0, map_axis, prev_axis, 0, 0, 0),
        config.planner.batch_chunk,
        axis_name=_BATCH_AXIS,
    )


def replan_function(compiler_options: xla_options.OptionPairs = ()):
    """The jit-compiled batched replanner built with these XLA options."""
    return xla_options.jit_with(
        _replan_vmapped, ("config", "axes"), compiler_options
    )


_replan_jit = replan_function(())


# ----------------------------------------------------------------------------
# Host side: validation before anything is traced.


def _check_roadmap(rm, config: ReplanConfig, lead: tuple):
    """Raises ValueError unless rm is a Roadmap of batch shape `lead`."""
    if not isinstance(rm, Roadmap):
        raise ValueError(
            "roadmap must be a jaxprm.Roadmap (PlanResult.roadmap of a plan "
            "with PlannerConfig(keep_roadmap=True)), got "
            f"{type(rm).__name__}"
        )
    n, k = config.planner.n_nodes, config.planner.k_max
    nbr = np.shape(rm.nbr)
    if nbr[-2:] != (n, k):
        raise ValueError(
            f"roadmap has an edge table of shape {nbr}, but the config has "
            f"n_nodes={n}, k_max={k}"
        )
    if nbr[:-2] != lead:
        raise ValueError(
            f"roadmap batch shape {nbr[:-2]} does not match the problems' "
            f"{lead} (replan takes one roadmap, replan_batch one per "
            "problem)"
        )
    shapes = {
        "nodes": (n, 2),
        "node_valid": (n,),
        "weight": (n, k),
        "k_node": (n,),
        "cost": (n,),
        "parent": (n,),
        "source": (),
        "radius": (),
        "mu": (),
        "map_key": (2,),
    }
    optional = ("cost", "parent", "source", "radius", "mu", "map_key")
    for name, shape in shapes.items():
        value = getattr(rm, name)
        if value is None and name in optional:
            continue
        if np.shape(value) != lead + shape:
            raise ValueError(
                f"roadmap.{name} has shape {np.shape(value)}, expected "
                f"{lead + shape}"
            )
    if (rm.cost is None) != (rm.parent is None) or (rm.cost is None) != (
        rm.source is None
    ):
        raise ValueError("roadmap.cost, parent and source go together")
    if len({rm.radius is None, rm.mu is None, rm.map_key is None}) > 1:
        raise ValueError("roadmap.radius, mu and map_key go together")


def _prepare(
    roadmaps, grid_maps, starts, goals, keys, config, previous_maps, params
):
    """Validates a batch on the host; returns the traced inputs."""
    if not isinstance(config, ReplanConfig):
        raise ValueError("config must be a ReplanConfig")
    xla_options.check_accepted(config.compiler_options)
    keys, grid_map, map_axis, s, g, plan_params, views = prepare_batch(
        grid_maps, starts, goals, keys, config.planner, **params
    )
    batch = s.shape[0]
    _check_roadmap(roadmaps, config, (batch,))
    if previous_maps is None:
        prev, prev_axis = None, None
    else:
        prev, prev_axis, _ = _prepare_maps(previous_maps, batch)
        if prev.shape != grid_map.shape:
            raise ValueError(
                f"previous_map shape {prev.shape} differs from the map's "
                f"{grid_map.shape}"
            )
        for name in ("resolution", "origin"):
            a = np.asarray(getattr(prev, name))
            b = np.asarray(getattr(grid_map, name))
            if not np.array_equal(
                np.broadcast_to(a, np.broadcast_shapes(a.shape, b.shape)),
                np.broadcast_to(b, np.broadcast_shapes(a.shape, b.shape)),
            ):
                raise ValueError(
                    f"previous_map {name} {a.tolist()} differs from the "
                    f"map's {b.tolist()}"
                )
    p = _Params(
        k=plan_params.k,
        radius=plan_params.radius,
        eta=plan_params.eta,
        mu=plan_params.mu,
        score_weight=plan_params.score_weight,
        weights=plan_params.weights,
    )
    axes = (map_axis, prev_axis)
    return keys, grid_map, prev, s, g, p, axes, views


def _resolved(config: ReplanConfig, batch: int) -> ReplanConfig:
    """The config with its re-check capacity for this batch made explicit,
    so configs that compile to the same program share one compile."""
    capacity = config.recheck_slots(batch)
    return dataclasses.replace(config, recheck_capacity=capacity)


def _keywords(k, radius, eta, mu, score_weight, smoothing_weights) -> dict:
    """The traced keyword parameters, by `prepare_batch`'s names."""
    return dict(
        k=k,
        radius=radius,
        eta=eta,
        mu=mu,
        score_weight=score_weight,
        smoothing_weights=smoothing_weights,
    )


def replan_batch(
    roadmaps: Roadmap,
    grid_maps,
    starts,
    goals,
    keys,
    config: ReplanConfig,
    *,
    previous_maps=None,
    k=None,
    radius=0.5,
    eta=1.0,
    mu=0.0,
    score_weight=0.5,
    smoothing_weights=None,
) -> ReplanResult:
    """Replans B problems on changed maps in one compiled call.

    Args:
      roadmaps: `Roadmap` with a leading axis B (`plan_batch(...).roadmap`
        with `keep_roadmap=True`, or `replan_batch(...).roadmap`), [B, N, K]
        tables matching `config.planner`.
      grid_maps: the new maps: one `GridMap`, a stacked one with leading
        axis B, or a list of B maps.
      starts: [B, 2] world metres (where each robot is now).
      goals: [B, 2] world metres.
      keys: [B] typed PRNG keys or uint32 [B, 2] (repair samples).
      config: static `ReplanConfig`.
      previous_maps: optional maps the roadmaps were certified on (as
        grid_maps); then freed cells also get repair samples, and only
        edges near changes of the distance field are re-certified where
        `config.recheck_slots(B)` allows it (a map that is not the
        roadmap's, by its fingerprint, re-certifies every edge).
      k, radius, eta, mu, score_weight, smoothing_weights: traced, as in
        `plan_batch` (use the radius and mu the roadmaps were built with
        or larger: every edge is re-certified with these).

    Returns:
      `ReplanResult` with a leading axis B.

    Raises:
      ValueError: for shapes that disagree (roadmap vs config, maps, points)
        or invalid parameter values.
    """
    params = _keywords(k, radius, eta, mu, score_weight, smoothing_weights)
    keys, grid_map, prev, s, g, p, axes, _ = _prepare(
        roadmaps,
        grid_maps,
        starts,
        goals,
        keys,
        config,
        previous_maps,
        params,
    )
    config = _resolved(config, s.shape[0])
    run = replan_function(config.compiler_options)
    return run(keys, roadmaps, grid_map, prev, s, g, p, config, axes)


def replan(
    roadmap: Roadmap,
    grid_map: GridMap,
    start,
    goal,
    key,
    config: ReplanConfig | None = None,
    *,
    previous_map: GridMap | None = None,
    k=None,
    radius=0.5,
    eta=1.0,
    mu=0.0,
    score_weight=0.5,
    smoothing_weights=None,
) -> ReplanResult:
    """Replans one problem on a changed map from a kept roadmap.

    Args:
      roadmap: an unbatched `Roadmap` (`plan(...).roadmap` with
        `keep_roadmap=True`, or `replan(...).roadmap`).
      grid_map: the new map (a single `GridMap`).
      start: (x, y) world metres.
      goal: (x, y) world metres.
      key: a PRNG key (typed or uint32 [2]); no default.
      config: static `ReplanConfig` (default `ReplanConfig()`).
      previous_map: optional map the roadmap was certified on.
      k, radius, eta, mu, score_weight, smoothing_weights: scalars, as in
        `replan_batch`.

    Returns:
      An unbatched `ReplanResult`; `result.roadmap` feeds the next replan.

    Raises:
      ValueError: for a start or goal off the map, inside an obstacle or
        within the radius of one, start equal to goal, a roadmap that does
        not match the config, or invalid parameters; before tracing.

    Examples:
      >>> import jax, numpy as np
      >>> from jaxprm import PlannerConfig, plan
      >>> occ = np.zeros((20, 20), bool)
      >>> m = GridMap.from_occupancy(occ)
      >>> cfg = ReplanConfig(PlannerConfig(64, 8, keep_roadmap=True,
      ...                                  smoothing="none"), 8)
      >>> r = plan(m, (2.0, 2.0), (18.0, 17.0), jax.random.key(0),
      ...          cfg.planner)
      >>> occ[8:12, 8:12] = True
      >>> new = GridMap.from_occupancy(occ)
      >>> out = replan(r.roadmap, new, (2.0, 2.0), (18.0, 17.0),
      ...              jax.random.key(1), cfg)
      >>> bool(out.success)
      True
    """
    config = ReplanConfig() if config is None else config
    if not isinstance(config, ReplanConfig):
        raise ValueError("config must be a ReplanConfig")
    check_single_map(grid_map, "replan", "replan_batch takes a batch")
    if previous_map is not None and (
        not isinstance(previous_map, GridMap) or previous_map.batch_shape
    ):
        raise ValueError("previous_map must be a single (unbatched) GridMap")
    start = np.asarray(start, np.float64)
    goal = np.asarray(goal, np.float64)
    for name, pt in (("start", start), ("goal", goal)):
        if pt.shape != (2,):
            raise ValueError(f"{name} must be (x, y), got shape {pt.shape}")
        if not np.all(np.isfinite(pt)):
            raise ValueError(f"{name}={_xy(pt)} must be finite")
    if np.array_equal(start, goal):
        raise ValueError(f"start equals goal: {_xy(start)}")
    for name, value in (
        ("radius", radius),
        ("eta", eta),
        ("mu", mu),
        ("score_weight", score_weight),
        ("k", k),
    ):
        if value is not None and np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar for replan")
    key = single_key(key)
    _check_roadmap(roadmap, config, ())
    roadmap = jax.tree.map(lambda x: jnp.asarray(x)[None], roadmap)
    params = _keywords(k, radius, eta, mu, score_weight, smoothing_weights)
    keys, gm, prev, s, g, p, axes, views = _prepare(
        roadmap,
        grid_map,
        start[None],
        goal[None],
        key[None],
        config,
        previous_map,
        params,
    )
    occ, res, origin = views[0]
    r = float(np.asarray(p.radius)[0])
    for name, xy in (("start", start), ("goal", goal)):
        _check_endpoint(
            name, xy, occ, res, origin, r, gm, config.planner.window
        )
    config = _resolved(config, 1)
    run = replan_function(config.compiler_options)
    out = run(keys, roadmap, gm, prev, s, g, p, config, axes)
    return jax.tree.map(lambda x: x[0], out)
