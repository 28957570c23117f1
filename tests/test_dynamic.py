"""Time-indexed maps: timed checks against a fine-time oracle, swept window
maps, the time-indexed field and the timed smoother."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracle import ObstacleOracle

from jaxprm import (
    GridMap,
    certify_segments,
    check_timed,
    moving_obstacles,
    sdf_at,
    smooth_timed_path,
    time_trajectory,
    timed_distance,
    timed_map,
    timed_trajectory_cost,
    trajectory_cost,
    window_map,
)
from jaxprm.dynamic import obstacle_centres, window_occupancy

RADIUS = 0.5
DISC = (1.5, [0.0, 10.0], [[20.0, 5.0], [20.0, 35.0]])
BOX = ((1.0, 2.0), [0.0, 4.0, 8.0], [[10.0, 30.0], [10.0, 10.0], [30.0, 10.0]])
SWITCH = 6.0  # the second frame (a new block) holds from here on


def walls(h=40, w=40):
    occ = np.zeros((h, w), bool)
    occ[0] = occ[-1] = occ[:, 0] = occ[:, -1] = True
    return occ


@pytest.fixture(scope="module")
def scene():
    occ = walls()
    occ2 = occ.copy()
    occ2[18:23, 26:29] = True
    frames = [GridMap.from_occupancy(o, 1.0) for o in (occ, occ2)]
    obstacles = moving_obstacles(discs=[DISC], boxes=[BOX])
    tm = timed_map(frames, [0.0, SWITCH], obstacles)
    return tm, [ObstacleOracle(o, 1.0) for o in (occ, occ2)], (occ, occ2)


def oracle_clearance(oracles, q, times, n=6000, n_static=1500):
    """Min over fine time steps of the exact distance to every obstacle."""
    ts = np.linspace(times[0], times[-1], n)
    p = np.stack(
        [np.interp(ts, times, q[:, 0]), np.interp(ts, times, q[:, 1])], -1
    )
    _, knots, centres = DISC
    c = np.stack(
        [np.interp(ts, knots, np.array(centres)[:, k]) for k in (0, 1)], -1
    )
    best = (np.linalg.norm(p - c, axis=1) - DISC[0]).min()
    half, knots, centres = BOX
    c = np.stack(
        [np.interp(ts, knots, np.array(centres)[:, k]) for k in (0, 1)], -1
    )
    gap = np.maximum(np.abs(p - c) - np.array(half), 0.0)
    best = min(best, np.linalg.norm(gap, axis=1).min())
    # The static frames hold still: a coarser (still dense) time grid.
    ts, p = ts[:: n // n_static], p[:: n // n_static]
    for frame, sel in ((0, ts <= SWITCH), (1, ts >= SWITCH)):
        if sel.any():
            best = min(best, oracles[frame].distance(p[sel]).min())
    return best


def test_timed_check_keeps_clear_at_every_sampled_time(scene):
    tm, oracles, _ = scene
    rng = np.random.default_rng(0)
    m = 12
    paths, all_times = [], []
    for _ in range(32):
        # A random polyline across the room, timed at a random speed/start.
        xs = np.sort(rng.uniform(4.0, 36.0, m))
        ys = np.clip(20.0 + np.cumsum(rng.normal(0, 1.5, m)), 4.0, 36.0)
        q = np.stack([xs, ys], -1).astype(np.float32)
        speed, t0 = rng.uniform(1.0, 8.0), rng.uniform(-6.0, 12.0)
        paths.append(q)
        all_times.append(time_trajectory(jnp.asarray(q), m, speed, t0))
    paths = jnp.asarray(np.stack(paths))
    all_times = jnp.stack(all_times)
    run = jax.jit(jax.vmap(lambda q, t: check_timed(tm, q, m, t, RADIUS)))
    res = run(paths, all_times)
    ok = np.asarray(res.ok)
    assert 5 <= ok.sum() <= len(ok) - 5  # both outcomes occur
    for i in range(len(ok)):
        d = oracle_clearance(
            oracles,
            np.asarray(paths[i], float),
            np.asarray(all_times[i], float),
        )
        if ok[i]:
            assert d > RADIUS, (i, d)
        # Every segment flagged free keeps clear on its own time span too.
        assert bool(ok[i]) == bool(np.asarray(res.free[i]).all())
    # One problem alone equals its row of the batch (vmap vs loop).
    one = jax.jit(lambda q, t: check_timed(tm, q, m, t, RADIUS))
    for i in (0, 7):
        got = one(paths[i], all_times[i])
        assert np.array_equal(np.asarray(got.free), np.asarray(res.free[i]))


def test_a_jump_is_checked_whole_at_its_instant():
    # Equal times: the robot is on all of the segment at that instant.
    occ = walls()
    occ[:, 20] = True  # a wall across the room, x in [20, 21]
    across = jnp.asarray([[10.0, 15.0], [30.0, 15.0]])
    along = jnp.asarray([[10.0, 15.0], [10.0, 25.0]])
    now = jnp.asarray([1.0, 1.0])
    walled = timed_map(GridMap.from_occupancy(occ, 1.0))
    check = jax.jit(check_timed)
    assert not bool(check(walled, across, 2, now, RADIUS).ok)
    assert bool(check(walled, along, 2, now, RADIUS).ok)
    # A disc standing at (10, 20) until t = 2, then gone to (35, 35).
    disc = moving_obstacles(
        discs=[(1.0, [2.0, 2.0], [[10.0, 20.0], [35.0, 35.0]])]
    )
    tm = timed_map(GridMap.from_occupancy(walls(), 1.0), None, disc)
    assert not bool(check(tm, along, 2, now, RADIUS).ok)
    assert bool(check(tm, along, 2, now + 2.5, RADIUS).ok)
    # At the disc's own jump (t = 2) both of its places hold.
    assert not bool(check(tm, along, 2, now + 1.0, RADIUS).ok)


def test_times_beyond_the_float32_range_are_refused():
    grid = GridMap.from_occupancy(walls(), 1.0)
    far = 1.7e9  # an epoch timestamp: float32 rounds it by 64 s
    with pytest.raises(ValueError, match="frame time 1.7e.09 s is beyond"):
        timed_map([grid, grid], [0.0, far])
    with pytest.raises(ValueError, match="obstacle 0: knot time"):
        moving_obstacles(discs=[(1.0, [far], [[5.0, 5.0]])])
    tm = timed_map(grid)
    with pytest.raises(ValueError, match="window time"):
        window_occupancy(tm, far, far + 1.0)
    q = jnp.asarray([[5.0, 5.0], [6.0, 5.0]])
    ok = jax.jit(check_timed)
    assert bool(ok(tm, q, 2, jnp.asarray([1.0, 2.0]), RADIUS).ok)
    assert not bool(ok(tm, q, 2, jnp.asarray([far, far + 1.0]), RADIUS).ok)


def test_static_timed_check_equals_the_segment_certificate():
    occ = walls()
    occ[10:30, 19:21] = True
    grid = GridMap.from_occupancy(occ, 1.0)
    tm = timed_map(grid)
    q = jnp.asarray(
        [[5.0, 5.0], [15.0, 35.0], [25.0, 34.0], [35.0, 5.0], [12.0, 20.0]]
    )
    t = time_trajectory(q, 5, 2.0)
    run = jax.jit(lambda c: check_timed(tm, q, c, t, RADIUS))
    got = run(5)
    ref = jax.jit(certify_segments)(grid, q[:-1], q[1:], RADIUS)
    assert np.array_equal(np.asarray(got.free), np.asarray(ref.free))
    assert not bool(got.ok)
    assert bool(run(3).ok)


def test_window_map_covers_everything_the_obstacles_sweep(scene):
    tm, _, (occ, occ2) = scene
    t0, t1 = 3.0, 7.0
    win = window_occupancy(tm, t0, t1)
    assert (win >= occ).all() and (win >= occ2).all()  # both frames hold
    rng = np.random.default_rng(1)
    ts = rng.uniform(t0, t1, 400)
    centres = np.asarray(obstacle_centres(tm.obstacles, ts))  # [400, 2, 2]
    # Random points of each shape at random times of the window.
    ang = rng.uniform(0, 2 * np.pi, 400)
    rad = DISC[0] * np.sqrt(rng.uniform(0, 1, 400))
    disc_pts = (
        centres[:, 0] + np.stack([np.cos(ang), np.sin(ang)], -1) * rad[:, None]
    )
    box_pts = centres[:, 1] + rng.uniform(-1, 1, (400, 2)) * np.array(BOX[0])
    for pts in (disc_pts, box_pts):
        col = np.floor(pts[:, 0]).astype(int)
        row = 39 - np.floor(pts[:, 1]).astype(int)
        assert win[row, col].all()
    # Outside the window the box is elsewhere: a cell it never reaches then.
    assert not window_occupancy(tm, 9.0, 12.0)[10, 10]
    grid = window_map(tm, t0, t1)
    assert np.array_equal(np.asarray(grid.occupancy), win)


def test_window_map_keeps_both_places_of_a_jump():
    # The disc runs (30, 5) -> (30, 25) over [0, 5], then jumps to (10, 15).
    disc = (1.0, [0.0, 5.0, 5.0, 10.0], [[30, 5], [30, 25], [10, 15], [10, 15]])
    tm = timed_map(
        GridMap.from_occupancy(walls(), 1.0), None, moving_obstacles([disc])
    )
    for t0, t1 in ((0.0, 10.0), (0.0, 5.0), (5.0, 6.0)):
        win = window_occupancy(tm, t0, t1)
        for t in np.linspace(t0, t1, 101):
            for c in np.asarray(obstacle_centres(tm.obstacles, t))[:1]:
                assert win[39 - int(np.floor(c[1])), int(np.floor(c[0]))]
        # The jump's far end counts from the instant it happens.
        assert win[39 - 15, 10] == (t1 >= 5.0)
    assert window_occupancy(tm, 0.0, 10.0)[39 - 20, 30]  # passed at t = 3.75


def test_timed_distance_is_the_frame_field_and_the_exact_obstacles(scene):
    tm, _, (occ, occ2) = scene
    rng = np.random.default_rng(2)
    xy = rng.uniform(2.0, 38.0, (64, 2)).astype(np.float32)
    t = rng.uniform(-2.0, 12.0, 64).astype(np.float32)
    got = np.asarray(jax.jit(timed_distance)(tm, xy, t))
    grids = [GridMap.from_occupancy(o, 1.0) for o in (occ, occ2)]
    fields = [np.asarray(jax.jit(sdf_at)(g, xy)) for g in grids]
    centres = np.asarray(jax.jit(obstacle_centres)(tm.obstacles, t))
    for i in range(64):
        ref = float(fields[int(t[i] >= SWITCH)][i])
        c = centres[i]
        ref = min(ref, np.linalg.norm(xy[i] - c[0]) - DISC[0])
        q = np.abs(xy[i] - c[1]) - np.array(BOX[0])
        box = np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0)
        ref = min(ref, box)
        np.testing.assert_allclose(got[i], ref, rtol=1e-5, atol=1e-5)


def test_time_trajectory_is_arc_length_over_speed():
    q = jnp.asarray([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0], [9.0, 9.0]])
    t = np.asarray(time_trajectory(q, 3, 2.0, 1.0))
    np.testing.assert_allclose(t, [1.0, 3.5, 6.5, 6.5], rtol=1e-6)


def test_timed_smoother_uses_the_time_indexed_field(scene):
    _, oracles, (occ, _) = scene
    static = GridMap.from_occupancy(occ, 1.0)
    tm = timed_map(static, None, moving_obstacles(discs=[DISC]))
    # A path that meets the disc halfway (it crosses x = 20 at t = 5, when
    # the disc is at (20, 20)), timed at 3 m/s from t = 0.
    q0 = np.linspace([5.0, 21.0], [35.0, 19.0], 24).astype(np.float32)
    speed = 3.0
    check = jax.jit(lambda q, t: check_timed(tm, q, 24, t, RADIUS))
    assert not bool(check(q0, time_trajectory(q0, 24, speed)).ok)
    run = jax.jit(
        lambda q: smooth_timed_path(
            q, tm, speed=speed, steps=100, radius=RADIUS + 0.3
        )
    )
    out = run(jnp.asarray(q0))
    assert float(out.cost_after) < float(out.cost_before)
    assert np.array_equal(np.asarray(out.waypoints)[[0, -1]], q0[[0, -1]])
    t = time_trajectory(out.waypoints, 24, speed)
    assert bool(check(out.waypoints, t).ok)
    # The oracle agrees: clear of the walls and of the disc at every time.
    q, t = np.asarray(out.waypoints, float), np.asarray(t, float)
    ts = np.linspace(t[0], t[-1], 6000)
    p = np.stack([np.interp(ts, t, q[:, 0]), np.interp(ts, t, q[:, 1])], -1)
    _, knots, centres = DISC
    c = np.stack(
        [np.interp(ts, knots, np.array(centres)[:, k]) for k in (0, 1)], -1
    )
    assert (np.linalg.norm(p - c, axis=1) - DISC[0]).min() > RADIUS
    assert oracles[0].distance(p).min() > RADIUS
    # The cost and its gradient are finite, and with one static frame and
    # no obstacles the timed cost is the static one.
    g = jax.jit(
        jax.grad(
            lambda p: timed_trajectory_cost(p, tm, speed=speed, radius=RADIUS)
        )
    )(jnp.asarray(q0))
    assert np.isfinite(np.asarray(g)).all()
    a = jax.jit(
        lambda q, m: timed_trajectory_cost(q, m, speed=1.0, radius=0.2)
    )(q0, timed_map(static))
    b = jax.jit(lambda q, m: trajectory_cost(q, m, radius=0.2))(q0, static)
    np.testing.assert_allclose(float(a), float(b), rtol=1e-6)


def test_bad_input_raises():
    grid = GridMap.from_occupancy(walls(), 1.0)
    with pytest.raises(ValueError, match="increasing"):
        timed_map([grid, grid], [1.0, 1.0])
    with pytest.raises(ValueError, match="need their times"):
        timed_map([grid, grid])
    with pytest.raises(ValueError, match="must not decrease"):
        moving_obstacles(discs=[(1.0, [2.0, 1.0], [[0, 0], [1, 1]])])
    with pytest.raises(ValueError, match=r"\[K\] and \[K, 2\]"):
        moving_obstacles(discs=[(1.0, [0.0, 1.0], [[0, 0]])])
    with pytest.raises(ValueError, match="sizes must be >= 0"):
        moving_obstacles(boxes=[((-1.0, 1.0), [0.0], [[0, 0]])])
    with pytest.raises(ValueError, match="half sizes two, got shape \\(3,\\)"):
        moving_obstacles(boxes=[((1.0, 1.0, 1.0), [0.0], [[0, 0]])])
    with pytest.raises(ValueError, match="radius must be one number"):
        moving_obstacles(discs=[([1.0, 2.0], [0.0], [[0, 0]])])
    with pytest.raises(ValueError, match=r"centres \(1, 3\) must be"):
        moving_obstacles(discs=[(1.0, [0.0], [[0, 0, 0]])])
    for speed in (0.0, -1.0, float("nan"), np.array(0.0), np.ones(2)):
        with pytest.raises(ValueError, match="must be finite and > 0"):
            time_trajectory(jnp.zeros((3, 2)), 3, speed)
    for shape in ((3,), (3, 3), (0, 2), (2, 3, 2)):
        with pytest.raises(ValueError, match="must have shape \\[M, 2\\]"):
            time_trajectory(jnp.zeros(shape), 1, 1.0)
    # A traced speed is the caller's to check: no error, the same times.
    traced = jax.jit(lambda v: time_trajectory(jnp.ones((3, 2)), 3, v))(2.0)
    assert np.array_equal(traced, time_trajectory(jnp.ones((3, 2)), 3, 2.0))
    with pytest.raises(ValueError, match="timed must be a TimedMap"):
        check_timed(grid, jnp.zeros((3, 2)), 3, jnp.arange(3.0), 0.5)
    with pytest.raises(ValueError, match="timed must be a TimedMap"):
        smooth_timed_path(jnp.zeros((3, 2)), grid, speed=1.0)
    tm = timed_map(grid)
    for kw, text in (
        (dict(softness=0.0), "softness=0 must be finite and > 0"),
        (dict(radius=float("nan")), "radius=nan must be finite and >= 0"),
        (dict(weights=(1.0, 1.0, -2.0)), "weights.curvature=-2"),
    ):
        with pytest.raises(ValueError, match=text):
            timed_trajectory_cost(jnp.zeros((3, 2)), tm, speed=1.0, **kw)
    with pytest.raises(ValueError, match="obstacles must be MovingObstacles"):
        timed_map(grid, None, [DISC])
    with pytest.raises(ValueError, match=r"needs a single \(unbatched\)"):
        trajectory_cost(
            jnp.zeros((3, 2)), jax.tree.map(lambda x: x[None], grid)
        )
    tm = timed_map(grid)
    q = jnp.zeros((4, 2))
    with pytest.raises(ValueError, match="times has shape"):
        check_timed(tm, q, 4, jnp.zeros((3,)), 0.5)
    with pytest.raises(ValueError, match="empty"):
        window_occupancy(tm, 2.0, 1.0)
