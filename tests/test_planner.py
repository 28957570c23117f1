"""End-to-end planner tests: oracle-checked paths, Dijkstra costs, batching,
flags and input validation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import roadmap_dijkstra, room_map
from oracle import ObstacleOracle

import jaxprm
from jaxprm import PlannerConfig, Status, plan, plan_batch, search
from jaxprm.planner import _plan_jit, plan_function

START, GOAL = (2.0, 2.0), (27.0, 17.0)
RADIUS = 0.3


@pytest.fixture(scope="module")
def room():
    return room_map(h=40, w=60, res=0.5, wall_col=30)


def cfg(**kw):
    base = dict(n_nodes=256, k_max=8, keep_roadmap=True, smoothing="none")
    base.update(kw)
    return PlannerConfig(**base)


def plan_ten(grid_map, seed, method):
    """10 plans of the reference room problem: one compile per method,
    shared by the tests below."""
    keys = jax.random.split(jax.random.key(seed), 10)
    return plan_batch(
        grid_map,
        [START] * 10,
        [GOAL] * 10,
        keys,
        cfg(method=method),
        radius=RADIUS,
    )


@pytest.mark.parametrize("method", ["astar-prm", "prm", "lazy-prm"])
def test_paths_are_collision_free_and_exact_at_ends(room, method):
    grid_map, occ = room
    oracle = ObstacleOracle(occ, 0.5)
    res = plan_ten(grid_map, 0, method)
    ok = np.asarray(res.success)
    assert ok.mean() >= 0.7
    for i in np.nonzero(ok)[0]:
        for pts in (res.raw_waypoints(i), res.waypoints(i)):
            assert np.array_equal(pts[0], np.float32(START))
            assert np.array_equal(pts[-1], np.float32(GOAL))
            assert oracle.path_distance(pts) > RADIUS
            seg = np.linalg.norm(
                np.diff(pts.astype(np.float64), axis=0), axis=1
            )
            assert seg.sum() >= np.linalg.norm(np.subtract(GOAL, START))
        raw = res.raw_waypoints(i).astype(np.float64)
        raw_len = np.linalg.norm(np.diff(raw, axis=0), axis=1).sum()
        np.testing.assert_allclose(res.raw_length[i], raw_len, rtol=1e-5)
        np.testing.assert_allclose(res.cost[i], raw_len, rtol=1e-5)
        assert res.length[i] <= res.raw_length[i] + 1e-4
        assert float(res.min_clearance[i]) > RADIUS


def test_fast_compile_gives_the_same_plans(room):
    # plan_ten's A*-PRM plans, compiled with XLA's older fusion emitters:
    # the same paths and roadmaps, one compile of its own, none on a
    # second call.
    grid_map, _ = room
    default = plan_ten(grid_map, 0, "astar-prm")
    config = cfg(compiler_options=jaxprm.FAST_COMPILE)
    assert config != cfg() and config.compiler_options == (
        ("xla_cpu_use_fusion_emitters", False),
    )
    keys = jax.random.split(jax.random.key(0), 10)
    jitted = plan_function(jaxprm.FAST_COMPILE)
    before = jitted._cache_size()
    for _ in range(2):
        fast = plan_batch(
            grid_map, [START] * 10, [GOAL] * 10, keys, config, radius=RADIUS
        )
    assert jitted._cache_size() == before + 1
    assert _plan_jit is plan_function(())
    for name in fast._fields:
        leaves = jax.tree.leaves(getattr(fast, name))
        others = jax.tree.leaves(getattr(default, name))
        assert len(leaves) == len(others) > 0, name
        for a, b in zip(leaves, others, strict=True):
            if name in ("cost_before", "cost_after"):
                # Eq. 2's sums may round differently in the last bit.
                np.testing.assert_allclose(a, b, rtol=1e-6)
            else:
                assert np.array_equal(a, b, equal_nan=True), name


def test_compiler_options_are_checked_before_tracing(room):
    grid_map, _ = room
    as_dict = cfg(compiler_options={"xla_cpu_use_fusion_emitters": False})
    assert as_dict == cfg(compiler_options=jaxprm.FAST_COMPILE)
    assert hash(as_dict) == hash(cfg(compiler_options=jaxprm.FAST_COMPILE))
    for bad, message in (
        ("xla_cpu_use_fusion_emitters", "must be a mapping or"),
        ({"xla_cpu_ftz": None}, "xla_cpu_ftz=None must be a bool"),
        ([("a", 1), ("a", 2)], "a is given twice"),
    ):
        with pytest.raises(ValueError, match=message):
            cfg(compiler_options=bad)
    keys = jax.random.split(jax.random.key(0), 2)
    for options, message in (
        ({"xla_no_such_option": True}, "No such compile option"),
        ({"xla_cpu_use_fusion_emitters": "maybe"}, "not a valid bool"),
    ):
        config = cfg(compiler_options=options)
        jitted = plan_function(config.compiler_options)
        with pytest.raises(ValueError, match=message):
            plan_batch(grid_map, [START] * 2, [GOAL] * 2, keys, config)
        assert jitted._cache_size() == 0


@pytest.mark.parametrize("method", ["astar-prm", "prm"])
def test_costs_equal_scipy_dijkstra(room, method):
    grid_map, _ = room
    res = plan_ten(grid_map, 3, method)
    relax_all = jax.jit(lambda nbr, w: search.relax(nbr, w, 0, 1).cost)
    for i in range(10):
        rm = jax.tree.map(lambda x, i=i: x[i], res.roadmap)
        ref = roadmap_dijkstra(rm)
        np.testing.assert_allclose(float(res.cost[i]), ref[1], rtol=1e-5)
        # Without pruning the relaxation equals Dijkstra at every node.
        got = np.asarray(relax_all(rm.nbr, rm.weight), np.float64)
        assert np.array_equal(np.isfinite(got), np.isfinite(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)


def test_batch_equals_single_plans_and_one_compile(room):
    # A batch of 10 with plan_ten's configuration: its compile is shared.
    grid_map, _ = room
    config = cfg()
    keys = jax.random.split(jax.random.key(7), 10)
    ks = np.array([8, 5, 6, 8, 7, 4, 8, 6, 5, 8])
    radii = np.array([0.3, 0.25, 0.3, 0.35, 0.2, 0.3, 0.28, 0.3, 0.32, 0.3])
    etas = np.array([1.0, 1.0, 1.5, 1.0, 1.2, 1.0, 1.0, 2.0, 1.0, 1.0])
    batch = plan_batch(
        grid_map,
        [START] * 10,
        [GOAL] * 10,
        keys,
        config,
        k=ks,
        radius=radii,
        eta=etas,
    )
    for i in range(10):
        one = plan(
            grid_map,
            START,
            GOAL,
            keys[i],
            config,
            k=int(ks[i]),
            radius=float(radii[i]),
            eta=float(etas[i]),
        )
        assert np.array_equal(one.waypoints(), batch.waypoints(i))
        assert np.array_equal(one.raw_waypoints(), batch.raw_waypoints(i))
        assert float(one.length) == float(batch.length[i])
        assert int(one.status) == int(batch.status[i])
    # New traced values and another map of the same shape: no recompile.
    other, _ = room_map(h=40, w=60, res=0.5, wall_col=20)
    before = _plan_jit._cache_size()
    with jax.log_compiles(True):
        again = plan_batch(
            jaxprm.stack_maps([grid_map, other] * 5),
            [START] * 10,
            [GOAL] * 10,
            keys,
            config,
            k=ks[::-1],
            radius=radii[::-1],
            eta=1.2,
        )
        again2 = plan_batch(
            jaxprm.stack_maps([other] * 5 + [grid_map] * 5),
            [START] * 10,
            [GOAL] * 10,
            keys,
            config,
            k=3,
            radius=0.2,
        )
    assert _plan_jit._cache_size() == before + 1  # the stacked-map variant
    # Each stacked-map plan is its one-problem plan on its own map.
    for i, grid in enumerate([grid_map, other] * 5):
        one = plan(
            grid,
            START,
            GOAL,
            keys[i],
            config,
            k=int(ks[::-1][i]),
            radius=float(radii[::-1][i]),
            eta=1.2,
        )
        assert np.array_equal(one.waypoints(), again.waypoints(i))
        assert int(one.status) == int(again.status[i])
    assert np.asarray(again.success).sum() >= 6
    assert np.asarray(again2.success).sum() >= 6


def test_unreachable_goal_gives_no_path(room):
    # The room's wall made full height seals the goal off (same shape and
    # configuration as the one-problem plans below: one compile).
    _, occ = room
    sealed = occ.copy()
    sealed[:, 30] = True
    res = plan(
        jaxprm.GridMap.from_occupancy(sealed, 0.5),
        START,
        GOAL,
        jax.random.key(0),
        cfg(),
        radius=RADIUS,
    )
    assert not bool(res.success)
    assert int(res.status) & Status.NO_PATH
    assert res.waypoints().shape == (0, 2)
    assert not np.isfinite(float(res.length))


def test_invalid_problem_in_batch_is_flagged_alone(room):
    grid_map, _ = room
    # Three bad problems among seven good ones (plan_ten's batch of 10).
    starts = [START, (15.25, 15.0), START, (-3.0, 4.0)]  # wall, off-map
    goals = [GOAL, GOAL, START, GOAL]  # third: goal equals start
    starts, goals = starts + [START] * 6, goals + [GOAL] * 6
    keys = jax.random.split(jax.random.key(1), 10)
    res = plan_batch(grid_map, starts, goals, keys, cfg(), radius=RADIUS)
    status = np.asarray(res.status)
    assert bool(res.success[0]) and status[0] == 0
    assert status[1] & Status.INVALID_START
    assert status[2] & Status.INVALID_GOAL
    assert status[3] & Status.INVALID_START
    assert not np.asarray(res.success[1:4]).any()
    invalid = Status.INVALID_START | Status.INVALID_GOAL
    assert not (status[4:] & invalid).any()
    assert np.asarray(res.success[4:]).sum() >= 4
    assert res.waypoints(1).shape == (0, 2)
    assert "start is off the map" in jaxprm.describe(status[1])[0]


def test_flags_path_and_knn_overflow(room):
    grid_map, _ = room
    res = plan(
        grid_map,
        START,
        GOAL,
        jax.random.key(0),
        cfg(path_capacity=2),
        radius=RADIUS,
    )
    assert not bool(res.success)
    assert int(res.status) & Status.PATH_OVERFLOW
    # Cells of 20 m put far more than 128 nodes in a bucket.
    grid = plan(
        grid_map,
        START,
        GOAL,
        jax.random.key(0),
        grid_cfg(),
        radius=RADIUS,
        cell_size=20.0,
    )
    assert int(grid.status) & Status.KNN_OVERFLOW


def grid_cfg():
    """The grid-hash configuration of the two tests around it."""
    return cfg(
        neighbor_search="grid", grid_levels=3, cell_capacity=128, grid_table=30
    )


def test_grid_neighbours_give_the_same_plan_when_exact(room):
    grid_map, _ = room
    dense = plan(grid_map, START, GOAL, jax.random.key(5), cfg(), radius=RADIUS)
    grid = plan(
        grid_map,
        START,
        GOAL,
        jax.random.key(5),
        grid_cfg(),
        radius=RADIUS,
        cell_size=4.0,
    )
    assert not int(grid.status) & Status.KNN_OVERFLOW
    assert np.array_equal(dense.waypoints(), grid.waypoints())


def test_heuristics_and_weighted_astar(room):
    grid_map, _ = room
    key = jax.random.key(2)
    base = plan(grid_map, START, GOAL, key, cfg(), radius=RADIUS)
    manhattan = plan(
        grid_map, START, GOAL, key, cfg(heuristic="manhattan"), radius=RADIUS
    )
    assert bool(manhattan.success)
    weighted = plan(grid_map, START, GOAL, key, cfg(), radius=RADIUS, eta=2.0)
    assert float(weighted.cost) <= 2.0 * float(base.cost) + 1e-3
    # The clearance potential only raises costs.
    pot = plan(grid_map, START, GOAL, key, cfg(), radius=RADIUS, mu=1.0)
    assert float(pot.cost) >= float(base.cost) - 1e-4


def test_keep_roadmap_keyword_sets_the_config(room):
    # plan(..., keep_roadmap=True) is the configuration with
    # keep_roadmap=True: the same compile and the same result.
    grid_map, _ = room
    key = jax.random.key(2)
    base = plan(grid_map, START, GOAL, key, cfg(), radius=RADIUS)
    before = _plan_jit._cache_size()
    kept = plan(
        grid_map,
        START,
        GOAL,
        key,
        cfg(keep_roadmap=False),
        radius=RADIUS,
        keep_roadmap=True,
    )
    assert _plan_jit._cache_size() == before
    assert kept.roadmap is not None
    for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(base), strict=True):
        assert np.array_equal(a, b, equal_nan=True)
    for bad in ("yes", 1, 0.5):
        with pytest.raises(ValueError, match="keep_roadmap=.* must be True"):
            plan_batch(
                grid_map, [START], [GOAL], key[None], cfg(), keep_roadmap=bad
            )


BAD_PLAN_INPUTS = [
    (dict(start=(-1.0, 2.0)), "start=.*off the map"),
    (dict(start=(15.25, 15.0)), "start=.*inside an obstacle"),
    (dict(start=(14.75, 15.0), radius=0.5), "start=.*within the radius"),
    (dict(goal=START), "start equals goal"),
    (dict(goal=(np.nan, 3.0)), "goal=.*finite"),
    (dict(k=0), "k=0 must be >= 1"),
    (dict(k=9), "k=9 must be <= 8"),
    (dict(radius=-0.1), "radius=-0.1 must be >= 0"),
    (dict(radius=float("nan")), "radius=nan must be finite"),
    (dict(eta=0.5), "eta=0.5 must be >= 1"),
    (dict(mu=-1.0), "mu=-1.0 must be >= 0"),
]


def test_plan_raises_exactly_where_the_planner_cannot_certify_the_start(room):
    # Starts approaching the room's left wall (its face at x = 0.5 m) with a
    # radius of two cells: the exact clearance is always above the radius,
    # the certificate's bound is not; plan raises where plan_batch flags.
    grid_map, _ = room
    radius = 1.0
    starts = [(x, 9.6) for x in np.linspace(1.55, 3.5, 14)]
    batch = plan_batch(
        grid_map,
        starts,
        [GOAL] * len(starts),
        jax.random.split(jax.random.key(2), len(starts)),
        cfg(),
        radius=radius,
    )
    flagged = (np.asarray(batch.status) & int(Status.INVALID_START)) != 0
    assert 0 < flagged.sum() < len(starts)
    for start, flag in zip(starts, flagged, strict=True):
        assert start[0] - 0.5 > radius  # clear by the exact distance
        if flag:
            with pytest.raises(ValueError, match="certificate proves only"):
                plan(
                    grid_map,
                    start,
                    GOAL,
                    jax.random.key(0),
                    cfg(),
                    radius=radius,
                )
        else:
            one = plan(
                grid_map, start, GOAL, jax.random.key(0), cfg(), radius=radius
            )
            assert not int(one.status) & int(Status.INVALID_START)


@pytest.mark.parametrize("change, message", BAD_PLAN_INPUTS)
def test_bad_plan_inputs_raise(room, change, message):
    grid_map, _ = room
    kwargs = dict(start=START, goal=GOAL, radius=RADIUS)
    kwargs.update(change)
    start, goal = kwargs.pop("start"), kwargs.pop("goal")
    with pytest.raises(ValueError, match=message):
        plan(grid_map, start, goal, jax.random.key(0), cfg(), **kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(n_nodes=1), "n_nodes=1 must be >= 2"),
        (dict(k_max=0), "k_max=0 must be >= 1"),
        (dict(n_nodes=8, k_max=8), "k_max=8 must be < n_nodes=8"),
        (dict(method="rrt"), "method='rrt' must be one of"),
        (dict(heuristic="l3"), "heuristic='l3'"),
        (dict(path_capacity=1), "path_capacity=1 must be >= 2"),
        (dict(n_nodes=10.5), "n_nodes=10.5 must be an int"),
    ],
)
def test_bad_config_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PlannerConfig(**kwargs)


def test_numpy_scalars_in_a_config_are_python_ones():
    config = PlannerConfig(
        edge_buffer=np.float32(0.5), keep_roadmap=np.bool_(True)
    )
    plain = PlannerConfig(edge_buffer=0.5, keep_roadmap=True)
    assert config == plain and hash(config) == hash(plain)
    assert type(config.edge_buffer) is float
    assert type(config.keep_roadmap) is bool
    with pytest.raises(ValueError, match="edge_buffer=True must be a number"):
        PlannerConfig(edge_buffer=True)


def test_batch_shape_errors(room):
    grid_map, _ = room
    keys = jax.random.split(jax.random.key(0), 2)
    with pytest.raises(ValueError, match="goals shape"):
        plan_batch(grid_map, [START] * 2, [GOAL] * 3, keys, cfg())
    with pytest.raises(ValueError, match="keys must"):
        plan_batch(grid_map, [START] * 3, [GOAL] * 3, keys, cfg())
    with pytest.raises(ValueError, match=r"radius must be a scalar or"):
        plan_batch(
            grid_map,
            [START] * 2,
            [GOAL] * 2,
            keys,
            cfg(),
            radius=[0.1, 0.2, 0.3],
        )
    with pytest.raises(ValueError, match="3 maps given for 2 problems"):
        plan_batch([grid_map] * 3, [START] * 2, [GOAL] * 2, keys, cfg())


def test_uint32_keys_and_lists_of_maps(room):
    grid_map, _ = room
    # A batch of 10 on a list of maps: the compile of the stacked-map
    # plans above.
    small, _ = room_map(h=30, w=60, res=0.5)
    keys = jax.random.split(jax.random.key(0), 10)
    goals = [GOAL, (27.0, 12.0)] * 5
    res = plan_batch(
        [grid_map, small] * 5,
        [START] * 10,
        goals,
        jax.random.key_data(keys),
        cfg(),
        radius=RADIUS,
    )
    assert len(res) == 10
    assert np.asarray(res.success).all()
    # Raw uint32 keys are the typed keys' data: the same plans.
    typed = plan_batch(
        [grid_map, small] * 5, [START] * 10, goals, keys, cfg(), radius=RADIUS
    )
    assert np.array_equal(res.status, typed.status)
    for i in range(10):
        assert np.array_equal(res.waypoints(i), typed.waypoints(i))
    # The small map, padded to the large one's shape in the list, samples
    # only its own extent: each of its plans is its plan alone.
    alone = plan_batch(
        small, [START] * 5, goals[1::2], keys[1::2], cfg(), radius=RADIUS
    )
    for j, i in enumerate(range(1, 10, 2)):
        np.testing.assert_array_equal(
            res.roadmap.nodes[i], alone.roadmap.nodes[j]
        )
        np.testing.assert_array_equal(
            res.roadmap.node_valid[i], alone.roadmap.node_valid[j]
        )
        assert np.array_equal(res.waypoints(i), alone.waypoints(j))


def test_listed_smaller_map_smooths_and_weighs_as_alone(room):
    """With the gradient smoother and mu > 0 (bilinear lookups of the
    distance field in the smoother and the edge weights), a map padded
    above and to the right in a list plans as it does alone, bit for bit,
    where its paths keep more than half a cell from its top and right
    edges."""
    grid_map, _ = room
    small, _ = room_map(h=30, w=50, res=0.5, wall_col=24)
    config = cfg(smoothing="gradient", num_waypoints=32, smoothing_steps=40)
    keys = jax.random.split(jax.random.key(0), 4)
    goal = (22.0, 12.0)  # around the wall's end: a bent route
    mu = np.array([0.0, 1.5, 0.0, 0.7], np.float32)
    listed = plan_batch(
        [grid_map, small] * 2,
        [START] * 4,
        [GOAL, goal] * 2,
        keys,
        config,
        radius=RADIUS,
        mu=mu,
    )
    alone = plan_batch(
        small, [START] * 2, [goal] * 2, keys[1::2], config,
        radius=RADIUS, mu=mu[1::2],
    )  # fmt: skip
    for j, i in enumerate((1, 3)):
        assert bool(alone.success[j]) and bool(alone.smoothed[j])
        for name in ("nodes", "nbr", "weight"):
            np.testing.assert_array_equal(
                getattr(listed.roadmap, name)[i],
                getattr(alone.roadmap, name)[j],
            )
        pts = alone.waypoints(j)
        assert np.array_equal(listed.waypoints(i), pts)
        assert pts[:, 0].max() < 25.0 - 0.25 and pts[:, 1].max() < 15 - 0.25
        assert len({tuple(np.round(p, 3)) for p in pts}) > 2  # not straight
        # An edge listed by both its ends has one weight, bit for bit.
        nbr = np.asarray(alone.roadmap.nbr[j])
        weight = np.asarray(alone.roadmap.weight[j])
        n = nbr.shape[0]
        u, slot = np.nonzero(nbr < n)
        v = nbr[u, slot]
        back = nbr[v] == u[:, None]  # [E, K]: v lists u in that slot
        both = back.any(axis=1)
        assert both.sum() > 100
        w_back = weight[v[both], np.argmax(back[both], axis=1)]
        assert np.array_equal(weight[u[both], slot[both]], w_back)


@pytest.mark.parametrize("smoother", ["gradient", "bspline"])
def test_smoothing_in_the_pipeline_is_certified(room, smoother):
    grid_map, occ = room
    oracle = ObstacleOracle(occ, 0.5)
    config = cfg(smoothing=smoother, num_waypoints=32, smoothing_steps=40)
    keys = jax.random.split(jax.random.key(11), 6)
    res = plan_batch(
        grid_map, [START] * 6, [GOAL] * 6, keys, config, radius=RADIUS
    )
    ok = np.asarray(res.success)
    assert ok.mean() >= 0.6
    smoothed = np.asarray(res.smoothed)
    status = np.asarray(res.status)
    for i in np.nonzero(ok)[0]:
        pts = res.waypoints(i)
        assert np.array_equal(pts[0], np.float32(START))
        assert np.array_equal(pts[-1], np.float32(GOAL))
        assert oracle.path_distance(pts) > RADIUS
        assert res.length[i] <= res.raw_length[i] + 1e-4
        fell_back = bool(status[i] & Status.SMOOTHING_FALLBACK)
        assert fell_back == (not smoothed[i])
        if smoothed[i]:
            assert len(pts) == 32
        else:
            np.testing.assert_allclose(res.length[i], res.shortcut_length[i])
    # Both smoothers certify what they return; each smooths most paths.
    assert smoothed[ok].mean() >= 0.5
    if smoother == "bspline":
        # Its moves cut corners of the shortcut path: never longer.
        assert np.all(
            np.asarray(res.length)[smoothed]
            < np.asarray(res.shortcut_length)[smoothed]
        )
    if smoother == "gradient":
        # (The B-spline minimises no Eq. 2 cost: its cost may rise.)
        assert np.all(
            np.asarray(res.cost_after)[ok] <= np.asarray(res.cost_before)[ok]
        )
    # cost_after is Eq. 2's cost of the returned path.
    for i in np.nonzero(smoothed)[0]:
        direct = jaxprm.trajectory_cost(
            res.waypoints(i), grid_map, radius=RADIUS
        )
        np.testing.assert_allclose(res.cost_after[i], direct, rtol=1e-5)


def test_lazy_prm_drops_colliding_edges(room):
    grid_map, _ = room
    res = plan_ten(grid_map, 3, "lazy-prm")
    ok = np.asarray(res.success)
    assert ok.sum() >= 7
    # Every edge left in the returned roadmaps was certified (one check).
    a, b = [], []
    for i in range(10):
        nbr, w = (
            np.asarray(res.roadmap.nbr[i]),
            np.asarray(res.roadmap.weight[i]),
        )
        n = nbr.shape[0]
        u, j = np.nonzero((nbr < n) & np.isfinite(w))
        xy = np.asarray(res.roadmap.nodes[i])
        a.append(xy[u])
        b.append(xy[nbr[u, j]])
    a, b = np.concatenate(a), np.concatenate(b)
    check = jaxprm.certify_segments(grid_map, a, b, RADIUS, buffer_size=len(a))
    assert np.asarray(check.free).all()
    # Same samples and candidates as PRM: once every edge of its path is
    # certified, its cost is PRM's optimum (PRM's roadmap holds all free
    # candidate edges; the lazy one keeps every edge not found blocked).
    prm = plan_ten(grid_map, 3, "prm")
    assert np.array_equal(ok, np.asarray(prm.success))
    np.testing.assert_allclose(
        np.asarray(res.cost)[ok], np.asarray(prm.cost)[ok], rtol=1e-5
    )


def test_lazy_prm_weighs_edges_with_the_clearance_potential(room):
    """mu > 0 weighs Lazy PRM's edges as PRM's: the same costs, and costs
    above the mu = 0 lengths."""
    grid_map, _ = room
    keys = jax.random.split(jax.random.key(3), 10)

    def costs(method, mu):
        res = plan_batch(
            grid_map, [START] * 10, [GOAL] * 10, keys, cfg(method=method),
            radius=RADIUS, mu=mu,
        )  # fmt: skip
        return np.asarray(res.success), np.asarray(res.cost)

    ok, lazy = costs("lazy-prm", 2.0)
    prm_ok, prm = costs("prm", 2.0)
    assert ok.sum() >= 7 and np.array_equal(ok, prm_ok)
    np.testing.assert_allclose(lazy[ok], prm[ok], rtol=1e-5)
    _, plain = costs("lazy-prm", 0.0)
    assert (lazy[ok] > plain[ok] * 1.01).all()


def test_direct_edge_is_weighed_as_every_edge():
    # A free room: the start-goal edge is certified and takes the start's
    # empty slot, weighed with the clearance potential (mu > 0) as
    # `roadmap.edge_weights` weighs that slot of the table (to float
    # rounding: the two are compiled apart).
    from jaxprm import roadmap
    from jaxprm.planner import _add_direct_edge

    grid_map, _ = room_map(h=20, w=30, res=0.5)
    xy = jnp.asarray(
        [[2.0, 2.0], [12.0, 7.5], [4.0, 6.0], [9.0, 3.0]], jnp.float32
    )
    n, k = 4, 2
    nbr = jnp.asarray([[2, n], [3, n], [0, n], [1, n]], jnp.int32)
    weight = jnp.full((n, k), jnp.inf, jnp.float32)
    config = cfg()
    f32 = jnp.float32
    params = jaxprm.planner.PlanParams(
        k=jnp.int32(8),
        radius=f32(RADIUS),
        eta=f32(1.0),
        mu=f32(1.5),
        corridor_fraction=f32(0.7),
        corridor_width=f32(4.0),
        score_weight=f32(0.5),
        cell_size=f32(2.0),
        weights=jaxprm.SmoothingWeights(1.0, 1.0, 1.0),
        map_size=jnp.float32([60, 40]),
    )
    add = jax.jit(_add_direct_edge, static_argnames=("config",))
    nbr2, weight2 = add(
        grid_map, xy, nbr, weight, True, params, config=config, field=None
    )
    assert np.array_equal(np.asarray(nbr2[0]), [2, 1])
    lengths = roadmap.segment_length(xy[:, None, :], xy[nbr2 % n])
    want = jax.jit(roadmap.edge_weights)(grid_map, xy, nbr2, lengths, params.mu)
    np.testing.assert_allclose(weight2[0, 1], want[0, 1], rtol=1e-6)
    assert float(want[0, 1]) > 1.01 * float(lengths[0, 1])  # mu counts


def test_non_finite_endpoints_reach_no_roadmap_node(room):
    """With the default corridor width (a quarter of the start-goal
    distance, not finite here) a NaN or inf endpoint is flagged and its
    roadmap, paths and lengths stay finite; the other problems plan as
    without it."""
    grid_map, _ = room
    starts, goals = np.array([START] * 10), np.array([GOAL] * 10)
    starts[3] = (np.nan, 2.0)
    goals[7] = (np.inf, 3.0)
    keys = jax.random.split(jax.random.key(0), 10)
    out = plan_batch(grid_map, starts, goals, keys, cfg(), radius=RADIUS)
    status = np.asarray(out.status)
    assert status[3] & Status.INVALID_START
    assert status[7] & Status.INVALID_GOAL
    for arr in (out.roadmap.nodes, out.raw_path, out.path):
        assert np.isfinite(np.asarray(arr)).all()
    same = plan_ten(grid_map, 0, "astar-prm")
    rows = np.array([i for i in range(10) if i not in (3, 7)])
    for got, want in zip(
        jax.tree.leaves(out), jax.tree.leaves(same), strict=True
    ):
        np.testing.assert_array_equal(
            np.asarray(got)[rows], np.asarray(want)[rows]
        )
