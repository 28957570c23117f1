"""Property-based fuzzing of the planner against independent oracles.

Hypothesis draws whole corpora (64 maps of eight kinds: empty, random
rectangles, noise, mazes, one-cell passages, almost full, border-hugging
routes and tiny maps down to 1 x 1, at random resolutions and origins),
and numpy, seeded by hypothesis, draws the problems on them: start/goal
pairs (some off the map, in or near obstacles, equal, nearly equal or just
clear of an obstacle), radii, k, eta, mu, corridor share and keys. Each
corpus is one `plan_batch` call of B problems with one static
configuration, so the suite compiles the planner once.

Every problem is checked on the host against `oracle.ExactOracle` (exact
point/segment-to-square distances) and a grid search over sub-cells that
over-approximates the free space; see `check_batch` for the properties.
The profile is chosen by JAXPRM_FUZZ: "ci" (default: 3 corpora of 1024
problems) or "nightly" (40 corpora of 2048); JAXPRM_FUZZ_EXAMPLES overrides
the number of corpora. The corpora are the same in every run unless
JAXPRM_FUZZ_SEED (an int) is set: then hypothesis draws them from that
seed, so each seed gives new corpora and the same seed the same ones.
JAXPRM_FUZZ_SMOOTHING picks the corpora's smoother: "gradient" (default),
"bspline" or "none".
"""

from __future__ import annotations

import dataclasses
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fuzz_maps import (
    KINDS,
    MapSpec,
    build_problems,
    make_occupancy,
    occupancy_text,
    pad_to,
)
from helpers import TOLERANCE, room_map
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st
from oracle import ExactOracle, free_space_bound, may_connect
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

import jaxprm
from jaxprm import PlannerConfig, Status, planner
from jaxprm.planner import MIN_SEPARATION_CELLS

PROFILES = {
    # examples x batch problems per run
    "ci": dict(examples=3, batch=1024),
    "nightly": dict(examples=40, batch=2048),
}
PROFILE = PROFILES[os.environ.get("JAXPRM_FUZZ", "ci")]
EXAMPLES = int(os.environ.get("JAXPRM_FUZZ_EXAMPLES", PROFILE["examples"]))
SEED = os.environ.get("JAXPRM_FUZZ_SEED")
SEED = None if SEED is None else int(SEED)
SMOOTHING = os.environ.get("JAXPRM_FUZZ_SMOOTHING", "gradient")
BATCH = PROFILE["batch"]
N_MAPS = 64
SIDE = 32  # every map is padded to SIDE x SIDE cells
SUB = 8  # sub-cells per cell side of the grid-search oracle
RTOL = TOLERANCE[np.float32]

CONFIG = PlannerConfig(
    n_nodes=128,
    k_max=8,
    path_capacity=64,
    smoothing=SMOOTHING,
    num_waypoints=32,
    smoothing_steps=30,
    keep_roadmap=True,
)
# Bits that explain a failure other than a disconnected roadmap.
EXPLAINED = (
    Status.INVALID_START
    | Status.INVALID_GOAL
    | Status.NONFINITE
    | Status.PATH_OVERFLOW
    | Status.NOT_CONVERGED
)
# Metrics that are inf exactly when a plan fails (documented).
INF_WHEN_FAILED = (
    "cost",
    "raw_length",
    "length",
    "shortcut_length",
    "cost_before",
    "cost_after",
)
RESOLUTIONS = (0.05, 0.25, 0.5, 1.0, 2.0, 100.0)


@st.composite
def map_spec(draw, kind, index, seed):
    low = 1 if kind == "tiny" else 6
    # Drawn as a shortfall, so hypothesis's simplest example is full-size.
    short = st.integers(0, SIDE - low)
    return MapSpec(
        kind=kind,
        h=SIDE - draw(short),
        w=SIDE - draw(short),
        resolution=draw(st.sampled_from(RESOLUTIONS)),
        origin=(
            draw(st.integers(-10_000, 10_000)) / 8.0,
            draw(st.integers(-10_000, 10_000)) / 8.0,
        ),
        seed=seed * N_MAPS + index,
        param=draw(st.floats(0.0, 1.0)),
    )


@st.composite
def corpus(draw):
    """N_MAPS map specs (every kind equally often) and a problem seed."""
    seed = draw(st.integers(0, 2**24))
    specs = [
        draw(map_spec(KINDS[i % len(KINDS)], i, seed)) for i in range(N_MAPS)
    ]
    return specs, seed


@dataclasses.dataclass
class Batch:
    specs: list
    occupancies: list
    oracles: list
    maps: jaxprm.GridMap  # stacked, one per problem
    problems: object
    keys: jax.Array
    seed: int


def build_batch(specs, seed, batch=BATCH) -> Batch:
    occupancies = [make_occupancy(s) for s in specs]
    grid_maps = [
        jaxprm.GridMap.from_occupancy(pad_to(occ, SIDE), s.resolution, s.origin)
        for occ, s in zip(occupancies, specs, strict=True)
    ]
    # The oracle sees the map's own cells and its float32 frame.
    oracles = [
        ExactOracle(occ, float(m.resolution), np.asarray(m.origin, np.float64))
        for occ, m in zip(occupancies, grid_maps, strict=True)
    ]
    rng = np.random.default_rng(seed)
    problems = build_problems(
        rng, occupancies, oracles, batch // len(specs), CONFIG.k_max
    )
    stacked = jaxprm.stack_maps(grid_maps)
    idx = jnp.asarray(problems.map_index)
    maps = jax.tree.map(lambda x: x[idx], stacked)
    keys = jax.random.split(jax.random.key(seed % 2**31), batch)
    return Batch(specs, occupancies, oracles, maps, problems, keys, seed)


def run_batch(b: Batch, **overrides):
    p = b.problems
    kwargs = dict(
        k=p.k,
        radius=p.radius,
        eta=p.eta,
        mu=p.mu,
        corridor_fraction=p.corridor_fraction,
    )
    kwargs.update(overrides)
    res = jaxprm.plan_batch(b.maps, p.start, p.goal, b.keys, CONFIG, **kwargs)
    return jax.device_get(res)


@functools.partial(jax.jit, static_argnames="config")
def _shortcuts(grid_maps, points, counts, radius, config):
    """The planner's own shortcut stage, rerun on returned raw paths."""
    return jax.vmap(
        lambda m, p, c, r: planner.shortcut_path(m, p, c, r, config)
    )(grid_maps, points, counts, radius)


def _length(pts) -> float:
    pts = np.asarray(pts, np.float64)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _undirected(rm, i):
    """The roadmap of problem i as a symmetric scipy matrix of weights."""
    nbr = np.asarray(rm.nbr[i])
    w = np.asarray(rm.weight[i], np.float64)
    n = nbr.shape[0]
    u, j = np.nonzero((nbr < n) & np.isfinite(w))
    v = nbr[u, j]
    mat = np.full((n, n), np.inf)
    np.minimum.at(mat, (u, v), w[u, j])
    np.minimum.at(mat, (v, u), w[u, j])
    fin = np.isfinite(mat)
    return coo_matrix((mat[fin], np.nonzero(fin)), shape=(n, n)).tocsr(), mat


def reproducer(b: Batch, i: int) -> str:
    """Everything needed to replan problem i alone."""
    p = b.problems
    m = int(p.map_index[i])
    spec = b.specs[m]
    key = np.asarray(jax.random.key_data(b.keys[i])).tolist()
    return (
        f"problem {i} ({p.kind[i]}) on map {m} {spec}:\n"
        f"{occupancy_text(b.occupancies[m])}\n"
        f"GridMap.from_occupancy(occ, {spec.resolution!r}, {spec.origin!r}); "
        f"start={p.start[i].tolist()} goal={p.goal[i].tolist()} "
        f"radius={float(p.radius[i])!r} k={int(p.k[i])} "
        f"eta={float(p.eta[i])!r} mu={float(p.mu[i])!r} "
        f"corridor_fraction={float(p.corridor_fraction[i])!r} "
        f"key_data={key} (uint32); config={CONFIG}"
    )


class _Later:
    """A reproducer, formatted only if a violation message uses it."""

    def __init__(self, b, i):
        self.b, self.i = b, i

    def __format__(self, spec):
        return "\n" + reproducer(self.b, self.i)


def check_batch(b: Batch, res) -> dict:
    """Checks every problem of a planned batch; returns counts.

    Raises:
      AssertionError: listing the first violations with reproducers.
    """
    bad, counts = violations(b, res)
    if bad:
        shown = "\n\n".join(bad[:8])
        raise AssertionError(f"{len(bad)} violations; first ones:\n{shown}")
    return counts


def violations(b: Batch, res, padding_exempt=()) -> tuple[list[str], dict]:
    """Checks every problem of a planned batch; returns (problems, counts).

    `padding_exempt` lists problems whose padded path arrays (not their
    waypoints or metrics) are not checked for finiteness.

    Properties, per problem i:
      * no NaN in any field; inf only in `INF_WHEN_FAILED`, and only for a
        failed plan; returned path arrays finite;
      * a truly invalid start or goal (exact clearance <= r, off the map,
        start == goal) is flagged; a flagged one is within the check's
        documented slack of invalid;
      * success: raw, shortcut and final paths start at S and end at G
        exactly, every segment has exact clearance > r, their lengths equal
        the reported ones and are at least |G - S|; the raw path uses only
        roadmap edges; its cost equals Dijkstra's on the roadmap (eta = 1)
        or is within eta of it; `min_clearance` is at most the exact
        clearance plus half its sample spacing;
      * failure: no waypoints, and either a flag explains it or the
        returned roadmap does not join S and G;
      * the grid search finds no free route => no success.
    Counts "easy" problems (`_easy`) and their failures for the caller.
    """
    p = b.problems
    bad = []
    counts = dict(
        success=0, failed=0, no_route=0, invalid=0, smoothed=0, easy=0
    )
    counts["easy_failed"] = 0
    success = np.asarray(res.success)
    status = np.asarray(res.status).astype(int)

    for name in res._fields:
        value = getattr(res, name)
        if value is None or name == "roadmap":
            continue
        arr = np.asarray(value)
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        if np.isnan(arr).any():
            bad.append(f"NaN in {name}")
        fin = np.isfinite(arr).reshape(len(success), -1).all(-1)
        allowed = ~success if name in INF_WHEN_FAILED else np.zeros_like(fin)
        if name in ("raw_path", "path"):
            allowed = allowed.copy()
            allowed[np.asarray(padding_exempt, int)] = True
        for i in np.nonzero(~fin & ~allowed)[0][:3]:
            bad.append(f"non-finite {name}[{i}]\n{reproducer(b, i)}")
    rm = res.roadmap
    nodes_ok = np.isfinite(np.asarray(rm.nodes)).reshape(len(success), -1)
    nodes_ok = nodes_ok.all(-1)
    nodes_ok[np.asarray(padding_exempt, int)] = True
    if not nodes_ok.all():
        bad.append(f"non-finite roadmap.nodes in {np.flatnonzero(~nodes_ok)}")

    # The whole batch (failures have count 0): one compile for all batches.
    short_pts, short_n = jax.device_get(
        _shortcuts(
            b.maps,
            jnp.asarray(res.raw_path),
            jnp.asarray(res.raw_count),
            jnp.asarray(p.radius),
            CONFIG,
        )
    )
    shortcut = {int(i): short_pts[i, : short_n[i]] for i in range(len(p.k))}

    bounds = {}
    for i in range(len(success)):
        m = int(p.map_index[i])
        oracle, occ = b.oracles[m], b.occupancies[m]
        s, g, r = p.start[i], p.goal[i], float(p.radius[i])
        res_m = oracle.res
        bits = int(status[i])
        where = _Later(b, i)
        # Endpoints closer than MIN_SEPARATION_CELLS count as equal; within
        # 0.1% of that distance float32 rounding may go either way.
        gap = np.linalg.norm(s.astype(np.float64) - g) / res_m
        same = gap < 0.999 * MIN_SEPARATION_CELLS
        maybe_same = gap < 1.001 * MIN_SEPARATION_CELLS
        s_ok = p.d_start[i] > r
        flagged_same = maybe_same and bool(bits & Status.INVALID_GOAL)
        g_ok = p.d_goal[i] > r and not (same or flagged_same)
        if not s_ok and not bits & Status.INVALID_START:
            bad.append(f"invalid start not flagged{where}")
        if not g_ok and not bits & Status.INVALID_GOAL:
            bad.append(f"invalid goal not flagged{where}")
        # The point check is exact up to 1e-3 cell below one cell of
        # clearance, else loose by at most 1.63 cells.
        slack = 1.1e-3 if r / res_m + 1.1e-3 < 1.0 else 1.63
        for flag, d in (
            (Status.INVALID_START, p.d_start[i]),
            (Status.INVALID_GOAL, p.d_goal[i]),
        ):
            if bits & flag and d > r + slack * res_m:
                if flag == Status.INVALID_GOAL and maybe_same:
                    continue
                bad.append(f"{flag.name} for a clear point (d={d}){where}")
        if not (s_ok and g_ok):
            counts["invalid"] += 1
        else:
            if m not in bounds:
                bounds[m] = free_space_bound(occ, SUB)
            route = may_connect(oracle, bounds[m], SUB, s, g, r)
            if not route:
                counts["no_route"] += 1
                if success[i]:
                    bad.append(f"FAKE PATH: no free route exists{where}")

        if _easy(b, i, bits):
            counts["easy"] += 1
            counts["easy_failed"] += not success[i]
        if not success[i]:
            counts["failed"] += 1
            if res.waypoints(i).shape != (0, 2) or res.path_count[i] != 0:
                bad.append(f"failed plan returns waypoints{where}")
            if not bits:
                bad.append(f"failed plan without status bits{where}")
            if bits & EXPLAINED:
                continue
            graph, _ = _undirected(rm, i)
            _, label = connected_components(graph, directed=False)
            if label[0] == label[1]:
                bad.append(f"roadmap joins S and G, no success{where}")
            continue

        counts["success"] += 1
        counts["smoothed"] += bool(res.smoothed[i])
        if bits & (EXPLAINED | Status.NO_PATH):
            bad.append(f"success with status {bits:#x}{where}")
        straight = float(np.linalg.norm(g.astype(np.float64) - s))
        raw = res.raw_waypoints(i)
        final = res.waypoints(i)
        paths = {
            "raw": (raw, res.raw_length[i]),
            "shortcut": (shortcut[i], res.shortcut_length[i]),
            "final": (final, res.length[i]),
        }
        segs_a, segs_b, owner = [], [], []
        for name, (pts, reported) in paths.items():
            if len(pts) < 2 or not np.isfinite(pts).all():
                bad.append(f"{name} path malformed: {pts}{where}")
                continue
            if not (np.array_equal(pts[0], s) and np.array_equal(pts[-1], g)):
                bad.append(f"{name} path misses S or G{where}")
            length = _length(pts)
            if not np.isclose(reported, length, rtol=RTOL, atol=0):
                bad.append(
                    f"{name} length {reported} != its path's {length}{where}"
                )
            if reported < straight * (1 - RTOL):
                bad.append(
                    f"{name} length {reported} < straight {straight}{where}"
                )
            segs_a.append(pts[:-1])
            segs_b.append(pts[1:])
            owner += [name] * (len(pts) - 1)
        cap = r + res_m
        d = oracle.segments(np.concatenate(segs_a), np.concatenate(segs_b), cap)
        for name in set(np.asarray(owner)[d <= r]):
            bad.append(f"COLLISION: {name} path within r{where}")
        # `metrics.min_clearance` bounds the clearance at 8 samples per
        # segment; between them it may be off by half their spacing.
        final_d = d[np.asarray(owner) == "final"].min()
        spacing = np.linalg.norm(np.diff(final, axis=0), axis=1).max() / 8
        capped = final_d >= cap * (1 - 1e-9)
        if not capped and res.min_clearance[i] > final_d + spacing / 2:
            bad.append(
                f"min_clearance {res.min_clearance[i]} above the true "
                f"{final_d} by more than half the sample spacing{where}"
            )
        if res.length[i] > res.raw_length[i] * (1 + RTOL):
            bad.append(f"final path longer than raw{where}")
        if res.smoothed[i]:
            if len(final) != CONFIG.num_waypoints:
                bad.append(f"smoothed path has {len(final)} points{where}")
        elif not np.array_equal(final, shortcut[i]):
            bad.append(f"unsmoothed final path is not the shortcut{where}")
        # The shortcut path keeps raw vertices, in order.
        on_raw = [np.flatnonzero((raw == q).all(1)) for q in shortcut[i]]
        if not all(len(x) for x in on_raw) or np.any(
            np.diff([x[0] for x in on_raw]) <= 0
        ):
            bad.append(f"shortcut vertices not raw ones in order{where}")
        # The raw path runs along roadmap edges.
        graph, mat = _undirected(rm, i)
        nodes = np.asarray(rm.nodes[i])
        ids = [np.flatnonzero((nodes == q).all(1)) for q in raw]
        if not all(len(x) for x in ids):
            bad.append(f"raw path vertex is not a roadmap node{where}")
        else:
            hops = [
                (x[0], y[0]) for x, y in zip(ids[:-1], ids[1:], strict=True)
            ]
            if not all(np.isfinite(mat[u, v]) for u, v in hops):
                bad.append(f"raw path leaves the roadmap{where}")
        best = dijkstra(graph, indices=0)[1]
        cost = float(res.cost[i])
        eta = float(p.eta[i])
        lo, hi = best * (1 - RTOL), eta * best * (1 + RTOL) + 1e-6
        if not lo <= cost <= hi:
            bad.append(f"cost {cost} outside [{best}, {eta} x]{where}")
        # With mu = 0 the cost is a length; with eta = 1 it is the raw
        # path's, with eta > 1 at least that (pruning may leave g(G) stale).
        raw_len = float(res.raw_length[i])
        if p.mu[i] == 0 and not (
            np.isclose(cost, raw_len, rtol=RTOL)
            or (eta > 1 and raw_len <= cost * (1 + RTOL))
        ):
            bad.append(f"cost {cost} != raw length {raw_len}{where}")

    return bad, counts


def _easy(b: Batch, i: int, bits: int) -> bool:
    """An empty map of at least 8 x 8 cells, k = k_max, endpoints clear by
    the point check's slack and at least 1e-3 cell apart, no overflow."""
    p = b.problems
    m = int(p.map_index[i])
    res_m, r = b.oracles[m].res, float(p.radius[i])
    slack = 0.05 if r / res_m + 1.1e-3 < 1.0 else 1.7
    apart = np.linalg.norm(p.goal[i] - p.start[i].astype(np.float64))
    return (
        b.specs[m].kind == "empty"
        and min(b.occupancies[m].shape) >= 8
        and p.k[i] == CONFIG.k_max
        and min(p.d_start[i], p.d_goal[i]) > r + slack * res_m
        and apart >= 1e-3 * res_m
        and not bits & Status.EDGE_BUFFER_OVERFLOW
    )


FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=SEED is None,
    deadline=None,
    database=None,
    phases=(Phase.explicit, Phase.generate),
    suppress_health_check=list(HealthCheck),
    print_blob=True,
)
SEEDED = (lambda test: test) if SEED is None else seed(SEED)


@FUZZ
@SEEDED
@given(corpus())
def test_fuzz_planner_against_oracles(data):
    specs, seed = data
    batch = build_batch(specs, seed)
    counts = check_batch(batch, run_batch(batch))
    # Corpora must exercise both outcomes and the smoother.
    assert counts["success"] >= BATCH // 8, counts
    assert counts["failed"] >= BATCH // 20, counts
    if SMOOTHING != "none":
        assert counts["smoothed"] >= counts["success"] // 4, counts
    # Plausible "no path": empty maps with clear endpoints are always solved
    # (the certified direct start-goal edge joins a split roadmap).
    assert counts["easy"] >= 8, counts
    assert counts["easy_failed"] == 0, counts


# ----------------------------------------------------------------------------
# Numerical edge cases, in the same compiled batch shape.


@dataclasses.dataclass
class Case:
    name: str
    occ: np.ndarray
    start: tuple
    goal: tuple
    radius: float
    # "mostly": most keys succeed (the sparse roadmap may miss a few);
    # "scale": the same outcome as the first "scale" case on most keys;
    # "invalid_start" / "invalid_goal": the flag on every key; "any": only
    # the universal properties.
    expect: str = "any"
    resolution: float = 1.0
    origin: tuple = (0.0, 0.0)
    width: float | None = None  # corridor_width (default: the planner's)


def _edge_cases() -> list[Case]:
    one_free = np.ones((5, 5), bool)
    one_free[2, 2] = False
    wall = np.zeros((12, 12), bool)
    wall[:, 6] = True
    wall[5, 6] = False  # a gap one cell wide
    maze = make_occupancy(MapSpec("maze", 21, 21, 1.0, (0, 0), 3, 0.0))
    empty = np.zeros((16, 16), bool)
    block = np.zeros((16, 16), bool)
    block[5:9, 6:10] = True
    row, column = np.zeros((1, 32), bool), np.zeros((32, 1), bool)
    cases = [
        Case(
            "1 x 1 map",
            np.zeros((1, 1), bool),
            (0.3, 0.3),
            (0.7, 0.65),
            0.1,
            "mostly",
        ),
        Case("one free cell", one_free, (2.3, 2.3), (2.7, 2.6), 0.1, "mostly"),
        Case("1 x 32 map", row, (0.5, 0.5), (31.5, 0.5), 0.25, width=0.4),
        Case("32 x 1 map", column, (0.5, 0.5), (0.5, 31.5), 0.25, width=0.4),
        Case("1 x 32, default corridor", row, (0.5, 0.5), (31.5, 0.5), 0.25),
        Case(
            "all obstacle",
            np.ones((6, 6), bool),
            (2.5, 2.5),
            (4.5, 4.5),
            0.1,
            "invalid_start",
        ),
        Case(
            "start equals goal",
            empty,
            (5.0, 5.0),
            (5.0, 5.0),
            0.3,
            "invalid_goal",
        ),
        Case(
            "goal 0.01 cell away", empty, (5.0, 5.0), (5.01, 5.0), 0.3, "mostly"
        ),
        Case(
            "goal 1e-4 cell away",
            empty,
            (5.0, 5.0),
            (5.0001, 5.0),
            0.3,
            "invalid_goal",
        ),
        Case(
            "start just clear of a wall", wall, (4.747, 3.0), (9.0, 9.0), 0.25
        ),
        Case(
            "one-cell gap, r = 0.25 cell",
            wall,
            (3.0, 6.5),
            (9.0, 6.5),
            0.25,
            "mostly",
        ),
        Case(
            "start on the map edge",
            empty,
            (0.0, 5.0),
            (8.0, 8.0),
            0.0,
            "invalid_start",
        ),
        Case(
            "start off the map",
            empty,
            (-1.0, 5.0),
            (8.0, 8.0),
            0.1,
            "invalid_start",
        ),
        Case(
            "NaN start", empty, (np.nan, 5.0), (8.0, 8.0), 0.1, "invalid_start"
        ),
        Case("inf goal", empty, (5.0, 5.0), (np.inf, 8.0), 0.1, "invalid_goal"),
        Case("point robot in a maze", maze, (1.5, 1.5), (19.5, 19.5), 0.0),
    ]
    # One geometry at scales from 1 mm to 1 km cells, far from the origin.
    for res, origin in (
        (1.0, (0.0, 0.0)),
        (0.05, (1e5, -1e5)),
        (1e-3, (0.0, 0.0)),
        (1e3, (-1e6, 0.0)),
    ):
        cases.append(
            Case(
                f"{res:g} m cells at {origin}",
                block,
                (origin[0] + 3 * res, origin[1] + 3 * res),
                (origin[0] + 13 * res, origin[1] + 12 * res),
                0.2 * res,
                "scale",
                resolution=res,
                origin=origin,
            )
        )
    return cases


NON_FINITE = ("NaN start", "inf goal")


@pytest.fixture(scope="module")
def edge_batch():
    """The edge cases, repeated with different keys to fill one batch."""
    cases = _edge_cases()
    specs, grid_maps, occs = [], [], []
    for c in cases:
        specs.append(
            MapSpec(c.name, *c.occ.shape, c.resolution, c.origin, 0, 0.0)
        )
        occs.append(c.occ)
        grid_maps.append(
            jaxprm.GridMap.from_occupancy(
                pad_to(c.occ, SIDE), c.resolution, c.origin
            )
        )
    which = np.arange(BATCH) % len(cases)
    stacked = jaxprm.stack_maps(grid_maps)
    maps = jax.tree.map(lambda x: x[jnp.asarray(which)], stacked)
    start = np.array([cases[j].start for j in which], np.float32)
    goal = np.array([cases[j].goal for j in which], np.float32)
    radius = np.array([cases[j].radius for j in which], np.float32)
    width = np.array([cases[j].width or 0.0 for j in which])
    default = np.maximum(0.25 * np.linalg.norm(goal - start, axis=1), 1e-6)
    width = np.where(width > 0, width, np.nan_to_num(default, nan=1.0))
    # Repetition j of every case gets the same key.
    reps = -(-BATCH // len(cases))
    keys = jax.random.split(jax.random.key(7), reps)[
        np.arange(BATCH) // len(cases)
    ]
    res = jax.device_get(
        jaxprm.plan_batch(
            maps, start, goal, keys, CONFIG, radius=radius, corridor_width=width
        )
    )
    oracles = [
        ExactOracle(o, float(m.resolution), np.asarray(m.origin, np.float64))
        for o, m in zip(occs, grid_maps, strict=True)
    ]
    d = [
        o.points(np.nan_to_num(np.stack([c.start, c.goal]), posinf=1e30))
        for o, c in zip(oracles, cases, strict=True)
    ]
    p = _problems(which, start, goal, radius, d, cases)
    return cases, which, Batch(specs, occs, oracles, maps, p, keys, 7), res


def test_edge_cases_behave(edge_batch):
    cases, which, batch, res = edge_batch
    bad, _ = violations(batch, res)
    assert not bad, "\n\n".join(bad[:5])
    status = np.asarray(res.status)
    success = np.asarray(res.success)
    scale = [j for j, c in enumerate(cases) if c.expect == "scale"]
    base = success[which == scale[0]]
    assert base.mean() >= 0.3
    for j in scale[1:]:
        # Far from the origin float32 coordinates are coarse (7.8 mm at
        # 1e5 m), so a few plans differ.
        agree = (success[which == j] == base).mean()
        assert agree >= 0.85, (cases[j].name, agree)
    for j, c in enumerate(cases):
        rows = np.nonzero(which == j)[0]
        ok = success[rows]
        if c.expect == "mostly":
            assert ok.mean() >= 0.5, (c.name, ok.mean(), status[rows][:4])
        elif c.expect == "invalid_start":
            assert np.all(status[rows] & Status.INVALID_START), c.name
        elif c.expect == "invalid_goal":
            assert np.all(status[rows] & Status.INVALID_GOAL), c.name
        if c.name in ("1 x 1 map", "one free cell", "goal 0.01 cell away"):
            # The straight segment is free and certifiable: shortcuts find it.
            ends = np.array([c.start, c.goal], np.float32).astype(np.float64)
            straight = np.linalg.norm(ends[1] - ends[0])
            np.testing.assert_allclose(
                np.asarray(res.shortcut_length)[rows][ok], straight, rtol=RTOL
            )


def test_non_finite_endpoints_reach_no_array(edge_batch):
    cases, which, _, res = edge_batch
    names = np.array([c.name for c in cases])[which]
    rows = np.isin(names, NON_FINITE)
    for arr in (res.raw_path, res.path, res.roadmap.nodes):
        assert np.isfinite(np.asarray(arr)[rows]).all()


def _problems(which, start, goal, radius, d, cases):
    from fuzz_maps import Problems

    n = len(which)
    return Problems(
        map_index=which,
        start=start,
        goal=goal,
        radius=radius,
        k=np.full(n, CONFIG.k_max),
        eta=np.ones(n, np.float32),
        mu=np.zeros(n, np.float32),
        corridor_fraction=np.full(n, 0.7, np.float32),
        kind=[cases[j].name for j in which],
        d_start=np.array([d[j][0] for j in which]),
        d_goal=np.array([d[j][1] for j in which]),
    )


# ----------------------------------------------------------------------------
# Determinism: one configuration (N = 64, K = 6, the default gradient
# smoother) on the 40 x 60 room at batches of 64, 5 and 1, which XLA
# compiles apart; the bits must not depend on the batch.


def _bits(tree):
    leaves = jax.tree.leaves(jax.device_get(tree))
    return [(np.asarray(x).dtype, np.asarray(x).tobytes()) for x in leaves]


def _take(tree, idx):
    return jax.tree.map(lambda x: np.asarray(x)[idx], jax.device_get(tree))


def test_same_key_gives_the_same_bits():
    # The default gradient smoother included: it is the stage whose float32
    # arithmetic XLA would otherwise fuse differently per batch size.
    config = PlannerConfig(n_nodes=64, k_max=6, keep_roadmap=True)
    grid_map, occ = room_map(h=40, w=60, res=0.5, wall_col=30)
    n = 64  # XLA fuses a batch of 64 differently from one of 5 or 1
    rng = np.random.default_rng(0)
    free = np.argwhere(~occ[2:-2, 2:-2]) + 2
    free = free[np.abs(free[:, 1] - 30) > 2]
    cells = free[rng.choice(len(free), 2 * n, replace=False)]
    xy = np.stack([(cells[:, 1] + 0.5) * 0.5, (39.5 - cells[:, 0]) * 0.5], 1)
    starts, goals = xy[:n], xy[n:]
    kw = dict(
        k=rng.integers(4, 7, n),
        radius=rng.uniform(0.2, 0.35, n),
        eta=np.where(rng.random(n) < 0.5, 1.0, 1.5),
    )
    keys = jax.random.split(jax.random.key(42), n)
    ref = jaxprm.plan_batch(grid_map, starts, goals, keys, config, **kw)
    assert np.asarray(ref.success).sum() >= n // 2

    # Across runs.
    again = jaxprm.plan_batch(grid_map, starts, goals, keys, config, **kw)
    assert _bits(again) == _bits(ref)
    # Across batch positions.
    perm = rng.permutation(n)
    shuffled = jaxprm.plan_batch(
        grid_map,
        starts[perm],
        goals[perm],
        keys[perm],
        config,
        **{name: v[perm] for name, v in kw.items()},
    )
    assert _bits(shuffled) == _bits(_take(ref, perm))
    # Across batch sizes: 5 problems, then one alone.
    part = np.array([7, 2, 9, 0, 33])
    five = jaxprm.plan_batch(
        grid_map,
        starts[part],
        goals[part],
        keys[part],
        config,
        **{name: v[part] for name, v in kw.items()},
    )
    assert _bits(five) == _bits(_take(ref, part))
    one = jaxprm.plan(
        grid_map,
        starts[3],
        goals[3],
        keys[3],
        config,
        **{name: v[3].item() for name, v in kw.items()},
    )
    assert _bits(one) == _bits(_take(ref, 3))
    # The host parts (map, distance field, input preparation) without jit.
    with jax.disable_jit():
        eager_map = jaxprm.GridMap.from_occupancy(occ, 0.5)
        eager_in = planner.prepare_batch(
            eager_map, starts, goals, keys, config, **kw
        )
    assert _bits(eager_map) == _bits(grid_map)
    jit_in = planner.prepare_batch(grid_map, starts, goals, keys, config, **kw)
    assert _bits(eager_in[1:6]) == _bits(jit_in[1:6])
    eager = jaxprm.plan_batch(eager_map, starts, goals, keys, config, **kw)
    assert _bits(eager) == _bits(ref)


# ----------------------------------------------------------------------------
# The oracles themselves.


def test_exact_oracle_agrees_with_dense_sampling():
    from oracle import ObstacleOracle

    rng = np.random.default_rng(1)
    occ = make_occupancy(MapSpec("rectangles", 20, 24, 0.5, (1, 2), 5, 0.6))
    exact = ExactOracle(occ, 0.5, (1.0, 2.0))
    sampled = ObstacleOracle(occ, 0.5, (1.0, 2.0))
    a = rng.uniform((1, 2), (13, 12), (60, 2))
    b = a + rng.normal(0, 2, (60, 2))
    d = exact.segments(a, b, cap=100.0)
    for i in range(60):
        dense = sampled.segment_distance(a[i], b[i], spacing_cells=0.01)
        # Exact <= any sample; samples 0.01 cell apart miss at most 0.005.
        assert d[i] <= dense + 1e-12
        assert dense - d[i] <= 0.005 * 0.5 + 1e-12
    pts = rng.uniform((0, 1), (14, 13), (200, 2))
    np.testing.assert_allclose(exact.points(pts), sampled.distance(pts))
    assert exact.segments(a[:1], a[:1] + 1e-9, cap=0.5)[0] <= 0.5


def test_grid_search_oracle():
    walled = np.zeros((10, 10), bool)
    walled[:, 5] = True
    oracle = ExactOracle(walled)
    bound = free_space_bound(walled, SUB)
    assert not may_connect(oracle, bound, SUB, (2, 5), (8, 5), 0.0)
    walled[4, 5] = False  # a one-cell gap: passable below half a cell
    bound = free_space_bound(walled, SUB)
    assert may_connect(oracle, bound, SUB, (2, 5), (8, 5), 0.25)
    assert not may_connect(oracle, bound, SUB, (2, 5), (8, 5), 0.6)
