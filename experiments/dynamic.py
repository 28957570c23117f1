"""Dynamic warehouse: pallets and moving robots change the map over time.

One command runs everything and writes experiments/results/dynamic/::

    python experiments/dynamic.py [--robots 8] [--steps 24] [--quick]

1. Benchmark. The reference problem (warehouse, N = 1000, k = 10, radius
   0.5 m) is planned with `keep_roadmap=True`; then a pallet (6 x 6 m) is
   dropped on the middle of the found path (a local change that blocks
   it). On the new map `replan_batch` (repair_nodes = 32, warm start) and
   `plan_batch` from scratch are timed, median of `--repeats` calls after
   compilation (replan and scratch calls alternating), for the default
   gradient smoothing and for smoothing="none" (the roadmap part alone),
   at batch 1, at the scenario's batch and at batch 64 (each problem the
   reference one with its own key).
2. Scenario. A batch of robots crosses the warehouse at 5 m/s while
   pallets are dropped into and taken from the aisles and shelves (grid
   frames of a `TimedMap`) and AGVs (discs of radius 1.5 m, 2 m/s) shuttle
   along the main aisles (`MovingObstacles`, exact). Every `--dt` seconds
   each robot replans from where it is (`replan_batch` on the map of the
   next 2 s, the previous map given for freed cells), the same problems
   are also planned from scratch (time and length compared), and each
   robot drives the next dt seconds of its path only if `check_timed`
   certifies that piece against the time-indexed field (pallets and AGVs
   at the moment it passes); otherwise the time-indexed smoother
   (`smooth_timed_path`) is tried, else the robot waits (if waiting is
   certified) or stops. Every executed piece is checked again by an
   independent numpy oracle at 0.05 s steps.
3. Writes dynamic.md (tables), dynamic.csv (one row per step and robot),
   benchmark.csv and dynamic.gif (the run, matplotlib PillowWriter).

`--quick` runs 4 robots, 10 steps and 9 repeats, batch 1 benchmark only
with the default smoothing plus smoothing="none" at the scenario batch
and at batch 64.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxprm
from jaxprm import GridMap, PlannerConfig, ReplanConfig
from jaxprm.dynamic import obstacle_centres, window_occupancy
from jaxprm.planner import _host_clearance

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from bench import cpu_model  # noqa: E402  (experiments/ is on the path)
from oracle import ObstacleOracle  # noqa: E402
from script_support import positive_int  # noqa: E402

MAP = ROOT / "maps/warehouse.yaml"
OUT = ROOT / "experiments/results/dynamic"
RADIUS = 0.5
SPEED = 5.0  # robots, m/s
AGV_SPEED = 2.0
AGV_RADIUS = 1.5
HORIZON = 2.0  # s, AGVs swept into the planning map
N_NODES, K = 1000, 10
REPAIR = 32
BIG_BATCH = 64

# (start, goal) in world metres; robot 0 is the reference problem.
PAIRS = [
    ((50.5, 499.5), (847.5, 49.5)),
    ((847.5, 499.5), (50.5, 49.5)),
    ((80.5, 279.5), (820.5, 279.5)),
    ((820.5, 150.5), (80.5, 400.5)),
    ((350.5, 40.5), (555.5, 510.5)),
    ((555.5, 40.5), (350.5, 510.5)),
    ((120.5, 120.5), (780.5, 420.5)),
    ((780.5, 120.5), (120.5, 420.5)),
]
# AGV shuttles: (x0, y0) <-> (x1, y1), first leg starting at a phase (s).
AGVS = [
    ((170.0, 279.5), (740.0, 279.5), 0.0),
    ((350.0, 20.0), (350.0, 530.0), 60.0),
    ((555.0, 20.0), (555.0, 530.0), 130.0),
    ((170.0, 15.0), (740.0, 15.0), 40.0),
    ((170.0, 535.0), (740.0, 535.0), 200.0),
    ((455.0, 270.0), (455.0, 20.0), 0.0),
]
# Pallet events: world box (x0, y0, x1, y1), present from t_on to t_off.
PALLETS = [
    ((440.0, 266.0, 452.0, 292.0), 20.0, 140.0),  # in the main aisle
    ((343.0, 140.0, 357.0, 148.0), 30.0, 400.0),  # vertical aisle
    ((548.0, 300.0, 562.0, 306.0), 50.0, 400.0),  # vertical aisle
    ((600.0, 268.0, 612.0, 290.0), 80.0, 400.0),  # main aisle, later
    ((230.0, 250.0, 260.0, 262.0), 0.0, 400.0),  # at a cross aisle
]
# Shelf slots emptied (pallets picked): world box cleared from t0 to t1,
# which opens new passages through the shelf rows (freed cells).
SHELF_GAPS = [
    ((225.0, 430.0, 235.0, 505.0), 30.0, 400.0),
    ((600.0, 60.0, 612.0, 200.0), 50.0, 400.0),
]


def machine() -> str:
    return (
        f"{cpu_model()}, {os.cpu_count()} CPU cores (shared with other "
        f"jobs), jax {jax.__version__} on {jax.devices()[0].platform}"
    )


def alternating_median_ms(fns, repeats):
    """Median wall time (ms) of each fn() over repeats, after one warm call
    each; the calls alternate, so a change in the machine's load reaches
    every fn alike."""
    for fn in fns:
        jax.block_until_ready(fn())
    runs = [[] for _ in fns]
    for _ in range(repeats):
        for fn, times in zip(fns, runs, strict=True):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times.append(time.perf_counter() - t0)
    return [1e3 * statistics.median(times) for times in runs]


def box_cells(occ, box, value=True):
    """Sets the cells covered by a world box (1 m cells, origin 0)."""
    h = occ.shape[0]
    x0, y0, x1, y1 = box
    c0, c1 = int(math.floor(x0)), int(math.ceil(x1))
    r0, r1 = h - int(math.ceil(y1)), h - int(math.floor(y0))
    occ[max(r0, 0) : r1, max(c0, 0) : c1] = value


# ----------------------------------------------------------------------------
# 1. Benchmark: replan after a local change vs plan from scratch.


def benchmark(grid_map, start, goal, batch, smoothing, repeats):
    config = PlannerConfig(
        n_nodes=N_NODES, k_max=K, keep_roadmap=True, smoothing=smoothing
    )
    rcfg = ReplanConfig(config, repair_nodes=REPAIR)
    keys = jax.random.split(jax.random.key(0), batch)
    starts, goals = [start] * batch, [goal] * batch
    t0 = time.perf_counter()
    first = jaxprm.plan_batch(
        grid_map, starts, goals, keys, config, radius=RADIUS
    )
    jax.block_until_ready(first)
    compile_plan = time.perf_counter() - t0
    # The local change: a 6 x 6 m pallet on the middle of path 0.
    path = first.waypoints(0)
    arc = np.concatenate(
        [[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    )
    mid = np.array([np.interp(arc[-1] / 2, arc, path[:, k]) for k in (0, 1)])
    occ = np.asarray(grid_map.occupancy).copy()
    box_cells(occ, (mid[0] - 3, mid[1] - 3, mid[0] + 3, mid[1] + 3))
    new_map = GridMap.from_occupancy(occ, 1.0)
    rkeys = jax.random.split(jax.random.key(1), batch)

    def run_replan():
        return jaxprm.replan_batch(
            first.roadmap,
            new_map,
            starts,
            goals,
            rkeys,
            rcfg,
            previous_maps=grid_map,
            radius=RADIUS,
        )

    def run_scratch():
        return jaxprm.plan_batch(
            new_map, starts, goals, rkeys, config, radius=RADIUS
        )

    t0 = time.perf_counter()
    out = jax.block_until_ready(run_replan())
    compile_replan = time.perf_counter() - t0
    scratch = jax.block_until_ready(run_scratch())
    replan_ms, scratch_ms = (
        t / batch
        for t in alternating_median_ms([run_replan, run_scratch], repeats)
    )
    ok_r = np.asarray(out.success)
    ok_s = np.asarray(scratch.success)
    oracle = ObstacleOracle(occ, 1.0)
    clear = min(
        oracle.path_distance(out.waypoints(i), 0.05)
        for i in np.nonzero(ok_r)[0]
    )
    return dict(
        batch=batch,
        smoothing=smoothing,
        replan_ms=replan_ms,
        scratch_ms=scratch_ms,
        speedup=scratch_ms / replan_ms,
        replan_success=f"{ok_r.sum()}/{batch}",
        scratch_success=f"{ok_s.sum()}/{batch}",
        replan_length=float(np.mean(np.asarray(out.plan.length)[ok_r])),
        scratch_length=float(np.mean(np.asarray(scratch.length)[ok_s])),
        blocked_edges=float(np.mean(np.asarray(out.blocked_edges))),
        rechecked=(
            f"{np.mean(np.asarray(out.rechecked_edges)):.0f} near the change"
            if np.asarray(out.local_recheck).all()
            else "all"
        ),
        sweeps_replan=float(np.mean(np.asarray(out.sweeps))),
        sweeps_scratch=float(np.mean(np.asarray(scratch.sweeps))),
        warm=bool(np.asarray(out.warm_started).all()),
        oracle_clearance=clear,
        compile_plan_s=compile_plan,
        compile_replan_s=compile_replan,
    )


# ----------------------------------------------------------------------------
# 2. The scenario.


def shuttle_knots(a, b, phase, t_end):
    """Knot times and centres of a back-and-forth shuttle a <-> b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    leg = np.linalg.norm(b - a) / AGV_SPEED
    # Position at t = 0 is where the shuttle would be after `phase` s.
    times, centres = [], []
    t, at_a = -(phase % (2 * leg)), True
    while t <= t_end + 2 * leg:
        times.append(t)
        centres.append(a if at_a else b)
        t += leg
        at_a = not at_a
    return np.array(times), np.array(centres)


def build_world(grid_map, t_end):
    """The TimedMap of the scenario: pallet frames plus AGV discs."""
    static = np.asarray(grid_map.occupancy)
    events = PALLETS + SHELF_GAPS
    cuts = sorted({0.0} | {t for _, a, b in events for t in (a, b)})
    cuts = [t for t in cuts if 0.0 <= t < t_end]
    frames = []
    for i, t in enumerate(cuts):
        t_next = cuts[i + 1] if i + 1 < len(cuts) else t_end
        occ = static.copy()
        for box, on, off in SHELF_GAPS:
            if on <= t and off >= t_next:  # empty during all of [t, t_next]
                box_cells(occ, box, False)
        for box, on, off in PALLETS:
            if on < t_next and off > t:  # present during [t, t_next]
                box_cells(occ, box)
        frames.append(occ)
    discs = []
    for a, b, phase in AGVS:
        times, centres = shuttle_knots(a, b, phase, t_end)
        discs.append((AGV_RADIUS, times, centres))
    obstacles = jaxprm.moving_obstacles(discs=discs)
    return jaxprm.timed_map(np.stack(frames), cuts, obstacles)


def free_point(occ, xy):
    """xy nudged (spiral search) until it keeps 2 m of clearance."""
    xy = np.asarray(xy, float)
    for r in range(0, 40):
        for ang in np.linspace(0, 2 * np.pi, 8 * r + 1, endpoint=False):
            p = xy + r * np.array([np.cos(ang), np.sin(ang)])
            d = _host_clearance(occ, 1.0, np.zeros(2), p[None], 8.0)[0]
            if d > 2.0:
                return p
    raise RuntimeError(f"no free point near {xy}")


def advance(path, distance):
    """The piece of a polyline within `distance` of its start (n, 2)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if distance >= arc[-1]:
        return path.copy(), True
    k = int(np.searchsorted(arc, distance, side="right"))
    f = (distance - arc[k - 1]) / max(seg[k - 1], 1e-12)
    end = path[k - 1] + f * (path[k] - path[k - 1])
    return np.concatenate([path[:k], end[None]]), False


def pad(points, m):
    out = np.repeat(points[-1:], m, axis=0)
    out[: len(points)] = points
    return out


def piece_times(piece, t0):
    """Times of a piece driven at SPEED from t0 (host side)."""
    seg = np.linalg.norm(np.diff(piece, axis=0), axis=1)
    return t0 + np.concatenate([[0.0], np.cumsum(seg)]) / SPEED


def oracle_motion(world, oracles, cuts, piece, times, dt_sample=0.05):
    """Min exact clearance of a timed piece, at dt_sample steps (numpy)."""
    ts = np.arange(times[0], times[-1] + 1e-9, dt_sample)
    p = np.stack([np.interp(ts, times, piece[:, k]) for k in (0, 1)], -1)
    c = np.asarray(obstacle_centres(world.obstacles, ts), float)
    d_agv = (np.linalg.norm(p[:, None] - c, axis=-1) - AGV_RADIUS).min()
    frame = np.clip(np.searchsorted(cuts, ts, side="right") - 1, 0, None)
    d_static = min(
        oracles(f).distance(p[frame == f]).min() for f in np.unique(frame)
    )
    return min(d_agv, d_static)


def scenario(grid_map, robots, steps, dt, out_rows):
    t_end = steps * dt + 60.0
    world = build_world(grid_map, t_end)
    cuts = np.asarray(world.times, float)
    frame_occ = np.asarray(world.frames.occupancy)
    cache = {}

    def oracles(f):
        if f not in cache:
            cache[f] = ObstacleOracle(frame_occ[f], 1.0)
        return cache[f]

    static = np.asarray(grid_map.occupancy)
    pairs = PAIRS[:robots]
    starts = np.array([free_point(static, s) for s, _ in pairs])
    goals = np.array([free_point(static, g) for _, g in pairs])
    config = PlannerConfig(n_nodes=N_NODES, k_max=K, keep_roadmap=True)
    rcfg = ReplanConfig(config, repair_nodes=REPAIR)
    m_check = config.num_waypoints + 2
    check = jax.jit(
        jax.vmap(
            lambda q, c, t: jaxprm.check_timed(world, q, c, t, RADIUS),
        )
    )
    timing = jax.jit(
        jax.vmap(lambda q, c, t0: jaxprm.time_trajectory(q, c, SPEED, t0))
    )
    resample = jax.jit(
        jax.vmap(jaxprm.resample_path, in_axes=(0, 0, None)),
        static_argnums=2,
    )
    smooth = jax.jit(
        jax.vmap(
            lambda q, t0: (
                jaxprm.smooth_timed_path(
                    q, world, speed=SPEED, t0=t0, radius=RADIUS + 0.5
                ).waypoints
            )
        )
    )

    key = jax.random.key(7)
    pos = starts.copy()
    done = np.zeros(robots, bool)
    stopped = np.zeros(robots, bool)
    frames_out = []
    prev_map, roadmaps = None, None
    for step in range(steps):
        t = step * dt
        # Built (and its distance field computed) before any timing.
        grid = jax.block_until_ready(
            GridMap.from_occupancy(window_occupancy(world, t, t + HORIZON), 1.0)
        )
        key, k_plan = jax.random.split(key)
        keys = jax.random.split(k_plan, robots)
        active = ~done & ~stopped
        t0 = time.perf_counter()
        scratch = jax.block_until_ready(
            jaxprm.plan_batch(grid, pos, goals, keys, config, radius=RADIUS)
        )
        scratch_s = time.perf_counter() - t0
        if roadmaps is None:
            result, replan_s, warm = scratch, math.nan, np.zeros(robots, bool)
            blocked = np.zeros(robots)
        else:
            t0 = time.perf_counter()
            rep = jax.block_until_ready(
                jaxprm.replan_batch(
                    roadmaps,
                    grid,
                    pos,
                    goals,
                    keys,
                    rcfg,
                    previous_maps=prev_map,
                    radius=RADIUS,
                )
            )
            replan_s = time.perf_counter() - t0
            result, warm = rep.plan, np.asarray(rep.warm_started)
            blocked = np.asarray(rep.blocked_edges)
            # A robot whose replan failed keeps the fresh plan's roadmap.
            ok = np.asarray(result.success)
            keep = jnp.asarray(ok)

            def pick(a, b, keep=keep):
                shape = (-1,) + (1,) * (a.ndim - 1)
                return jnp.where(jnp.reshape(keep, shape), a, b)

            roadmaps_new = jax.tree.map(pick, rep.roadmap, scratch.roadmap)
        success = np.asarray(result.success)
        paths = [result.waypoints(i) for i in range(robots)]
        # Fall back to the scratch plan where the replan found nothing.
        for i in range(robots):
            if not success[i] and bool(scratch.success[i]):
                paths[i] = scratch.waypoints(i)
        roadmaps = scratch.roadmap if roadmaps is None else roadmaps_new
        prev_map = grid

        # Drive dt seconds if the timed check certifies it.
        pieces, finished = [], []
        for i in range(robots):
            if active[i] and len(paths[i]) >= 2:
                piece, fin = advance(paths[i].astype(float), SPEED * dt)
            else:
                piece, fin = np.stack([pos[i], pos[i]]), False
            pieces.append(piece)
            finished.append(fin)
        q = np.stack([pad(p, m_check) for p in pieces]).astype(np.float32)
        counts = np.array([len(p) for p in pieces], np.int32)
        times = timing(q, counts, np.full(robots, t, np.float32))
        res = check(q, counts, times)
        ok = np.asarray(res.ok)
        # Where it fails: the time-indexed smoother on the whole path.
        smoothed = np.zeros(robots, bool)
        if not ok[active].all():
            full = np.stack(
                [
                    pad(p if len(p) else pos[i][None], m_check)
                    for i, p in enumerate(paths)
                ]
            ).astype(np.float32)
            n_full = np.array([max(len(p), 1) for p in paths], np.int32)
            full = resample(full, n_full, config.num_waypoints)
            better = np.asarray(smooth(full, np.full(robots, t, np.float32)))
            for i in np.nonzero(active & ~ok)[0]:
                piece, fin = advance(better[i].astype(float), SPEED * dt)
                qi = pad(piece, m_check).astype(np.float32)[None]
                ci = np.array([len(piece)], np.int32)
                ti = timing(qi, ci, np.array([t], np.float32))
                if bool(check(qi, ci, ti).ok[0]):
                    pieces[i], finished[i], ok[i] = piece, fin, True
                    smoothed[i] = True
        waited = np.zeros(robots, bool)
        for i in np.nonzero(active & ~ok)[0]:
            # Wait in place if that is certified, else stop.
            qi = pad(np.stack([pos[i], pos[i]]), m_check).astype(np.float32)
            ti = np.full((1, m_check), t + dt, np.float32)
            ti[0, 0] = t
            if bool(check(qi[None], np.array([2], np.int32), ti).ok[0]):
                waited[i] = True
                pieces[i] = np.stack([pos[i], pos[i]])
            else:
                stopped[i] = True
        clearance = np.full(robots, np.nan)
        for i in np.nonzero(active)[0]:
            if stopped[i]:
                continue
            if waited[i]:
                times_i = np.array([t, t + dt])
            else:
                times_i = piece_times(pieces[i], t)
            clearance[i] = oracle_motion(
                world, oracles, cuts, pieces[i], times_i
            )
        length_r = np.asarray(result.length)
        length_s = np.asarray(scratch.length)
        for i in range(robots):
            if not active[i]:
                continue
            out_rows.append(
                dict(
                    step=step,
                    t=t,
                    robot=i,
                    replan_ms_per_robot=1e3 * replan_s / robots,
                    scratch_ms_per_robot=1e3 * scratch_s / robots,
                    warm=bool(warm[i]),
                    blocked_edges=int(blocked[i]),
                    replan_success=bool(success[i]),
                    scratch_success=bool(scratch.success[i]),
                    replan_length=float(length_r[i]),
                    scratch_length=float(length_s[i]),
                    timed_ok=bool(ok[i]) and not waited[i],
                    timed_smoothed=bool(smoothed[i]),
                    waited=bool(waited[i]),
                    stopped=bool(stopped[i]),
                    oracle_clearance=float(clearance[i]),
                )
            )
        frames_out.append(
            dict(
                t=t,
                pos=pos.copy(),
                paths=[p.copy() for p in paths],
                active=active.copy(),
                agv=np.asarray(obstacle_centres(world.obstacles, t)),
                occ=window_occupancy(world, t, t),
            )
        )
        for i in range(robots):
            if active[i] and not waited[i] and not stopped[i]:
                pos[i] = pieces[i][-1]
                done[i] |= finished[i]
        if (done | stopped).all():
            break
    return frames_out, starts, goals, world


def animate(frames, goals, static, path):
    from matplotlib.animation import PillowWriter
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    ax = fig.add_axes((0, 0, 1, 0.94))
    h, w = static.shape
    colours = [
        "tab:blue",
        "tab:orange",
        "tab:green",
        "tab:purple",
        "tab:brown",
        "tab:pink",
        "tab:olive",
        "tab:cyan",
    ]
    writer = PillowWriter(fps=2)
    trails = [[] for _ in goals]
    with writer.saving(fig, str(path), dpi=100):
        for fr in frames:
            ax.clear()
            ax.set_axis_off()
            # Black: static; grey: pallets; white: free (emptied slots too).
            img = np.where(fr["occ"], np.where(static, 0.15, 0.55), 1.0)
            ax.imshow(
                img[::2, ::2],
                cmap="gray",
                vmin=0,
                vmax=1,
                extent=(0, w, 0, h),
                origin="upper",
                interpolation="nearest",
            )
            for c in fr["agv"]:
                ax.add_patch(Circle(c, 6.0, color="red", zorder=5))
            for i, g in enumerate(goals):
                col = colours[i % len(colours)]
                trails[i].append(fr["pos"][i].copy())
                tr = np.array(trails[i])
                ax.plot(tr[:, 0], tr[:, 1], color=col, lw=1.5)
                if fr["active"][i] and len(fr["paths"][i]):
                    p = fr["paths"][i]
                    ax.plot(p[:, 0], p[:, 1], color=col, lw=0.6, ls="--")
                ax.plot(*fr["pos"][i], "o", color=col, ms=4)
                ax.plot(*g, "*", color=col, ms=6)
            ax.set_xlim(0, w)
            ax.set_ylim(0, h)
            fig.suptitle(
                f"t = {fr['t']:.0f} s   (red: AGVs, drawn 4x; grey: "
                "pallets; dashed: current plans)",
                fontsize=9,
            )
            writer.grab_frame()


def fmt(x, digits=1):
    return "nan" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def write_tables(bench_rows, rows, robots, steps, dt, args):
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "benchmark.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(bench_rows[0]))
        wr.writeheader()
        wr.writerows(bench_rows)
    with open(OUT / "dynamic.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    lines = [
        "# Dynamic environments: replanning vs planning from scratch",
        "",
        f"Machine: {machine()}. Command: `"
        + " ".join(["python experiments/dynamic.py", *sys.argv[1:]])
        + f"` ({time.strftime('%Y-%m-%d')}).",
        "",
        "## Replan after a local change vs plan from scratch",
        "",
        "Warehouse reference problem, N = 1000, k = 10, radius 0.5 m; a "
        "6 x 6 m pallet dropped on the middle of the planned path; "
        f"replan_batch with repair_nodes = {REPAIR} (warm start, previous "
        "map given) against plan_batch on the new map; ms per plan, "
        f"median of {args.repeats} calls after compilation, replan and "
        "scratch calls alternating.",
        "",
        "| smoothing | batch | replan ms | scratch ms | speedup | "
        "replan length (m) | scratch length (m) | success replan / scratch "
        "| blocked edges | edges re-checked | sweeps replan / scratch | "
        "oracle clearance (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in bench_rows:
        lines.append(
            f"| {b['smoothing']} | {b['batch']} | {fmt(b['replan_ms'])} | "
            f"{fmt(b['scratch_ms'])} | {fmt(b['speedup'])}x | "
            f"{fmt(b['replan_length'])} | {fmt(b['scratch_length'])} | "
            f"{b['replan_success']} / {b['scratch_success']} | "
            f"{fmt(b['blocked_edges'], 0)} | {b['rechecked']} | "
            f"{fmt(b['sweeps_replan'])} / "
            f"{fmt(b['sweeps_scratch'])} | {fmt(b['oracle_clearance'], 2)} |"
        )
    rep = [r for r in rows if np.isfinite(r["replan_ms_per_robot"])]
    both = [
        r
        for r in rep
        if r["replan_success"]
        and r["scratch_success"]
        and np.isfinite(r["replan_length"])
    ]
    ratio = [r["replan_length"] / r["scratch_length"] for r in both]
    per_step = {}
    for r in rep:
        per_step[r["step"]] = (
            r["replan_ms_per_robot"],
            r["scratch_ms_per_robot"],
        )
    # Step 0 compiles plan_batch and step 1 replan_batch: left out.
    rp = [v[0] for k, v in per_step.items() if k >= 2]
    sc = [v[1] for k, v in per_step.items() if k >= 2]
    clear = [r["oracle_clearance"] for r in rows]
    clear = [c for c in clear if np.isfinite(c)]
    lines += [
        "",
        "## Warehouse scenario",
        "",
        f"{robots} robots (radius {RADIUS} m, {SPEED} m/s), "
        f"{len(AGVS)} AGVs (discs of {AGV_RADIUS} m, {AGV_SPEED} m/s, "
        f"exact), {len(PALLETS)} pallets dropped into aisles and "
        f"{len(SHELF_GAPS)} shelf slots emptied (grid frames); a step every "
        f"{dt} s, at most {steps} steps; planning map: frames and AGVs "
        f"swept over the next {HORIZON} s. Batch of all robots per call "
        "(finished robots stay in the batch).",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| steps run | {len(per_step) + 1} |",
        f"| replan ms per robot (median over steps) | "
        f"{fmt(statistics.median(rp)) if rp else 'nan'} |",
        f"| plan-from-scratch ms per robot (median over steps) | "
        f"{fmt(statistics.median(sc)) if sc else 'nan'} |",
        "| speedup (median of per-step ratios) | "
        + (
            fmt(statistics.median([s / r for r, s in zip(rp, sc, strict=True)]))
            if rp
            else "nan"
        )
        + "x |",
        f"| replan success | {sum(r['replan_success'] for r in rep)}/"
        f"{len(rep)} |",
        f"| scratch success | {sum(r['scratch_success'] for r in rep)}/"
        f"{len(rep)} |",
        f"| replan length / scratch length (mean, median) | "
        f"{fmt(np.mean(ratio), 3) if ratio else 'nan'}, "
        f"{fmt(np.median(ratio), 3) if ratio else 'nan'} |",
        f"| warm-started replans | {sum(r['warm'] for r in rep)}/{len(rep)} |",
        f"| executed pieces certified by check_timed | "
        f"{sum(r['timed_ok'] for r in rows)}/{len(rows)} |",
        f"| of them after the time-indexed smoother | "
        f"{sum(r['timed_smoothed'] for r in rows)} |",
        f"| waits (moving on not certified, waiting certified) | "
        f"{sum(r['waited'] for r in rows)} |",
        f"| stops (neither certified) | {sum(r['stopped'] for r in rows)} |",
        f"| min oracle clearance of all executed motion (m, 0.05 s steps) "
        f"| {fmt(min(clear), 3) if clear else 'nan'} |",
        "",
        "Step 0 plans from scratch (it builds the roadmaps); steps 0 and 1 "
        "include the compilations and are left out of the timings, which "
        "are wall times of the whole batched call divided by the number of "
        "robots (the planning map and its distance field are built before "
        "either call and not timed). Lengths are those of the final "
        "(smoothed) paths from each robot's current position. The oracle "
        "clearance is the exact distance (numpy) from the robot centre to "
        "the AGV discs and to the grid frame holding at each sampled time; "
        f"it must exceed the radius {RADIUS} m.",
        "",
        "![run](dynamic.gif)",
        "",
    ]
    (OUT / "dynamic.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--robots",
        type=positive_int,
        default=8,
        help=f"robots in the scenario, at most {len(PAIRS)} (its start-goal "
        "pairs)",
    )
    parser.add_argument("--steps", type=positive_int, default=24)
    parser.add_argument("--dt", type=float, default=10.0)
    parser.add_argument("--repeats", type=positive_int, default=7)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.robots > len(PAIRS):
        parser.error(f"--robots {args.robots}: the scenario has {len(PAIRS)}")
    if not (math.isfinite(args.dt) and args.dt > 0):
        parser.error(f"--dt {args.dt} must be > 0")
    if args.quick:
        args.robots, args.steps, args.repeats = 4, 10, 9
    grid_map = jaxprm.load_map(MAP)
    start, goal = jaxprm.reference_problem(MAP)
    OUT.mkdir(parents=True, exist_ok=True)

    bench_rows = []
    runs = [("gradient", 1), ("none", args.robots)]
    if not args.quick:
        runs = [("gradient", 1), ("none", 1)]
        runs += [("gradient", args.robots), ("none", args.robots)]
    # The batch of the performance targets, where replans re-check only
    # the edges near the change (`ReplanConfig.recheck_capacity`).
    runs.append(("none", BIG_BATCH))
    for smoothing, batch in runs:
        row = benchmark(grid_map, start, goal, batch, smoothing, args.repeats)
        print(row, flush=True)
        bench_rows.append(row)

    rows = []
    frames, _, goals, _ = scenario(
        grid_map, args.robots, args.steps, args.dt, rows
    )
    write_tables(bench_rows, rows, args.robots, args.steps, args.dt, args)
    animate(frames, goals, np.asarray(grid_map.occupancy), OUT / "dynamic.gif")
    print(f"wrote {OUT}", flush=True)


if __name__ == "__main__":
    main()
