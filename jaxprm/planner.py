"""The A*-PRM planner end to end, and classical PRM in the same engine.

One plan runs the paper's three stages (II.C) as a pure function of fixed
shapes: sample and check nodes, build the dynamic-k roadmap (Eq. 1), search
it by Bellman relaxation with A*-style pruning, extract the path, remove
redundant nodes by certified shortcuts, optionally smooth (Eq. 2), certify
the result and measure it. `plan` runs one problem; `plan_batch` vmaps the
same function over problems and jit-compiles once per static configuration:

    config = PlannerConfig(n_nodes=1000, k_max=10)
    result = plan_batch(grid_map, starts, goals, keys, config, k=10)
    result.waypoints(0)  # (n, 2) numpy path of problem 0, world metres

Changing any `PlannerConfig` field recompiles; every keyword parameter of
`plan`/`plan_batch` (k, radius, eta, mu, corridor, smoothing weights) is
traced data, so one compile serves a whole sweep over them.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import numbers
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import (
    collision,
    metrics,
    resources,
    roadmap,
    search,
    sharding,
    smoothing,
    xla_options,
)
from .collision import PATH_EXACT_CHUNK, certify_segments, field_if_supported
from .maps import GridMap, check_single_map, map_fingerprint, stack_maps
from .sampling import sample_nodes

METHODS = ("astar-prm", "prm", "lazy-prm")
HEURISTICS = ("euclidean", "manhattan")
K_RULES = ("paper", "half")
SELECTS = ("free", "paper")
SMOOTHERS = ("gradient", "bspline", "none")
NEIGHBOR_SEARCHES = ("auto", "dense", "grid")
# Node pairs the "auto" neighbour search may read in its full search
# (`roadmap.dense_candidates`), or at least FULL_SEARCH_ROWS nodes: uniform
# and corridor samples need a handful of nodes; a sample far denser
# somewhere than on average would need thousands, at N^2 cost.
FULL_SEARCH_PAIRS = 2**24
FULL_SEARCH_ROWS = 256


def full_search_rows(n_nodes: int) -> int:
    """Nodes the "auto" neighbour search may search in full (all up to 4096)."""
    return max(FULL_SEARCH_ROWS, FULL_SEARCH_PAIRS // max(n_nodes, 1))


# Problems vmapped together by default (PlannerConfig.batch_chunk): at
# N = 1000 chunks of 32 ran 5-27% faster per plan than the whole batch of
# 64-1024 (2-core CPU, see README "Performance").
DEFAULT_BATCH_CHUNK = 32
# Start and goal closer than this many cells count as equal (invalid goal).
MIN_SEPARATION_CELLS = 1e-3


class Status(enum.IntFlag):
    """Per-plan outcome bits (OR-ed into `PlanResult.status`)."""

    INVALID_START = 1 << 0
    INVALID_GOAL = 1 << 1
    NO_PATH = 1 << 2
    KNN_OVERFLOW = 1 << 3
    NOT_CONVERGED = 1 << 4
    NONFINITE = 1 << 5
    EDGE_BUFFER_OVERFLOW = 1 << 6
    PATH_OVERFLOW = 1 << 7
    SMOOTHING_FALLBACK = 1 << 8


_STATUS_TEXT = {
    Status.INVALID_START: "start is off the map, or not certified farther "
    "than the robot radius from every obstacle",
    Status.INVALID_GOAL: "goal is off the map, not certified farther than "
    "the robot radius from every obstacle, or equal to the start",
    Status.NO_PATH: "no path found: the roadmap does not connect start "
    "and goal (or, with NOT_CONVERGED, the search stopped first); more "
    "nodes, a share of them on the distance field's ridge for narrow doors "
    "(PlannerConfig.medial_fraction) or a larger certificate window for "
    "tight gaps may connect it",
    Status.KNN_OVERFLOW: "the neighbour search could not guarantee exact "
    "nearest candidates for some nodes (a very uneven sample; "
    'neighbor_search="dense" is always exact)',
    Status.NOT_CONVERGED: "the relaxation hit max_sweeps before converging",
    Status.NONFINITE: "a non-finite value reached the result",
    Status.EDGE_BUFFER_OVERFLOW: "some edges did not fit the exact-check "
    "or candidate-pair buffer and were rejected (raise edge_buffer or "
    "pair_buffer)",
    Status.PATH_OVERFLOW: "the path has more nodes than path_capacity",
    Status.SMOOTHING_FALLBACK: "the smoothed path could not be certified; "
    "the shortcut path is returned",
}


def describe(status) -> list[str]:
    """Human-readable reasons for a status value (host side).

    Args:
      status: an int or a 0-d array from `PlanResult.status`.

    Returns:
      One sentence per set bit, in bit order; empty for a clean plan.

    Raises:
      ValueError: for a batch of statuses (describe each), or a value that
        is not an integer status: negative, bool, fractional or with a bit
        no `Status` has.
    """
    arr = np.asarray(status)
    if arr.shape != ():
        raise ValueError(
            f"describe takes one status, got shape {arr.shape}; use "
            "[describe(s) for s in result.status]"
        )
    known = sum(int(bit) for bit in Status)
    value = arr.item()
    if (
        isinstance(value, bool)
        or not float(value).is_integer()
        or not 0 <= value <= known
        or int(value) & ~known
    ):
        raise ValueError(f"status={status!r} is not a Status value")
    value = int(value)
    return [text for bit, text in _STATUS_TEXT.items() if value & bit]


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Static sizes and choices of a planner; changing any field recompiles.

    Attributes:
      n_nodes: N, roadmap nodes including start and goal (>= 2).
      k_max: K, the most neighbours a node connects to; traced k <= K.
      method: "astar-prm" (corridor sampling, dynamic k, Eq. 1 scoring,
        heuristic pruning), "prm" (uniform sampling, k nearest, shortest
        path) or "lazy-prm" (PRM's roadmap, edges checked lazily on the
        found path).
      heuristic: "euclidean" (admissible: optimal on the roadmap) or
        "manhattan" (the paper abstract's; inadmissible with Euclidean
        edge costs, so pruning acts like weighted A*).
      k_rule: "half" (default: k_u never below ceil(k / 2)) or "paper"
        (k_u = max(floor(k (1 - h_u / h_max)), 3) as written).
      select: "free" (default: certify every candidate edge, then pick
        the k_u best-scoring free ones) or "paper" (pick k_u by score,
        then drop the colliding ones, as the paper's text orders it).
      n_candidates: candidate pool per node for Eq. 1 scoring (default
        2 K for A*-PRM, K for PRM).
      medial_fraction: share of the N - 2 free nodes drawn from the
        distance field's ridge (`sampling.medial_cells`: the middle of
        doors, gaps and aisles with room for the robot), after the
        corridor share and before the uniform one (a corridor share
        above 1 - medial_fraction leaves it fewer, spread over the whole
        ridge); any method. Default 0 (the paper's sampling). Narrow doors
        are found at a few hundred nodes; paths through ridge nodes keep
        to the middle of aisles, so they are longer before smoothing.
      neighbor_search: "auto" (default: the exact blocked search of
        `roadmap.dense_candidates`, its full-search fallback bounded by
        `full_search_rows`, the rest flagged), "dense" (the same,
        unbounded: always exact, N^2 time for a very uneven sample) or
        "grid" (the multi-level grid hash: slower and inexact for some
        nodes at N = 1e4 and more, flagged; kept for comparison).
      grid_levels, grid_table, cell_capacity: the grid hash (levels twice
        as coarse each, buckets per axis, members read per bucket).
      path_capacity: P, the most nodes of a roadmap path.
      max_sweeps: cap on relaxation sweeps (default N - 1, always enough).
      trace_steps, dense_samples, edge_buffer, window: the segment
        certificate (sphere-tracing steps per end, exact samples, exact-stage
        capacity as a fraction of edge slots, exact window half-width).
      pair_buffer: with select="free", the distinct candidate pairs
        certified, as a fraction of the N * C candidate slots (default
        0.65). A pair both nodes list is certified once and its verdict
        serves both slots; the shipped maps have at most 0.54 distinct
        pairs per slot. Pairs beyond it are rejected and flagged
        EDGE_BUFFER_OVERFLOW; 1.0 never overflows.
      lazy_rounds: search-and-check rounds of "lazy-prm" (Bohlin and
        Kavraki's Lazy PRM: roadmap without edge checks, certify the found
        path, drop colliding edges, search again).
      smoothing: path post-processing stage 2 (paper II.C(3).2):
        "gradient" (default: Eq. 2 minimised with optax), "bspline"
        (OMPL's B-spline corner cutting with every move certified:
        `smoothing.certified_bspline`; it shortens the path, and its Eq.
        2 cost may rise) or "none".
      num_waypoints: M, waypoints of a smoothed path.
      smoothing_steps: optimiser steps of the gradient smoother.
      bspline_rounds: rounds of the "bspline" smoother (each moves every
        interior waypoint once, where its new segments are certified).
      optimizer: an `optax.GradientTransformation` (default
        `smoothing.default_optimizer`: Adam with a step of 0.1 m, or a
        thirtieth of the waypoint spacing on shorter paths); compared by
        identity, so reuse one object to avoid recompiles.
      keep_roadmap: return the roadmap in the result.
      batch_chunk: the most problems vmapped together (default 32). A
        larger batch runs as a loop over chunks of equal size inside the
        one compiled call: results are the same bits, the working set
        fits the CPU caches (faster per plan) and peak memory is that of
        one chunk. None: the whole batch at once.
      compiler_options: XLA options the plan compiles with (`jax.jit`'s
        compiler_options), a mapping or (name, value) pairs, kept as
        sorted pairs. `xla_options.FAST_COMPILE` (`jaxprm.FAST_COMPILE`)
        shortens a CPU compile by about 20% for plans up to 1.16x slower.
    """

    n_nodes: int = 1000
    k_max: int = 10
    method: str = "astar-prm"
    heuristic: str = "euclidean"
    k_rule: str = "half"
    select: str = "free"
    n_candidates: int | None = None
    medial_fraction: float = 0.0
    neighbor_search: str = "auto"
    grid_levels: int = 3
    grid_table: int | None = None
    cell_capacity: int = 32
    path_capacity: int = 128
    max_sweeps: int | None = None
    trace_steps: int = 8
    dense_samples: int = 32
    edge_buffer: float = 0.25
    pair_buffer: float = 0.65
    window: int = 1
    lazy_rounds: int = 256
    smoothing: str = "gradient"
    num_waypoints: int = 128
    smoothing_steps: int = 200
    bspline_rounds: int = 16
    optimizer: Any = None
    keep_roadmap: bool = False
    batch_chunk: int | None = DEFAULT_BATCH_CHUNK
    compiler_options: xla_options.OptionPairs = ()

    def __post_init__(self):
        pairs = xla_options.as_option_pairs(self.compiler_options)
        object.__setattr__(self, "compiler_options", pairs)
        check_config(self)
        # numpy scalars become Python ones, so equal configs hash alike.
        for name in ("edge_buffer", "pair_buffer", "medial_fraction"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "keep_roadmap", bool(self.keep_roadmap))

    @property
    def candidates(self) -> int:
        if self.n_candidates is not None:
            c = self.n_candidates
        elif self.method == "astar-prm":
            c = 2 * self.k_max
        else:
            c = self.k_max
        return min(c, self.n_nodes - 1)

    @property
    def uses_grid(self) -> bool:
        return self.neighbor_search == "grid"

    @property
    def table(self) -> int:
        if self.grid_table is not None:
            return self.grid_table
        per_bucket = max(self.cell_capacity / 3.0, 1.0)
        return max(16, math.ceil(math.sqrt(4.0 * self.n_nodes / per_bucket)))


def _is_int(value) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def check_config(config: PlannerConfig) -> None:
    """Raises ValueError naming the field for an impossible configuration."""
    for name in (
        "n_nodes",
        "k_max",
        "grid_levels",
        "cell_capacity",
        "path_capacity",
        "trace_steps",
        "dense_samples",
        "window",
        "lazy_rounds",
    ):
        value = getattr(config, name)
        if not _is_int(value):
            raise ValueError(f"{name}={value!r} must be an int")
    if config.n_nodes < 2:
        raise ValueError(f"n_nodes={config.n_nodes} must be >= 2")
    if config.k_max < 1:
        raise ValueError(f"k_max={config.k_max} must be >= 1")
    if config.k_max >= config.n_nodes:
        raise ValueError(
            f"k_max={config.k_max} must be < n_nodes={config.n_nodes}"
        )
    if config.method not in METHODS:
        raise ValueError(f"method={config.method!r} must be one of {METHODS}")
    if config.heuristic not in HEURISTICS:
        raise ValueError(
            f"heuristic={config.heuristic!r} must be one of {HEURISTICS}"
        )
    if config.k_rule not in K_RULES:
        raise ValueError(f"k_rule={config.k_rule!r} must be one of {K_RULES}")
    if config.smoothing not in SMOOTHERS:
        raise ValueError(
            f"smoothing={config.smoothing!r} must be one of {SMOOTHERS}"
        )
    for name in ("num_waypoints", "smoothing_steps", "bspline_rounds"):
        value = getattr(config, name)
        if not _is_int(value) or value < (3 if name == "num_waypoints" else 1):
            raise ValueError(f"{name}={value!r} is too small or not an int")
    if config.select not in SELECTS:
        raise ValueError(f"select={config.select!r} must be one of {SELECTS}")
    if config.neighbor_search not in NEIGHBOR_SEARCHES:
        raise ValueError(
            f"neighbor_search={config.neighbor_search!r} must be one of "
            f"{NEIGHBOR_SEARCHES}"
        )
    if config.n_candidates is not None and (
        not _is_int(config.n_candidates) or config.n_candidates < config.k_max
    ):
        raise ValueError(
            f"n_candidates={config.n_candidates!r} must be an int >= "
            f"k_max={config.k_max}"
        )
    if 9 * config.cell_capacity < config.candidates:
        raise ValueError(
            f"cell_capacity={config.cell_capacity} reads 9 * "
            f"{config.cell_capacity} members, fewer than the "
            f"{config.candidates} candidates per node"
        )
    if config.grid_table is not None and (
        not _is_int(config.grid_table) or config.grid_table < 3
    ):
        raise ValueError(f"grid_table={config.grid_table!r} must be >= 3")
    for name in (
        "grid_levels",
        "cell_capacity",
        "trace_steps",
        "window",
        "lazy_rounds",
    ):
        if getattr(config, name) < 1:
            raise ValueError(f"{name}={getattr(config, name)} must be >= 1")
    if config.path_capacity < 2:
        raise ValueError(f"path_capacity={config.path_capacity} must be >= 2")
    if config.dense_samples < 2:
        raise ValueError(f"dense_samples={config.dense_samples} must be >= 2")
    if config.max_sweeps is not None and (
        not _is_int(config.max_sweeps) or config.max_sweeps < 1
    ):
        raise ValueError(f"max_sweeps={config.max_sweeps!r} must be >= 1")
    if config.batch_chunk is not None and (
        not _is_int(config.batch_chunk) or config.batch_chunk < 1
    ):
        raise ValueError(
            f"batch_chunk={config.batch_chunk!r} must be None or an int >= 1"
        )
    for name in ("edge_buffer", "pair_buffer"):
        value = getattr(config, name)
        if not isinstance(value, numbers.Real) or isinstance(
            value, bool | np.bool_
        ):
            raise ValueError(f"{name}={value!r} must be a number in (0, 1]")
        if not 0.0 < value <= 1.0:
            raise ValueError(f"{name}={value!r} must be in (0, 1]")
    value = config.medial_fraction
    if not isinstance(value, numbers.Real) or isinstance(
        value, bool | np.bool_
    ):
        raise ValueError(
            f"medial_fraction={value!r} must be a number in [0, 1]"
        )
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"medial_fraction={value!r} must be in [0, 1]")
    if not isinstance(config.keep_roadmap, bool | np.bool_):
        raise ValueError(
            f"keep_roadmap={config.keep_roadmap!r} must be True or False"
        )
    smoothing.check_optimizer(config.optimizer)


class PlanParams(NamedTuple):
    """Traced per-problem parameters (scalars, or [B] in a batch)."""

    k: jax.Array  # int32, neighbours per node, 1 <= k <= k_max
    radius: jax.Array  # float32 metres, robot radius (plus margin)
    eta: jax.Array  # float32 >= 1, heuristic weight of the pruning
    mu: jax.Array  # float32 >= 0, weight of the clearance potential
    corridor_fraction: jax.Array  # float32 in [0, 1], corridor node share
    corridor_width: jax.Array  # float32 metres, full corridor width
    score_weight: jax.Array  # float32 >= 0, Eq. 1's 0.5
    cell_size: jax.Array  # float32 metres, finest grid-hash cell side
    weights: smoothing.SmoothingWeights  # float32 (w1, w2, w3) of Eq. 2
    # float32 [2] (width, height) in cells from the lower-left corner that
    # uniform samples cover: the map's own size where a list of maps was
    # padded to one shape
    map_size: jax.Array


class PlanResult(NamedTuple):
    """What a plan returns; every field gains a leading axis in a batch."""

    success: jax.Array  # bool, a certified path from start to goal
    status: jax.Array  # uint16, `Status` bits
    # float32, the search's g(G), inf if none (eta > 1: may exceed the path's)
    cost: jax.Array
    raw_length: jax.Array  # float32 metres, roadmap path length
    length: jax.Array  # float32 metres, final (returned) path length
    shortcut_length: jax.Array  # float32 metres, after node removal
    smoothness: jax.Array  # float32 deg/m of the final path
    raw_smoothness: jax.Array  # float32 deg/m of the roadmap path
    min_clearance: jax.Array  # float32 metres, over samples of the path
    max_curvature: jax.Array  # float32 1/m of the final path
    clearance_ok: jax.Array  # bool, min_clearance >= 0.5 m (paper III.A)
    curvature_ok: jax.Array  # bool, max_curvature < 0.3 1/m (paper III.A)
    # float32, Eq. 2 cost (smoothing.trajectory_cost) of the shortcut path
    # resampled to M waypoints (smoothing.resample_path), the gradient
    # smoother's input; the cost depends on the discretisation, so this is
    # not the cost of the shortcut path's own vertices.
    cost_before: jax.Array
    # float32, Eq. 2 cost of the final M waypoints where `smoothed`, else
    # cost_before (the same M-waypoint measure of the shortcut path).
    cost_after: jax.Array
    smoothed: jax.Array  # bool, the final path is the smoothed one
    explored_nodes: jax.Array  # int32, valid sampled + expanded nodes
    expanded_nodes: jax.Array  # int32, nodes with g + h < C* (A*) / g < C*
    sweeps: jax.Array  # int32, relaxation sweeps
    valid_nodes: jax.Array  # int32 nodes that passed the collision check
    valid_edges: jax.Array  # int32 distinct certified undirected edges
    raw_path: jax.Array  # [P, 2] float32 roadmap path, padded
    raw_count: jax.Array  # int32 valid entries of raw_path
    path: jax.Array  # [max(P, M), 2] float32 final path, padded
    path_count: jax.Array  # int32 valid entries of path
    roadmap: Any = None  # `roadmap.Roadmap` when keep_roadmap, else None

    def waypoints(self, i: int | None = None) -> np.ndarray:
        """The final path of problem i as an (n, 2) numpy array, metres.

        Args:
          i: batch index (negative counts from the end); None for a single
            (unbatched) result.

        Returns:
          Start to goal; shape (0, 2) when the plan did not succeed.
        """
        return _host_path(self.path, self.path_count, self.success, i)

    def raw_waypoints(self, i: int | None = None) -> np.ndarray:
        """The roadmap path of problem i (before shortcuts), metres."""
        return _host_path(self.raw_path, self.raw_count, self.success, i)

    def __len__(self) -> int:  # NamedTuple length would count fields
        return int(np.asarray(self.success).size)


def _host_path(points, count, success, i):
    points, count, success = (np.asarray(x) for x in (points, count, success))
    if i is not None:
        if points.ndim != 3:
            raise ValueError(
                f"a single (unbatched) result takes no index, got i={i!r}"
            )
        b = points.shape[0]
        if (
            not isinstance(i, int | np.integer)
            or isinstance(i, bool)
            or not -b <= i < b
        ):
            raise ValueError(f"i={i!r} must be an int in [-{b}, {b})")
        points, count, success = points[i], count[i], success[i]
    elif points.ndim != 2:
        raise ValueError("a batched result needs an index: waypoints(i)")
    if not bool(success):
        return np.zeros((0, 2), np.float32)
    return points[: int(count)].copy()


def shortcut_path(
    grid_map: GridMap,
    points: jax.Array,
    count: jax.Array,
    radius,
    config: PlannerConfig,
    *,
    field=None,
):
    """Redundant node removal (paper II.C(3).1) by certified shortcuts.

    Greedy: from the current vertex, jump to the farthest later vertex whose
    straight segment is certified free (the next vertex always is: it is a
    certified roadmap edge).

    Args:
      grid_map: a single map.
      points: [P, 2] roadmap path, padded.
      count: [] valid entries.
      radius: [] robot radius, metres.
      config: static configuration.
      field: optional `collision.collision_field(grid_map, config.window)`
        (the same result, faster).

    Returns:
      (points [P, 2], count []) of the shortcut path.
    """
    p = points.shape[0]
    idx = jnp.arange(p)

    def cond(state):
        current, _, n_out = state
        return (current < count - 1) & (n_out < p)

    def body(state):
        current, out, n_out = state
        later = (idx > current + 1) & (idx < count)
        check = certify_segments(
            grid_map,
            jnp.broadcast_to(points[current], (p, 2)),
            points,
            radius,
            trace_steps=config.trace_steps,
            dense_samples=config.dense_samples,
            buffer_size=p,
            window=config.window,
            active=later,
            field=field,
            exact_chunk=PATH_EXACT_CHUNK,
        )
        ok = check.free & later
        best = jnp.max(jnp.where(ok, idx, current + 1))
        out = out.at[n_out].set(best)
        return best, out, n_out + 1

    out0 = jnp.zeros((p,), jnp.int32)
    _, out, n_out = jax.lax.while_loop(
        cond, body, (jnp.int32(0), out0, jnp.int32(1))
    )
    n_out = jnp.where(count > 0, n_out, 0)
    sel = jnp.where(idx < n_out, out, jnp.maximum(count - 1, 0))
    return points[sel], n_out


def _pad_path(points: jax.Array, count: jax.Array, capacity: int):
    """Pads a path to `capacity` rows by repeating its last valid point."""
    n = points.shape[0]
    idx = jnp.minimum(jnp.arange(capacity), jnp.maximum(count - 1, 0))
    return points[jnp.minimum(idx, n - 1)]


def _smoother(config):
    """The per-problem smoothing arithmetic of `_smooth_stage`.

    Returns fn(grid_map, points, count, weights, radius, field) ->
    (candidate [M, 2], cost_before, cost_candidate), run one problem at a
    time under vmap so its bits do not depend on the batch (see
    `sharding.one_problem_at_a_time`); `field` is the certificate's
    `collision.collision_field` or None. The whole candidate is certified
    outside (the "bspline" smoother also certifies each of its moves).
    """
    m = config.num_waypoints

    def smooth_one(grid_map, points, count, weights, radius, field):
        count = jnp.maximum(count, 1)
        before = smoothing.resample_path(points, count, m)

        def cost_fn(q):
            return smoothing.trajectory_cost(
                q, grid_map, weights, radius=radius
            )

        if config.smoothing == "gradient":
            # The optimiser's own scores of its input and best iterate.
            out = smoothing.smooth_path(
                before,
                grid_map,
                optimizer=config.optimizer,
                steps=config.smoothing_steps,
                weights=weights,
                radius=radius,
            )
            return out.waypoints, out.cost_before, out.cost_after
        cost_before = cost_fn(before)
        if config.smoothing == "none":
            return before, cost_before, cost_before

        def segments_free(a, b):
            return certify_segments(
                grid_map,
                a,
                b,
                radius,
                trace_steps=config.trace_steps,
                dense_samples=config.dense_samples,
                buffer_size=a.shape[0],
                window=config.window,
                exact_chunk=PATH_EXACT_CHUNK,
                field=field,
            ).free

        on_path = smoothing.resample_keeping_vertices(points, count, m)
        candidate = smoothing.certified_bspline(
            on_path, segments_free, config.bspline_rounds
        )
        return candidate, cost_before, cost_fn(candidate)

    return sharding.one_problem_at_a_time(smooth_one)


def _smooth_stage(
    grid_map, points, count, raw_length, params, config, field=None
):
    """Path post-processing stage 2 with certification and fallback.

    The smoothed path replaces the shortcut path only when every segment is
    certified free and it is no longer than the raw roadmap path. `field`:
    optional `collision.collision_field(grid_map, config.window)` for that
    certificate (the same verdicts, faster).

    Returns:
      (points [F, 2], count, smoothed, tried, cost_before, cost_after) with
      F = max(P, M).
    """
    m = config.num_waypoints
    capacity = max(config.path_capacity, m)
    has_path = count >= 2
    candidate, cost_before, cost_candidate = _smoother(config)(
        grid_map, points, count, params.weights, params.radius, field
    )
    shortcut = _pad_path(points, count, capacity)
    if config.smoothing == "none":
        return (
            shortcut,
            count,
            jnp.array(False),
            jnp.array(False),
            cost_before,
            cost_before,
        )
    check = certify_segments(
        grid_map,
        candidate[:-1],
        candidate[1:],
        params.radius,
        trace_steps=config.trace_steps,
        dense_samples=config.dense_samples,
        buffer_size=m - 1,
        window=config.window,
        exact_chunk=PATH_EXACT_CHUNK,
        field=field,
    )
    m_count = jnp.int32(m)
    shorter = metrics.path_length(candidate, m_count) <= raw_length
    accept = has_path & jnp.all(check.free) & shorter
    accept &= jnp.all(jnp.isfinite(candidate))
    cost_after = jnp.where(accept, cost_candidate, cost_before)
    out = jnp.where(accept, _pad_path(candidate, m_count, capacity), shortcut)
    return (
        out,
        jnp.where(accept, m_count, count),
        accept,
        has_path,
        cost_before,
        cost_after,
    )


class _NoCheck(NamedTuple):
    overflow: bool = False


def _lazy_weights(grid_map, xy, nbr, mu):
    """Edge weights (Eq. 2's clearance-weighted lengths, as every method's)
    of a roadmap that is not collision-checked yet."""
    n = nbr.shape[0]
    xy_pad = jnp.concatenate([xy, jnp.zeros((1, 2), xy.dtype)])
    length = roadmap.segment_length(xy[:, None, :], xy_pad[nbr])
    ok = (nbr < n) & (length > 1e-3 * grid_map.resolution)
    weight = roadmap.edge_weights(grid_map, xy, nbr, length, mu)
    return jnp.where(ok, weight, jnp.inf)


def _lazy_search(grid_map, xy, nbr, weight, radius, priority, config, field):
    """Lazy PRM: search, certify the path's edges, drop colliding ones.

    Repeats up to `config.lazy_rounds` times, all fixed-size. Edges found
    free are remembered so later rounds do not re-check them. `priority`
    [N] is the relaxation's visiting order (see `search.relax`).

    Returns:
      (SearchResult, Path, nbr, weight, done) where done says the last path
      was fully certified (or no path exists).
    """
    n, k = nbr.shape
    p = config.path_capacity

    def search_once(weight):
        found = search.relax(
            nbr,
            weight,
            0,
            1,
            max_sweeps=config.max_sweeps,
            priority=priority,
        )
        path = search.extract_path(found.parent, 0, 1, p)
        return found, path

    def round_(state):
        i, weight, known, _, _, _ = state
        found, path = search_once(weight)
        a, b = path.nodes[:-1], path.nodes[1:]
        seg = jnp.arange(p - 1) < path.count - 1
        # The slots holding each path edge, from either end.
        fwd = (nbr[a] == b[:, None]) & seg[:, None]  # [P-1, K]
        bwd = (nbr[b] == a[:, None]) & seg[:, None]
        already = jnp.any(fwd & known[a], axis=1) | jnp.any(bwd & known[b], 1)
        check = certify_segments(
            grid_map,
            xy[a],
            xy[b],
            radius,
            trace_steps=config.trace_steps,
            dense_samples=config.dense_samples,
            buffer_size=p - 1,
            window=config.window,
            active=seg & ~already,
            field=field,
        )
        free = check.free | already
        blocked = seg & ~free
        mark = jnp.zeros((n, k), bool)
        mark = mark.at[a].max(fwd & blocked[:, None], mode="drop")
        mark = mark.at[b].max(bwd & blocked[:, None], mode="drop")
        good = jnp.zeros((n, k), bool)
        good = good.at[a].max(fwd & free[:, None], mode="drop")
        good = good.at[b].max(bwd & free[:, None], mode="drop")
        weight = jnp.where(mark, jnp.inf, weight)
        done = ~jnp.any(blocked) | (path.count == 0)
        return i + 1, weight, known | good, done, found, path

    def cond(state):
        i, _, _, done, _, _ = state
        return ~done & (i < config.lazy_rounds)

    found0, path0 = search_once(weight)
    state = (
        jnp.int32(0),
        weight,
        jnp.zeros((n, k), bool),
        jnp.array(False),
        found0,
        path0,
    )
    _, weight, known, done, found, path = jax.lax.while_loop(
        cond, round_, state
    )
    # Only certified edges remain in the returned roadmap.
    weight = jnp.where(known, weight, jnp.inf)
    return found, path, jnp.where(known, nbr, n), weight, done


def _buffer_size(config: PlannerConfig, n_slots: int) -> int:
    return max(1, int(math.ceil(config.edge_buffer * n_slots)))


def pair_capacity(config: PlannerConfig) -> int:
    """Distinct candidate pairs certified per roadmap (select="free")."""
    slots = config.n_nodes * config.candidates
    return max(1, int(math.ceil(config.pair_buffer * slots)))


def _plan_one(key, grid_map, start, goal, params: PlanParams, config):
    """Plans one problem; every argument but config is traced."""
    n = config.n_nodes
    astar = config.method == "astar-prm"
    start = start.astype(jnp.float32)
    goal = goal.astype(jnp.float32)
    # A non-finite endpoint is flagged invalid; a finite stand-in keeps NaN
    # and inf out of every returned array.
    start_finite = jnp.all(jnp.isfinite(start))
    goal_finite = jnp.all(jnp.isfinite(goal))
    anchor = grid_map.origin.astype(jnp.float32)
    start = jnp.where(start_finite, start, anchor)
    goal = jnp.where(goal_finite, goal, anchor)
    frac = params.corridor_fraction if astar else jnp.float32(0.0)
    # One field serves every check of the plan.
    field = field_if_supported(grid_map, config.window)
    nodes = sample_nodes(
        key,
        grid_map,
        start,
        goal,
        n,
        frac,
        params.corridor_width,
        params.radius,
        config.window,
        field=field,
        map_size=params.map_size,
        medial_fraction=config.medial_fraction,
    )
    # Endpoints closer than this would be coincident nodes, never joined.
    tiny = MIN_SEPARATION_CELLS * grid_map.resolution
    same = jnp.sum((start - goal) * (start - goal)) < tiny * tiny
    start_ok = nodes.valid[0] & start_finite
    goal_ok = nodes.valid[1] & ~same & goal_finite
    valid = nodes.valid.at[1].set(goal_ok)
    xy = nodes.xy

    h = roadmap.heuristic(xy, goal, config.heuristic)
    c = config.candidates
    if config.uses_grid:
        cand, cand_dist, exact = roadmap.grid_candidates(
            xy,
            valid,
            c,
            params.cell_size,
            levels=config.grid_levels,
            table=config.table,
            capacity=config.cell_capacity,
        )
    else:
        auto = config.neighbor_search == "auto"
        bound = full_search_rows(n) if auto else None
        cand, cand_dist, exact = roadmap.dense_candidates(
            xy, valid, c, full_search_rows=bound
        )
    knn_inexact = jnp.sum(~exact, dtype=jnp.int32)
    if astar:
        k_node = roadmap.dynamic_k(h, h[0], params.k, config.k_rule)
        score_weight = params.score_weight
    else:
        k_node = roadmap.dynamic_k(h, h[0], params.k, "fixed")
        score_weight = jnp.float32(0.0)
    certify = dict(
        trace_steps=config.trace_steps,
        dense_samples=config.dense_samples,
        window=config.window,
    )
    lazy = config.method == "lazy-prm"
    if lazy:
        nbr, _ = roadmap.select_neighbors(
            cand, cand_dist, h, k_node, config.k_max, score_weight
        )
        weight = _lazy_weights(grid_map, xy, nbr, params.mu)
        edge_check = None
    elif config.select == "free":
        # Certify every candidate, then score only the free ones; weigh
        # only the picked ones.
        cand_free, cand_length, edge_check = roadmap.certify_table(
            grid_map,
            xy,
            cand,
            params.radius,
            buffer_size=_buffer_size(config, n * c),
            pair_capacity=pair_capacity(config),
            field=field,
            **certify,
        )
        free_dist = jnp.where(cand_free, cand_dist, jnp.inf)
        nbr, pick = roadmap.select_neighbors(
            cand, free_dist, h, k_node, config.k_max, score_weight
        )
        length = jnp.take_along_axis(cand_length, pick, axis=1)
        weight = roadmap.edge_weights(grid_map, xy, nbr, length, params.mu)
        weight = jnp.where(nbr < n, weight, jnp.inf)
    else:
        nbr, _ = roadmap.select_neighbors(
            cand, cand_dist, h, k_node, config.k_max, score_weight
        )
        weight, edge_check = roadmap.certify_edges(
            grid_map,
            xy,
            nbr,
            params.radius,
            params.mu,
            buffer_size=_buffer_size(config, n * config.k_max),
            field=field,
            **certify,
        )
    nbr = jnp.where(jnp.isfinite(weight), nbr, n)
    if not lazy:
        endpoints_ok = start_ok & goal_ok
        nbr, weight = _add_direct_edge(
            grid_map, xy, nbr, weight, endpoints_ok, params, config, field
        )

    h_search = h if astar else jnp.zeros_like(h)
    eta = params.eta if astar else jnp.float32(1.0)
    # The visiting order sets how many sweeps the relaxation needs. With
    # PRM's zero heuristic only nodes costlier than the goal are pruned, and
    # the costs below the goal's, which the path is read from, are exact in
    # any order. Visiting far from the goal first, as A*-PRM does, lets a
    # cost travel along many edges per sweep.
    if lazy:
        found, node_path, nbr, weight, lazy_done = _lazy_search(
            grid_map, xy, nbr, weight, params.radius, h, config, field
        )
        edge_check = _NoCheck()
    else:
        found = search.relax(
            nbr,
            weight,
            0,
            1,
            h_search,
            eta,
            max_sweeps=config.max_sweeps,
            priority=h,
        )
        node_path = search.extract_path(
            found.parent, 0, 1, config.path_capacity
        )
        lazy_done = jnp.array(True)
    cost = found.cost[1]
    # A lazy search leaves edges unchecked: no record of their certificate.
    certified = (
        dict(
            radius=jnp.asarray(params.radius, jnp.float32),
            mu=jnp.asarray(params.mu, jnp.float32),
            map_key=map_fingerprint(grid_map),
        )
        if not lazy
        else {}
    )
    kept = (
        roadmap.Roadmap(
            xy, valid, nbr, weight, k_node, found.cost, found.parent,
            jnp.int32(0), **certified,
        )
        if config.keep_roadmap
        else None
    )  # fmt: skip
    return _finish_plan(
        grid_map, xy, valid, nbr, weight, node_path, found, cost, h_search,
        eta, start_ok, goal_ok, params, config,
        edge_overflow=edge_check.overflow, knn_overflow=knn_inexact > 0,
        search_done=lazy_done, kept_roadmap=kept, field=field,
    )  # fmt: skip


# Sphere-tracing steps and dense samples of the direct start-goal check: a
# single segment, so it can afford many more than a roadmap edge.
DIRECT_TRACE_STEPS = 64
DIRECT_SAMPLES = 256


def _add_direct_edge(grid_map, xy, nbr, weight, ok, params, config, field):
    """Adds the straight start-goal edge to the roadmap when certified.

    A sparse nearest-neighbour roadmap can leave start and goal in two
    components even where the straight line between them is free (on an
    empty map, for instance); the direct edge closes that gap. It takes an
    empty slot of the start's row (else its last slot) and is weighed as
    every edge (length times 1 + mu * clearance potential).

    Returns:
      (nbr, weight), both [N, K].
    """
    n, k = nbr.shape
    check = certify_segments(
        grid_map,
        xy[:1],
        xy[1:2],
        params.radius,
        trace_steps=DIRECT_TRACE_STEPS,
        dense_samples=DIRECT_SAMPLES,
        buffer_size=1,
        window=config.window,
        active=ok[None],
        field=field,
    )
    length = roadmap.segment_length(xy[0], xy[1])
    row = nbr[0]
    empty = row == n
    slot = jnp.where(jnp.any(empty), jnp.argmax(empty), k - 1)
    add = (
        check.free[0]
        & ~jnp.any(row == 1)
        & (length > 1e-3 * grid_map.resolution)
    )
    # Weighed from the two end nodes alone (the same arithmetic as for
    # every other edge, without the potential at all N nodes).
    new_weight = roadmap.slot_weights(
        grid_map, xy[:2], jnp.int32(0), jnp.int32(1), length, params.mu
    )
    nbr = nbr.at[0, slot].set(jnp.where(add, 1, row[slot]))
    weight = weight.at[0, slot].set(jnp.where(add, new_weight, weight[0, slot]))
    return nbr, weight


def _finish_plan(
    grid_map,
    xy,
    valid,
    nbr,
    weight,
    node_path,
    found,
    cost,
    h_search,
    eta,
    start_ok,
    goal_ok,
    params,
    config,
    *,
    edge_overflow,
    knn_overflow=False,
    search_done=True,
    kept_roadmap=None,
    field=None,
) -> PlanResult:
    """From a searched roadmap to a `PlanResult` (also used by replanning).

    Extracts nothing itself: `node_path` is the extracted node path from
    start to goal and `cost` the goal's search cost. Shortcuts, smooths,
    certifies and measures the path and sets the status bits.
    """
    # An array, not a Python bool: ~True is -2, which would set the bit.
    search_done = jnp.asarray(search_done, bool)
    reached = start_ok & goal_ok & jnp.isfinite(cost) & search_done
    raw_points = xy[node_path.nodes]
    raw_count = jnp.where(reached, node_path.count, 0)
    has_path = reached & (raw_count >= 2)

    short_points, short_count = shortcut_path(
        grid_map, raw_points, raw_count, params.radius, config, field=field
    )
    raw_length = metrics.path_length(raw_points, raw_count)
    shortcut_length = metrics.path_length(short_points, short_count)
    final_points, final_count, smoothed, tried, cost_before, cost_after = (
        _smooth_stage(
            grid_map,
            short_points,
            short_count,
            raw_length,
            params,
            config,
            field,
        )
    )
    length = metrics.path_length(final_points, final_count)
    smooth = metrics.smoothness(final_points, final_count)
    raw_smooth = metrics.smoothness(raw_points, raw_count)
    clearance = metrics.min_clearance(
        grid_map, final_points, final_count, window=config.window, field=field
    )
    curvature = metrics.max_curvature(final_points, final_count)
    finite = (
        jnp.isfinite(length)
        & jnp.isfinite(smooth)
        & jnp.all(jnp.isfinite(final_points))
    )
    success = has_path & finite

    g = found.cost
    c_star = jnp.where(reached, cost, jnp.inf)
    expanded = jnp.sum(valid & (g + eta * h_search < c_star), dtype=jnp.int32)
    expanded = expanded + reached.astype(jnp.int32)  # the goal itself
    n_valid = jnp.sum(valid, dtype=jnp.int32)

    bits = jnp.uint16(0)

    def flag(bits, pred, bit):
        return bits | jnp.where(pred, jnp.uint16(bit), jnp.uint16(0))

    bits = flag(bits, ~start_ok, Status.INVALID_START)
    bits = flag(bits, ~goal_ok, Status.INVALID_GOAL)
    bits = flag(bits, start_ok & goal_ok & ~reached, Status.NO_PATH)
    bits = flag(bits, knn_overflow, Status.KNN_OVERFLOW)
    bits = flag(bits, ~found.converged | ~search_done, Status.NOT_CONVERGED)
    bits = flag(bits, has_path & ~finite, Status.NONFINITE)
    bits = flag(bits, edge_overflow, Status.EDGE_BUFFER_OVERFLOW)
    bits = flag(bits, node_path.overflow & reached, Status.PATH_OVERFLOW)
    bits = flag(bits, has_path & tried & ~smoothed, Status.SMOOTHING_FALLBACK)

    def when_success(x, fallback):
        return jnp.where(success, x, fallback)

    return PlanResult(
        success=success,
        status=bits,
        cost=cost,
        raw_length=when_success(raw_length, jnp.inf),
        length=when_success(length, jnp.inf),
        shortcut_length=when_success(shortcut_length, jnp.inf),
        smoothness=when_success(smooth, 0.0),
        raw_smoothness=when_success(raw_smooth, 0.0),
        min_clearance=when_success(clearance, 0.0),
        max_curvature=when_success(curvature, 0.0),
        clearance_ok=success & (clearance >= 0.5),
        curvature_ok=success & (curvature < 0.3),
        cost_before=when_success(cost_before, jnp.inf),
        cost_after=when_success(cost_after, jnp.inf),
        smoothed=success & smoothed,
        explored_nodes=n_valid + expanded,
        expanded_nodes=expanded,
        sweeps=found.sweeps,
        valid_nodes=n_valid,
        valid_edges=roadmap.count_undirected(nbr, weight),
        raw_path=raw_points,
        raw_count=jnp.where(success, raw_count, 0),
        path=final_points,
        path_count=jnp.where(success, final_count, 0),
        roadmap=kept_roadmap,
    )


def _plan_vmapped(keys, grid_maps, starts, goals, params, config, map_axis):
    """vmap of `_plan_one`, `config.batch_chunk` problems at a time."""
    return sharding.vmap_in_chunks(
        lambda k, m, s, g, p: _plan_one(k, m, s, g, p, config),
        (keys, grid_maps, starts, goals, params),
        (0, map_axis, 0, 0, 0),
        config.batch_chunk,
    )


def plan_function(compiler_options: xla_options.OptionPairs = ()):
    """The jit-compiled batched planner built with these XLA options."""
    return xla_options.jit_with(
        _plan_vmapped, ("config", "map_axis"), compiler_options
    )


_plan_jit = plan_function(())


# ----------------------------------------------------------------------------
# Host side: validation and defaults, before anything is traced.


def _as_points(name: str, value, batch: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if batch is None:
        if arr.shape != (2,):
            raise ValueError(f"{name} must be (x, y), got shape {arr.shape}")
    elif arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape [B, 2], got {arr.shape}")
    return arr


def _param_array(name: str, value, batch: int, dtype) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.broadcast_to(arr, (batch,))
    if arr.shape != (batch,):
        raise ValueError(
            f"{name} must be a scalar or have shape [{batch}], got {arr.shape}"
        )
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(
        arr.dtype, np.complexfloating
    ):
        raise ValueError(f"{name} must be numeric, got dtype {arr.dtype}")
    return arr.astype(dtype)


def _check_range(name, arr, lo=None, hi=None, lo_open=False):
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={_show(arr)} must be finite")
    with np.errstate(over="ignore"):
        single = np.asarray(arr, np.float32)
    if not np.all(np.isfinite(single)):
        raise ValueError(
            f"{name}={_show(arr[~np.isfinite(single)])} must be finite in "
            "float32 (magnitude below 3.4e38), the precision it is planned in"
        )
    if lo is not None:
        bad = arr <= lo if lo_open else arr < lo
        if np.any(bad):
            op = ">" if lo_open else ">="
            raise ValueError(f"{name}={_show(arr[bad])} must be {op} {lo}")
    if hi is not None and np.any(arr > hi):
        raise ValueError(f"{name}={_show(arr[arr > hi])} must be <= {hi}")


def _show(arr) -> str:
    flat = np.asarray(arr).reshape(-1)
    if flat.size == 1:
        return repr(flat[0].item())
    return repr(flat[:4].tolist()) + ("..." if flat.size > 4 else "")


def default_cell_size(
    config: PlannerConfig,
    extent: np.ndarray,
    corridor_fraction,
    corridor_width,
    straight: np.ndarray,
) -> np.ndarray:
    """Finest grid-hash cell side (metres) for the densest sampled region.

    Sized so a cell of the densest region expects a third of
    `cell_capacity` nodes; coarser levels serve sparser regions.

    Args:
      config: static configuration.
      extent: [B, 2] map width and height, metres.
      corridor_fraction: [B] corridor share (0 for PRM).
      corridor_width: [B] corridor width, metres.
      straight: [B] start-goal distance, metres.

    Returns:
      [B] float32 cell sides, metres.
    """
    n = config.n_nodes
    area = np.maximum(extent[:, 0] * extent[:, 1], 1e-12)
    frac = corridor_fraction if config.method == "astar-prm" else 0.0
    density = (1.0 - frac) * n / area + frac * n / np.maximum(
        straight * corridor_width, 1e-12
    )
    per_cell = config.cell_capacity / 3.0
    return np.sqrt(per_cell / np.maximum(density, 1e-12)).astype(np.float32)


def _host_clearance(occ, res, origin, xy, reach_cells) -> np.ndarray:
    """Exact distance (metres) from points to obstacles within a reach.

    Distances beyond `reach_cells` cells are reported as that reach.
    """
    h, w = occ.shape
    out = np.empty(len(xy))
    # Outside the map is an obstacle, so no point of it is farther than
    # max(h, w) cells from one: a larger window would only cost memory.
    reach_cells = min(reach_cells, max(h, w) + 1)
    r = int(math.ceil(reach_cells)) + 1
    for i, (x, y) in enumerate(xy):
        col = (x - origin[0]) / res - 0.5
        row = h - 0.5 - (y - origin[1]) / res
        if not (-0.5 < col < w - 0.5 and -0.5 < row < h - 0.5):
            out[i] = 0.0
            continue
        c0, r0 = int(round(col)), int(round(row))
        rows = np.arange(r0 - r, r0 + r + 1)
        cols = np.arange(c0 - r, c0 + r + 1)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        blocked = ~inside
        blocked[inside] = occ[rr[inside], cc[inside]]
        if not blocked.any():
            out[i] = reach_cells * res
            continue
        gx = np.maximum(np.abs(col - cc[blocked]) - 0.5, 0.0)
        gy = np.maximum(np.abs(row - rr[blocked]) - 0.5, 0.0)
        out[i] = min(np.sqrt(gx * gx + gy * gy).min(), reach_cells) * res
    return out


def _normalise_keys(keys, batch: int):
    keys = jnp.asarray(keys) if not isinstance(keys, jax.Array) else keys
    if jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        if keys.shape != (batch,):
            raise ValueError(
                f"keys must have shape [{batch}], got {keys.shape}"
            )
        return keys
    if keys.shape != (batch, 2) or keys.dtype != jnp.uint32:
        raise ValueError(
            f"keys must be {batch} typed PRNG keys or a uint32 [{batch}, 2] "
            f"array, got {keys.dtype} {keys.shape}"
        )
    return jax.random.wrap_key_data(keys)


def _prepare_maps(grid_maps, batch: int):
    """Returns (GridMap, map_axis, sizes) for one map, a stack, or a list.

    sizes: [B, 2] float32 (width, height) in cells of each problem's own
    map: a listed map's size before `stack_maps` padded it.
    """
    if isinstance(grid_maps, GridMap):
        h, w = grid_maps.shape
        sizes = np.broadcast_to(np.float32([w, h]), (batch, 2))
        if grid_maps.batch_shape == ():
            return grid_maps, None, sizes
        if grid_maps.batch_shape != (batch,):
            raise ValueError(
                f"stacked maps have batch shape {grid_maps.batch_shape}, but "
                f"there are {batch} problems"
            )
        return grid_maps, 0, sizes
    if isinstance(grid_maps, Sequence) and all(
        isinstance(m, GridMap) for m in grid_maps
    ):
        if len(grid_maps) != batch:
            raise ValueError(
                f"{len(grid_maps)} maps given for {batch} problems"
            )
        sizes = np.float32([m.shape[::-1] for m in grid_maps])
        return stack_maps(grid_maps), 0, sizes
    raise ValueError(
        "grid_maps must be a GridMap, a stacked GridMap or a list of GridMaps"
    )


def _map_views(grid_map: GridMap, map_axis, batch: int, sizes=None):
    """Host copies: per-problem (occupancy, resolution, origin).

    sizes: optional [B, 2] (width, height) in cells of each problem's own
    map; a padded map's view is cropped to it (padding is at the top and
    right).
    """
    occ = np.asarray(grid_map.occupancy)
    res = np.asarray(grid_map.resolution, np.float64)
    origin = np.asarray(grid_map.origin, np.float64)
    if map_axis is None:
        return [(occ, float(res), origin)] * batch
    views = []
    for i in range(batch):
        own = occ[i]
        if sizes is not None:
            w, h = (int(v) for v in sizes[i])
            own = own[own.shape[0] - h :, :w]
        views.append((own, float(res[i]), origin[i]))
    return views


def prepare_batch(
    grid_maps,
    starts,
    goals,
    keys,
    config: PlannerConfig,
    *,
    k=None,
    radius=0.5,
    eta=1.0,
    mu=0.0,
    corridor_fraction=0.7,
    corridor_width=None,
    score_weight=0.5,
    cell_size=None,
    smoothing_weights=None,
    mesh=None,
):
    """Validates a batch on the host and builds the traced inputs.

    `mesh` (as `plan_batch` takes it) sets the memory the guard counts.

    Returns:
      (keys, grid_map, map_axis, starts, goals, PlanParams, views) where
      views are host copies of each problem's map (for start/goal checks).

    Raises:
      ValueError: naming the parameter for shapes that disagree or any
        invalid parameter value, and with jax_enable_x64 on.
    """
    if not isinstance(config, PlannerConfig):
        raise ValueError("config must be a PlannerConfig")
    if jax.config.jax_enable_x64:
        raise ValueError(
            "the planner computes in float32 and does not run with "
            "jax_enable_x64 on; plan outside jax.enable_x64(True) or with "
            "jax.config.update('jax_enable_x64', False)"
        )
    xla_options.check_accepted(config.compiler_options)
    starts = _as_points("starts", starts, batch=-1)
    goals = _as_points("goals", goals, batch=-1)
    batch = starts.shape[0]
    if batch < 1:
        raise ValueError("plan_batch needs at least one problem")
    if goals.shape != starts.shape:
        raise ValueError(
            f"goals shape {goals.shape} does not match starts shape "
            f"{starts.shape}"
        )
    keys = _normalise_keys(keys, batch)
    grid_map, map_axis, sizes = _prepare_maps(grid_maps, batch)
    views = _map_views(grid_map, map_axis, batch, sizes)

    k = config.k_max if k is None else k
    k_arr = np.asarray(k)
    if not (
        np.issubdtype(k_arr.dtype, np.integer)
        or (
            np.issubdtype(k_arr.dtype, np.floating)
            and np.all(np.isfinite(k_arr))
            and np.all(k_arr == np.round(k_arr))
        )
    ):
        raise ValueError(f"k={_show(k_arr)} must be an integer")
    k_arr = _param_array("k", k_arr, batch, np.int64)
    _check_range("k", k_arr, lo=1, hi=config.k_max)
    if np.any(k_arr > config.k_max):
        raise ValueError(f"k must be <= k_max={config.k_max}")
    radius = _param_array("radius", radius, batch, np.float64)
    _check_range("radius", radius, lo=0.0)
    eta = _param_array("eta", eta, batch, np.float64)
    _check_range("eta", eta, lo=1.0)
    mu = _param_array("mu", mu, batch, np.float64)
    _check_range("mu", mu, lo=0.0)
    frac = _param_array("corridor_fraction", corridor_fraction, batch, float)
    _check_range("corridor_fraction", frac, lo=0.0, hi=1.0)
    straight = np.linalg.norm(goals - starts, axis=1)
    # A non-finite endpoint is flagged in the plan; its defaults stay finite.
    straight = np.where(np.isfinite(straight), straight, 0.0)
    if corridor_width is None:
        width = np.maximum(0.25 * straight, 1e-6)
    else:
        width = _param_array("corridor_width", corridor_width, batch, float)
        _check_range("corridor_width", width, lo=0.0, lo_open=True)
    sw = _param_array("score_weight", score_weight, batch, float)
    _check_range("score_weight", sw, lo=0.0)
    extent = sizes * np.array([res for _, res, _ in views])[:, None]
    if cell_size is None:
        cell = default_cell_size(config, extent, frac, width, straight)
    else:
        cell = _param_array("cell_size", cell_size, batch, float)
        _check_range("cell_size", cell, lo=0.0, lo_open=True)
    if smoothing_weights is None:
        smoothing_weights = smoothing.DEFAULT_WEIGHTS
    if not hasattr(smoothing_weights, "__len__") or (
        len(smoothing_weights) != 3
    ):
        raise ValueError(
            "smoothing_weights must be (length, safety, curvature), got "
            f"{smoothing_weights!r}"
        )
    weights = []
    for name, value in zip(
        smoothing.SmoothingWeights._fields, smoothing_weights, strict=True
    ):
        arr = _param_array(f"smoothing_weights.{name}", value, batch, float)
        _check_range(f"smoothing_weights.{name}", arr, lo=0.0)
        weights.append(np.asarray(arr, np.float32))
    resources.check_batch_memory(config, batch, grid_map, mesh)
    # numpy arrays, not jax ones: an eager conversion per parameter would
    # cost more host time than the jitted call's own transfer.
    params = PlanParams(
        k=np.asarray(k_arr, np.int32),
        radius=np.asarray(radius, np.float32),
        eta=np.asarray(eta, np.float32),
        mu=np.asarray(mu, np.float32),
        corridor_fraction=np.asarray(frac, np.float32),
        corridor_width=np.asarray(width, np.float32),
        score_weight=np.asarray(sw, np.float32),
        cell_size=np.asarray(cell, np.float32),
        weights=smoothing.SmoothingWeights(*weights),
        map_size=np.array(sizes, np.float32),
    )
    return (
        keys,
        grid_map,
        map_axis,
        np.asarray(starts, np.float32),
        np.asarray(goals, np.float32),
        params,
        views,
    )


def plan_batch(
    grid_maps,
    starts,
    goals,
    keys,
    config: PlannerConfig,
    *,
    k=None,
    radius=0.5,
    eta=1.0,
    mu=0.0,
    corridor_fraction=0.7,
    corridor_width=None,
    score_weight=0.5,
    cell_size=None,
    smoothing_weights=None,
    mesh=None,
    keep_roadmap: bool | None = None,
) -> PlanResult:
    """Plans B problems in one compiled call.

    Args:
      grid_maps: one `GridMap` shared by all problems, a stacked `GridMap`
        with leading axis B, or a list of B maps (padded and stacked;
        each problem samples and checks its endpoints in its own map's
        extent, so it plans as it would alone).
      starts: [B, 2] world metres.
      goals: [B, 2] world metres.
      keys: [B] typed PRNG keys (`jax.random.split(key, B)`) or uint32
        [B, 2].
      config: static `PlannerConfig`.
      k: neighbours per node, <= config.k_max (default k_max).
      radius: robot radius (plus margin), metres, >= 0.
      eta: heuristic weight >= 1 (1: optimal on the roadmap).
      mu: clearance potential weight >= 0 (Eq. 2, last line).
      corridor_fraction: share of nodes sampled in the start-goal corridor
        (A*-PRM; the paper's ~0.7).
      corridor_width: full corridor width, metres (default a quarter of the
        start-goal distance).
      score_weight: weight of |h(v) - h_u| in Eq. 1 (paper: 0.5).
      cell_size: finest grid-hash cell side, metres (default: from the
        sampling density).
      smoothing_weights: (w1, w2, w3) of Eq. 2 for the smoother (default
        `smoothing.DEFAULT_WEIGHTS`), each >= 0.
      Each keyword parameter above is a scalar or a length-B array; all
        traced.
      mesh: where to run: None (every device of this process), a 1-D
        `jax.sharding.Mesh` or a list of devices. With several devices the
        batch is split over them (`jaxprm.sharding`; padded to a multiple
        of the device count, the padding dropped) and the map replicated;
        the results are bit-identical to those of one device.
      keep_roadmap: True or False sets `config.keep_roadmap` for this call
        (static: the compile of the config with that value).

    Returns:
      `PlanResult` with a leading axis B. A problem whose start or goal is
      invalid gets success False and its status bits; the rest of the batch
      is unaffected.

    Raises:
      ValueError: for shapes that disagree or invalid parameter values.
    """
    config = _with_keep_roadmap(config, keep_roadmap)
    keys, grid_map, map_axis, s, g, params, _ = prepare_batch(
        grid_maps,
        starts,
        goals,
        keys,
        config,
        k=k,
        radius=radius,
        eta=eta,
        mu=mu,
        corridor_fraction=corridor_fraction,
        corridor_width=corridor_width,
        score_weight=score_weight,
        cell_size=cell_size,
        smoothing_weights=smoothing_weights,
        mesh=mesh,
    )
    return _run_batch(keys, grid_map, s, g, params, config, map_axis, mesh)


def _with_keep_roadmap(config: PlannerConfig, keep_roadmap) -> PlannerConfig:
    """`config` with `keep_roadmap` set where it is given (True or False)."""
    if keep_roadmap is None:
        return config
    # The config's own check rejects a value that is not a bool.
    return dataclasses.replace(config, keep_roadmap=keep_roadmap)


def _run_batch(keys, grid_map, starts, goals, params, config, map_axis, mesh):
    """Runs prepared inputs on one device or sharded over a mesh."""
    mesh = sharding.as_mesh(mesh)
    if mesh.size == 1:
        with jax.default_device(mesh.devices.flat[0]):
            return plan_function(config.compiler_options)(
                keys, grid_map, starts, goals, params, config, map_axis
            )
    batch = starts.shape[0]
    size = sharding.padded_size(batch, mesh.size)
    inputs = sharding.pad_batch((keys, starts, goals, params), batch, size)
    if map_axis is not None:
        grid_map = sharding.pad_batch(grid_map, batch, size)
    keys, starts, goals, params = sharding.place(inputs, mesh, split=True)
    grid_map = sharding.place(grid_map, mesh, split=map_axis is not None)
    run = sharding.sharded_batch_function(
        _plan_vmapped,
        mesh,
        map_axis,
        (config, map_axis),
        config.compiler_options,
    )
    out = run(keys, grid_map, starts, goals, params)
    return sharding.unpad_batch(out, batch)


def single_key(key) -> jax.Array:
    """`key` as one PRNG key (typed, or uint32 [2]) for a one-problem call.

    Raises:
      ValueError: for a batch of keys or anything that is not a key.
    """
    if not isinstance(key, jax.Array):
        try:
            key = jnp.asarray(key)
        except TypeError:
            raise ValueError(
                f"key={key!r:.40} must be a typed PRNG key "
                "(jax.random.key) or a uint32 [2] array"
            ) from None
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if key.shape != ():
            raise ValueError(f"key must be a single key, got {key.shape}")
    elif key.shape != (2,) or key.dtype != jnp.uint32:
        raise ValueError("key must be a typed PRNG key or a uint32 [2] array")
    return key


def _xy(p) -> str:
    """(x, y) as plain floats, for messages."""
    return "(" + ", ".join(f"{float(v):g}" for v in p) + ")"


@functools.partial(jax.jit, static_argnames="window")
def _certified_endpoint(grid_map: GridMap, xy, radius, window: int):
    """(certified free, certified clearance in metres) of one [2] point."""
    bound = collision.clearance_lower_bound(grid_map, xy, window)
    return collision.points_free(grid_map, xy, radius, window), bound


def _check_endpoint(name, xy, occ, res, origin, radius, grid_map, window):
    """Raises ValueError unless the point is on the map, farther than the
    radius from every obstacle, and certified so by the planner's check."""
    h, w = occ.shape
    x, y = xy
    lo = origin
    hi = origin + np.array([w, h]) * res
    if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]):
        raise ValueError(
            f"{name}=({x:g}, {y:g}) is off the map, which spans x in "
            f"[{lo[0]:g}, {hi[0]:g}] and y in [{lo[1]:g}, {hi[1]:g}]"
        )
    d = _host_clearance(occ, res, origin, np.array([xy]), radius / res + 2)[0]
    if d <= radius:
        where = (
            "inside an obstacle"
            if d == 0
            else (f"{d:.3g} m from an obstacle, within the radius {radius:g} m")
        )
        raise ValueError(f"{name}=({x:g}, {y:g}) is {where}")
    free, bound = _certified_endpoint(
        grid_map, np.asarray(xy, np.float32), np.float32(radius), window
    )
    if not bool(free):
        raise ValueError(
            f"{name}=({x:g}, {y:g}) is {d:.3g} m from an obstacle, but the "
            f"collision certificate proves only {float(bound):.3g} m there, "
            f"not more than the radius {radius:g} m; farther than "
            f"PlannerConfig.window ({window} cell{'s' * (window != 1)}) from "
            "obstacles its bound may fall short by up to 1.63 cells: move "
            "the point or raise window"
        )


def plan(
    grid_map: GridMap,
    start,
    goal,
    key,
    config: PlannerConfig | None = None,
    *,
    k=None,
    radius=0.5,
    eta=1.0,
    mu=0.0,
    corridor_fraction=0.7,
    corridor_width=None,
    score_weight=0.5,
    cell_size=None,
    smoothing_weights=None,
    keep_roadmap: bool | None = None,
) -> PlanResult:
    """Plans one problem.

    Args:
      grid_map: a single `GridMap`.
      start: (x, y) world metres.
      goal: (x, y) world metres.
      key: a PRNG key (typed or uint32 [2]); no default.
      config: static `PlannerConfig` (default `PlannerConfig()`).
      k, radius, eta, mu, corridor_fraction, corridor_width, score_weight,
        cell_size, smoothing_weights: scalars, as in `plan_batch`.
      keep_roadmap: True or False sets `config.keep_roadmap` (as in
        `plan_batch`): with True, `result.roadmap` is the roadmap.

    Returns:
      An unbatched `PlanResult`.

    Raises:
      ValueError: for a start or goal off the map, inside an obstacle or
        within the radius of one, start equal to goal, NaN coordinates, or
        any invalid parameter; raised before anything is traced.

    Examples:
      >>> import jax, numpy as np
      >>> m = GridMap.from_occupancy(np.zeros((20, 20), bool))
      >>> cfg = PlannerConfig(n_nodes=64, k_max=8)
      >>> r = plan(m, (2.0, 2.0), (18.0, 17.0), jax.random.key(0), cfg)
      >>> bool(r.success)
      True
    """
    config = PlannerConfig() if config is None else config
    config = _with_keep_roadmap(config, keep_roadmap)
    check_single_map(grid_map, "plan", "plan_batch takes a batch")
    start = _as_points("start", start, None)
    goal = _as_points("goal", goal, None)
    for name, p in (("start", start), ("goal", goal)):
        if not np.all(np.isfinite(p)):
            raise ValueError(f"{name}={_xy(p)} must be finite")
    if np.array_equal(start, goal):
        raise ValueError(f"start equals goal: {_xy(start)}")
    tiny = MIN_SEPARATION_CELLS * float(np.asarray(grid_map.resolution))
    if np.linalg.norm(start - goal) < tiny:
        raise ValueError(
            f"start {_xy(start)} and goal {_xy(goal)} are closer than "
            f"{MIN_SEPARATION_CELLS} cell ({tiny:g} m); they count as equal"
        )
    keys = single_key(key)[None]
    for name, value in (
        ("radius", radius),
        ("eta", eta),
        ("mu", mu),
        ("corridor_fraction", corridor_fraction),
        ("score_weight", score_weight),
        ("k", k),
        ("corridor_width", corridor_width),
        ("cell_size", cell_size),
    ):
        if value is not None and np.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar for plan")
    keys_b, gm, map_axis, s, g, params, views = prepare_batch(
        grid_map,
        start[None],
        goal[None],
        keys,
        config,
        k=k,
        radius=radius,
        eta=eta,
        mu=mu,
        corridor_fraction=corridor_fraction,
        corridor_width=corridor_width,
        score_weight=score_weight,
        cell_size=cell_size,
        smoothing_weights=smoothing_weights,
    )
    occ, res, origin = views[0]
    r = float(np.asarray(params.radius)[0])
    for name, xy in (("start", start), ("goal", goal)):
        _check_endpoint(name, xy, occ, res, origin, r, gm, config.window)
    run = plan_function(config.compiler_options)
    batched = run(keys_b, gm, s, g, params, config, map_axis)
    return jax.tree.map(lambda x: x[0], batched)
