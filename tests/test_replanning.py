"""Replanning on changed maps: oracle-checked paths, blocked edges, warm
starts against Dijkstra, batching and input validation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import roadmap_dijkstra, room_map
from oracle import ObstacleOracle

from jaxprm import (
    GridMap,
    PlannerConfig,
    ReplanConfig,
    Status,
    load_roadmap,
    plan_batch,
    replan,
    replan_batch,
    replanning,
    save_roadmap,
    search,
)
from jaxprm.replanning import (
    LOCAL_RECHECK_BATCH,
    _replan_jit,
    replan_function,
)

START, GOAL = (2.0, 2.0), (27.0, 17.0)
RADIUS = 0.3
B = 4
# Local re-checks with room to spare: in this small room one new block
# changes the distance field over a fifth of the map, near most edges.
CONFIG = ReplanConfig(
    PlannerConfig(n_nodes=256, k_max=8, keep_roadmap=True, smoothing="none"),
    repair_nodes=16,
    recheck_capacity=1024,
)
FULL = ReplanConfig(CONFIG.planner, 16, recheck_capacity=0)
DEFAULT = ReplanConfig(CONFIG.planner, 16)  # N * K / 8 = 256 slots at B = 4


def one(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def replan_room(roadmaps, new_map, keys, config=CONFIG, previous=None, **kw):
    """replan_batch of the room problem for B roadmaps (radius RADIUS)."""
    return replan_batch(
        roadmaps,
        new_map,
        [START] * B,
        [GOAL] * B,
        keys,
        config,
        previous_maps=previous,
        **(dict(radius=RADIUS) | kw),
    )


@pytest.fixture(scope="module")
def scene():
    """A room with a half wall, plans on it, and the room with a new block
    across the gap the paths use plus one far from every path."""
    grid_map, occ = room_map(h=40, w=60, res=0.5, wall_col=30)
    keys = jax.random.split(jax.random.key(0), B)
    first = plan_batch(
        grid_map, [START] * B, [GOAL] * B, keys, CONFIG.planner, radius=RADIUS
    )
    new_occ = occ.copy()
    new_occ[20:27, 27:34] = True  # in the gap below the wall's end
    far_occ = occ.copy()
    far_occ[35:38, 55:58] = True  # the bottom-right corner
    return dict(
        map=grid_map,
        occ=occ,
        first=first,
        new=GridMap.from_occupancy(new_occ, 0.5),
        new_occ=new_occ,
        far=GridMap.from_occupancy(far_occ, 0.5),
        far_occ=far_occ,
    )


@pytest.fixture(scope="module")
def replanned(scene):
    keys = jax.random.split(jax.random.key(1), B)
    return replan_room(
        scene["first"].roadmap, scene["new"], keys, previous=scene["map"]
    )


def test_replanned_paths_are_collision_free_in_the_new_map(scene, replanned):
    assert np.asarray(scene["first"].success).all()
    oracle = ObstacleOracle(scene["new_occ"], 0.5)
    ok = np.asarray(replanned.success)
    assert ok.sum() >= B - 1
    assert np.asarray(replanned.local_recheck).all()
    # The new block cuts old edges, and repair nodes were placed.
    assert (np.asarray(replanned.blocked_edges) > 0).all()
    assert (np.asarray(replanned.repaired_nodes) > 0).all()
    for i in np.nonzero(ok)[0]:
        for pts in (replanned.waypoints(i), replanned.plan.raw_waypoints(i)):
            assert np.array_equal(pts[0], np.float32(START))
            assert np.array_equal(pts[-1], np.float32(GOAL))
            assert oracle.path_distance(pts) > RADIUS
        assert float(replanned.plan.min_clearance[i]) > RADIUS


def test_converged_replans_carry_no_status_bit(scene, replanned):
    # The room's relaxations settle in a few sweeps, far below max_sweeps.
    status = np.asarray(replanned.plan.status)
    assert (np.asarray(replanned.sweeps) < CONFIG.planner.n_nodes // 4).all()
    assert not (status & int(Status.NOT_CONVERGED)).any()
    ok = np.asarray(replanned.success)
    np.testing.assert_array_equal(status[ok], 0)
    one_replan = replan(
        one(scene["first"].roadmap, 0),
        scene["far"],
        START,
        GOAL,
        jax.random.key(3),
        CONFIG,
        radius=RADIUS,
    )
    assert bool(one_replan.success) and int(one_replan.plan.status) == 0


def test_blocked_edges_are_never_used(scene, replanned):
    oracle = ObstacleOracle(scene["new_occ"], 0.5)
    # The new block spans x in [13.5, 17] m and y in [6.5, 10] m.
    lo, hi = np.array([13.5, 6.5]) - 3.0, np.array([17.0, 10.0]) + 3.0
    for i in range(B):
        rm = one(replanned.roadmap, i)
        nbr, w = np.asarray(rm.nbr), np.asarray(rm.weight)
        xy = np.asarray(rm.nodes, np.float64)
        n = nbr.shape[0]
        u, j = np.nonzero((nbr < n) & np.isfinite(w))
        # Every edge whose bounding box comes within 3 m of the block,
        # densely sampled (<= 0.05 cells apart), in one oracle query.
        a, b = xy[u], xy[nbr[u, j]]
        near = np.all((np.maximum(a, b) >= lo) & (np.minimum(a, b) <= hi), 1)
        assert near.sum() > 10
        a, b = a[near], b[near]
        longest = np.linalg.norm(b - a, axis=1).max()
        t = np.linspace(0.0, 1.0, int(longest / 0.025) + 2)[None, :, None]
        samples = a[:, None] + t * (b - a)[:, None]
        assert oracle.distance(samples).min() > RADIUS
        # The raw path runs along roadmap edges only.
        path = replanned.plan.raw_waypoints(i)
        index = {tuple(p): k for k, p in enumerate(np.asarray(rm.nodes))}
        nodes = [index[tuple(p)] for p in path]
        edges = set(zip(u.tolist(), nbr[u, j].tolist(), strict=True))
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            assert (a, b) in edges or (b, a) in edges


def test_costs_are_dijkstra_on_the_repaired_roadmap(replanned):
    for i in range(B):
        rm = one(replanned.roadmap, i)
        source = int(rm.source)
        ref = roadmap_dijkstra(rm, source)
        np.testing.assert_allclose(
            float(replanned.plan.cost[i]), ref[1 - source], rtol=1e-5
        )


def test_unchanged_old_path_gives_an_equally_short_one(scene):
    """A new obstacle far from the paths: the old optimum stays optimal."""
    first = scene["first"]
    keys = jax.random.split(jax.random.key(2), B)
    out = replan_batch(
        first.roadmap,
        scene["far"],
        [START] * B,
        [GOAL] * B,
        keys,
        CONFIG,
        previous_maps=scene["map"],
        radius=RADIUS,
    )
    assert np.asarray(out.success).all()
    assert np.asarray(out.warm_started).all()
    old = np.asarray(first.cost)
    new = np.asarray(out.plan.cost)
    block = np.zeros_like(scene["far_occ"])
    block[35:38, 55:58] = True
    to_block = ObstacleOracle(np.pad(block, 40), 0.5, (-20.0, -20.0))
    for i in range(B):
        # The old path is still valid (well clear of the new block) ...
        assert to_block.path_distance(first.raw_waypoints(i)) > RADIUS + 2.0
        # ... so the new one is at most as long.
        assert new[i] <= old[i] * (1 + 1e-6)
        if int(out.blocked_edges[i]) == 0:
            # Nothing changed near an edge: the same roadmap, the same path.
            assert float(new[i]) == float(old[i])
            assert np.array_equal(out.waypoints(i), first.waypoints(i))


def test_warm_started_replans_follow_a_moving_start(scene, replanned):
    """Replanning from the goal reuses costs as the start moves along."""
    oracle = ObstacleOracle(scene["new_occ"], 0.5)
    keys = jax.random.split(jax.random.key(3), B)
    steps, previous = [], replanned
    for _ in range(2):
        # Half way along the first (certified) segment of the last path.
        starts = np.array(
            [previous.waypoints(i)[:2].mean(axis=0) for i in range(B)]
        )
        out = replan_batch(
            previous.roadmap,
            scene["new"],
            starts,
            [GOAL] * B,
            keys,
            CONFIG,
            previous_maps=scene["new"],
            radius=RADIUS,
        )
        assert np.asarray(out.success).all()
        steps.append(out)
        previous = out
    # The first move searches from the goal afresh, the second reuses it.
    assert not np.asarray(steps[0].warm_started).any()
    assert np.asarray(steps[1].warm_started).all()
    assert np.asarray(steps[1].sweeps).sum() < np.asarray(steps[0].sweeps).sum()
    out, replanned = steps[1], steps[0]
    for i in range(B):
        rm = one(out.roadmap, i)
        ref = roadmap_dijkstra(rm, 1)
        np.testing.assert_allclose(float(out.plan.cost[i]), ref[0], rtol=1e-5)
        assert oracle.path_distance(out.waypoints(i)) > RADIUS
        # The path to the goal from a point on the old path is no longer
        # than the rest of the old path.
        rest = replanned.plan.raw_waypoints(i)[1:].astype(np.float64)
        rest_len = np.linalg.norm(np.diff(rest, axis=0), axis=1).sum()
        assert float(out.plan.cost[i]) <= rest_len * (1 + 1e-5)


def test_single_replan_equals_batch_and_no_recompile(scene, replanned):
    """replan (one problem) equals replan_batch, bit for bit."""
    keys = jax.random.split(jax.random.key(1), B)
    got = replan(
        one(scene["first"].roadmap, 2),
        scene["new"],
        START,
        GOAL,
        keys[2],
        CONFIG,
        previous_map=scene["map"],
        radius=RADIUS,
    )
    assert np.array_equal(got.waypoints(), replanned.waypoints(2))
    assert float(got.plan.cost) == float(replanned.plan.cost[2])
    assert int(got.plan.status) == int(replanned.plan.status[2])
    # Other maps of the same shape and new traced values: no new compile.
    before = _replan_jit._cache_size()
    again = replan_batch(
        scene["first"].roadmap,
        scene["far"],
        [START] * B,
        [GOAL] * B,
        keys,
        CONFIG,
        previous_maps=scene["new"],
        radius=0.25,
        k=6,
    )
    assert _replan_jit._cache_size() == before
    assert np.asarray(again.success).all()


def test_warm_start_relaxation_gives_dijkstra_costs(scene):
    """relax from upper-bound initial costs gives Dijkstra's costs."""
    rm = one(scene["first"].roadmap, 0)
    ref = roadmap_dijkstra(rm, 0)
    rng = np.random.default_rng(0)
    fin = np.isfinite(ref)
    bound = np.where(rng.random(ref.shape) < 0.5, ref + rng.random(), ref)
    bound[rng.random(ref.shape) < 0.2] = np.inf
    run = jax.jit(lambda g: search.relax(rm.nbr, rm.weight, 0, 1, g_init=g))
    for g0 in (bound, np.full(ref.shape, np.inf)):  # warm, and cold
        got = np.asarray(run(jnp.asarray(g0, jnp.float32)).cost, np.float64)
        assert np.array_equal(np.isfinite(got), fin)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-5)


def test_bad_input_raises_before_tracing(scene):
    rm = one(scene["first"].roadmap, 0)
    new = scene["new"]
    key = jax.random.key(0)
    with pytest.raises(ValueError, match="n_nodes=128"):
        replan(
            rm,
            new,
            START,
            GOAL,
            key,
            ReplanConfig(PlannerConfig(n_nodes=128, k_max=8)),
        )
    with pytest.raises(ValueError, match="batch shape"):
        replan(scene["first"].roadmap, new, START, GOAL, key, CONFIG)
    with pytest.raises(ValueError, match="inside an obstacle"):
        replan(rm, new, (15.25, 11.75), GOAL, key, CONFIG)
    with pytest.raises(ValueError, match="start equals goal"):
        replan(rm, new, START, START, key, CONFIG)
    with pytest.raises(ValueError, match="must be a jaxprm.Roadmap"):
        replan(None, new, START, GOAL, key, CONFIG)
    with pytest.raises(ValueError, match="repair_nodes"):
        ReplanConfig(CONFIG.planner, repair_nodes=300)
    with pytest.raises(ValueError, match="previous_map shape"):
        replan(
            rm,
            new,
            START,
            GOAL,
            key,
            CONFIG,
            previous_map=GridMap.from_occupancy(np.zeros((5, 5), bool)),
        )
    bad = dataclasses.replace(CONFIG, compiler_options={"xla_no_such": 1})
    with pytest.raises(ValueError, match="No such compile option"):
        replan(rm, new, START, GOAL, key, bad)
    assert replan_function(bad.compiler_options)._cache_size() == 0
    with pytest.raises(ValueError, match="must be a mapping or"):
        dataclasses.replace(CONFIG, compiler_options="fast")


def _same_roadmaps(a, b):
    for name in ("nodes", "node_valid", "nbr", "weight", "k_node", "cost"):
        assert np.array_equal(
            np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        ), name


def test_local_recheck_equals_full_recheck(scene):
    """Re-certifying only edges near the change gives the same bits as
    re-certifying all, with clearance-weighted edges too."""
    keys = jax.random.split(jax.random.key(5), B)
    first = plan_batch(
        scene["map"],
        [START] * B,
        [GOAL] * B,
        keys,
        CONFIG.planner,
        radius=RADIUS,
        mu=0.5,
    )
    slots = np.asarray(np.isfinite(first.roadmap.weight)).sum(axis=(1, 2))

    def run(new_map, config):
        return replan_room(
            first.roadmap, new_map, keys, config, scene["map"], mu=0.5
        )

    # In this small room the block in the gap changes the distance field
    # over a fifth of the map; the corner block far less.
    firsts = []
    for new_map, share in ((scene["new"], 0.9), (scene["far"], 0.25)):
        local, full = run(new_map, CONFIG), run(new_map, FULL)
        firsts.append(local)
        assert np.asarray(local.local_recheck).all()
        assert not np.asarray(full.local_recheck).any()
        rechecked = np.asarray(local.rechecked_edges)
        assert (rechecked > 0).all() and (rechecked < share * slots).all()
        if share > 0.5:
            # Several rounds of the local pass, as many as the roadmap
            # with the most near edges needs, in every roadmap.
            assert rechecked.max() > 2 * replanning._RECHECK_ROUND
            assert len(set(rechecked.tolist())) > 1
        assert (np.asarray(full.rechecked_edges) > rechecked).all()
        _same_roadmaps(local.roadmap, full.roadmap)
        for name in ("blocked_edges", "repaired_nodes", "sweeps"):
            assert np.array_equal(
                np.asarray(getattr(local, name)),
                np.asarray(getattr(full, name)),
            ), name
        for name in ("path", "path_count", "status", "cost", "length"):
            assert np.array_equal(
                np.asarray(getattr(local.plan, name)),
                np.asarray(getattr(full.plan, name)),
            ), name
    # A second replan, from a roadmap with repaired rows, on the map with
    # both blocks: its kept edges (repair edges among them) still match.
    both = GridMap.from_occupancy(scene["new_occ"] | scene["far_occ"], 0.5)
    after = firsts[0]  # on scene["new"], with repair nodes placed
    assert (np.asarray(after.repaired_nodes) > 0).all()
    # Its weights, repair edges included, are what a full pass computes.
    again = replan_room(
        after.roadmap, scene["new"], keys, FULL, scene["new"], mu=0.5
    )
    assert np.array_equal(
        np.asarray(again.roadmap.weight)[np.isfinite(after.roadmap.weight)],
        np.asarray(after.roadmap.weight)[np.isfinite(after.roadmap.weight)],
    )
    local, full = (
        replan_room(after.roadmap, both, keys, config, scene["new"], mu=0.5)
        for config in (CONFIG, FULL)
    )
    assert np.asarray(local.local_recheck).all()
    _same_roadmaps(local.roadmap, full.roadmap)
    # On an unchanged map nothing is re-checked and nothing changes.
    same = run(scene["map"], CONFIG)
    assert np.asarray(same.local_recheck).all()
    assert not np.asarray(same.rechecked_edges).any()
    assert np.array_equal(
        np.asarray(same.roadmap.weight), np.asarray(first.roadmap.weight)
    )


def test_local_recheck_only_with_the_certified_map_and_parameters(scene):
    """A previous map that is not the roadmap's, another radius or mu, or
    more changed edges than the capacity: every edge is re-certified."""
    first = scene["first"]
    keys = jax.random.split(jax.random.key(6), B)

    def run(config=CONFIG, previous=scene["map"], roadmaps=first.roadmap, **kw):
        return replan_room(roadmaps, scene["new"], keys, config, previous, **kw)

    assert np.asarray(run().local_recheck).all()
    # (previous_map also places repair samples: compare like with like.)
    # The default's 256 slots are too few for this change.
    for out, reference in (
        (run(previous=scene["far"]), run(FULL, previous=scene["far"])),
        (run(DEFAULT), run(FULL)),
    ):
        assert not np.asarray(out.local_recheck).any()
        _same_roadmaps(out.roadmap, reference.roadmap)
    for out in (run(radius=0.35), run(mu=0.1)):
        assert not np.asarray(out.local_recheck).any()
    # One roadmap of the batch certified on another map: all re-check.
    mixed = [scene["map"]] * (B - 1) + [scene["far"]]
    assert not np.asarray(run(previous=mixed).local_recheck).any()
    with pytest.raises(ValueError, match="recheck_capacity"):
        ReplanConfig(CONFIG.planner, recheck_capacity=-1)
    rm = first.roadmap
    with pytest.raises(ValueError, match="map_key has shape"):
        run(roadmaps=rm._replace(map_key=rm.map_key[:, :1]))
    with pytest.raises(ValueError, match="radius, mu and map_key go together"):
        run(roadmaps=rm._replace(mu=None))
    # The default: off for the smallest batches, else N * K / 8 slots.
    assert DEFAULT.recheck_slots(LOCAL_RECHECK_BATCH - 1) == 0
    assert DEFAULT.recheck_slots(LOCAL_RECHECK_BATCH) == 256 * 8 // 8
    assert CONFIG.recheck_slots(1) == 1024


def test_chunked_replan_equals_one_vmap(scene):
    """B replans in chunks of 2 give the bits of one vmap of all B, repair
    samples included; the local or full re-check is chosen chunk by chunk.
    (The one vmap is the configuration and shapes of the mixed-map replan
    in the test above, so a full run compiles only the chunked one.)"""
    # The last roadmap was certified on another map: its chunk re-checks
    # every edge, the other chunk only those near the change.
    mixed = [scene["map"]] * (B - 1) + [scene["far"]]
    chunked_config = dataclasses.replace(
        CONFIG, planner=dataclasses.replace(CONFIG.planner, batch_chunk=2)
    )
    keys = jax.random.split(jax.random.key(8), B)
    out, whole = (
        replan_room(scene["first"].roadmap, scene["new"], keys, config, mixed)
        for config in (chunked_config, CONFIG)
    )
    assert CONFIG.planner.batch_chunk >= B  # one chunk: a single vmap
    local = np.asarray(out.local_recheck)
    assert local[:2].all() and not local[2:].any()
    assert not np.asarray(whole.local_recheck).any()
    assert np.asarray(out.repaired_nodes).all()
    for name in ("blocked_edges", "repaired_nodes", "warm_started", "sweeps"):
        np.testing.assert_array_equal(
            getattr(out, name), getattr(whole, name), err_msg=name
        )
    for u, v in zip(
        jax.tree.leaves(out.plan), jax.tree.leaves(whole.plan), strict=True
    ):
        np.testing.assert_array_equal(u, v)


def _same_roadmap(a, b):
    for name in a._fields:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            x, y = np.asarray(x), np.asarray(y)
            assert x.dtype == y.dtype and np.array_equal(x, y), name


def test_saved_roadmap_replans_like_the_original(scene, replanned, tmp_path):
    """save_roadmap + load_roadmap: the same bits, and the same replans."""
    path = save_roadmap(tmp_path / "rm.npz", scene["first"].roadmap)
    loaded = load_roadmap(path)
    _same_roadmap(loaded, scene["first"].roadmap)
    keys = jax.random.split(jax.random.key(1), B)
    again = replan_room(loaded, scene["new"], keys, previous=scene["map"])
    for i in range(B):
        assert np.array_equal(again.waypoints(i), replanned.waypoints(i))
    assert np.array_equal(again.plan.cost, replanned.plan.cost)
    assert np.array_equal(again.plan.status, replanned.plan.status)
    # One problem's roadmap, without its search and certification fields.
    bare = one(scene["first"].roadmap, 1)._replace(
        cost=None, parent=None, source=None, radius=None, mu=None, map_key=None
    )
    _same_roadmap(load_roadmap(save_roadmap(tmp_path / "b.npz", bare)), bare)


def test_roadmap_file_errors(scene, tmp_path):
    rm = scene["first"].roadmap
    with pytest.raises(FileNotFoundError, match="no such roadmap file"):
        load_roadmap(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="needs a jaxprm.Roadmap"):
        save_roadmap(tmp_path / "x.npz", {"nodes": rm.nodes})
    with pytest.raises(ValueError, match="nbr has dtype float32"):
        save_roadmap(tmp_path / "x.npz", rm._replace(nbr=rm.weight))
    with pytest.raises(ValueError, match="cost, parent, source go together"):
        save_roadmap(tmp_path / "x.npz", rm._replace(cost=None))
    assert not (tmp_path / "x.npz").exists()

    path = save_roadmap(tmp_path / "rm.npz", rm)
    good = path.read_bytes()
    with pytest.raises(ValueError, match="not a regular file"):
        load_roadmap(tmp_path)
    text = tmp_path / "text.npz"
    text.write_text("nodes: [1, 2]\n")
    with pytest.raises(ValueError, match=r"text.npz: .*not an .npz"):
        load_roadmap(text)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match=r"cut.npz: not a jaxprm roadmap"):
        load_roadmap(cut)
    # Arrays changed on disk (a neighbour index moved), the digest kept.
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    arrays["nbr"] = arrays["nbr"].copy()
    arrays["nbr"][0, 0, 0] = (arrays["nbr"][0, 0, 0] + 1) % 256
    changed = tmp_path / "changed.npz"
    np.savez(changed, **arrays)
    with pytest.raises(ValueError, match="digest does not match"):
        load_roadmap(changed)
    np.savez(changed, **{**arrays, "format": np.array("jaxprm-roadmap-0")})
    with pytest.raises(ValueError, match="format 'jaxprm-roadmap-0'"):
        load_roadmap(changed)
    np.savez(changed, **{k: v for k, v in arrays.items() if k != "format"})
    with pytest.raises(ValueError, match="no format tag"):
        load_roadmap(changed)
    # Any flipped byte is refused or changes nothing (zip metadata).
    rng = np.random.default_rng(0)
    flipped = tmp_path / "flipped.npz"
    refused = 0
    for pos in rng.choice(len(good), size=150, replace=False):
        data = bytearray(good)
        data[pos] ^= 0x5A
        flipped.write_bytes(bytes(data))
        try:
            got = load_roadmap(flipped)
        except ValueError as e:
            assert "flipped.npz: not a jaxprm roadmap file" in str(e)
            refused += 1
            continue
        _same_roadmap(got, rm)
    assert refused > 100


def test_non_finite_endpoints_reach_no_replanned_array(scene, replanned):
    starts, goals = np.array([START] * B), np.array([GOAL] * B)
    starts[0] = (np.inf, 1.0)
    goals[1] = (np.nan, 3.0)
    keys = jax.random.split(jax.random.key(1), B)
    out = replan_batch(
        scene["first"].roadmap,
        scene["new"],
        starts,
        goals,
        keys,
        CONFIG,
        previous_maps=scene["map"],
        radius=RADIUS,
    )
    status = np.asarray(out.plan.status)
    assert status[0] & Status.INVALID_START
    assert status[1] & Status.INVALID_GOAL
    assert not np.asarray(out.plan.success)[:2].any()
    for arr in (out.roadmap.nodes, out.plan.raw_path, out.plan.path):
        assert np.isfinite(np.asarray(arr)).all()
    for got, want in zip(
        jax.tree.leaves(out), jax.tree.leaves(replanned), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(got)[2:], np.asarray(want)[2:])
