"""The benchmark of BENCHMARKS.md: jaxprm against numpy/scipy and OMPL.

Usage (from the repository root, in the project's virtualenv)::

    python experiments/bench.py [--quick] [--out DIR]
        [--map maps/warehouse.yaml] [--jax-cache] [--no-ompl]

(DIR: experiments/results, or experiments/results/quick with --quick.)

One run measures, side by side on one machine, the paper's reference
problem (warehouse map, N = 1000 nodes, k = 10, robot radius 0.5 m):

* jaxprm A*-PRM and PRM (`plan_batch`) at batch sizes 1, 16, 64, 256, 1024:
  the first call (compile + run) timed apart, then the median of >= 3
  further calls (fresh keys each, `block_until_ready`), amortised per plan;
  then A*-PRM on two host devices, with each smoother of the pipeline and
  with FAST_COMPILE;
* the sequential numpy/scipy PRM of `numpy_prm.py` (median per plan over 12
  seeds; the once-per-map distance transform reported apart);
* OMPL's PRM through its Python package when `import ompl` works (k = 10,
  roadmap grown to N milestones, then solved; Python state validity checker
  with the same exact point test, motion resolution 0.5 m so that the
  discrete motion check is a certificate), plus the same planner at OMPL's
  default motion resolution (1% of the space's extent, which is not safe)
  for comparison with figures quoted elsewhere;
* path quality beside speed: success, length relative to the reference
  optimum of `geodesic.py` (cached in
  experiments/results/geodesic_<map>.json), smoothness (deg/m) and
  explored nodes, over 12 seeds (paper protocol: mean without
  the largest and smallest value, and the standard deviation);
* scaling: one roadmap (batch 1) at N = 1e3, 3e3, 1e4, 1e5, time and peak
  memory, with the numpy PRM beside it;
* where the time of an A*-PRM plan goes, stage by stage (jitted apart).

--quick is a one-minute check of the main figures: A*-PRM at batch 1 and
64 and the default pipeline (gradient smoothing) at batch 64 against the
numpy PRM and OMPL (3 seeds), scaling at N = 1e3 only; no PRM, host
devices, other smoothers, FAST_COMPILE or stage profile.

Every configuration runs in its own subprocess, whose peak resident memory
(`ru_maxrss`) is reported. Results go to DIR/bench.csv, bench.json,
bench.md and bench_scaling.png. With --jax-cache, XLA's persistent
compilation cache lives in .jax_cache/ (then first-call times measure
cache loads, not compiles, and the table says so).

Figures are medians of repeated runs on the named machine; on a shared
machine they are provisional.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from script_support import (  # experiments/ is on the path
    existing_file,
    jsonable,
)

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent
# The baselines return shortcut (OMPL: simplified) roadmap paths, so jaxprm
# is timed without its gradient smoother (timed by bench_smoothing.py), and
# once more with it at batch 64 for the path quality against OMPL's.
SMOOTHING = "none"
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

RADIUS = 0.5
N_NODES = 1000
K = 10
SEEDS = 12
# The motion resolution of the safe OMPL run and the numpy PRM, in cells.
SPACING_CELLS = 0.5
WORKER_TIMEOUT_S = 1800


# --------------------------------------------------------------------------
# Small helpers.


def peak_rss_mib() -> float:
    """Peak resident memory of this process, MiB (Linux ru_maxrss is KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def trimmed(values) -> tuple[float, float]:
    """Paper protocol over the finite values (`report.trimmed_stats`): the
    mean without the max and the min, and their std (NaN for one value)."""
    from jaxprm.report import trimmed_stats

    return trimmed_stats([x for x in values if np.isfinite(x)])


def median(values) -> float:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(statistics.median(v)) if v else math.nan


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    info = dict(
        cpu_count=os.cpu_count(),
        cpu_model=cpu_model(),
        processor=platform.processor(),
        machine=platform.machine(),
        system=f"{platform.system()} {platform.release()}",
        python=platform.python_version(),
        numpy=np.__version__,
    )
    try:
        import scipy

        info["scipy"] = scipy.__version__
    except ImportError:
        pass
    try:
        info["affinity"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    return info


def load_problem(map_path: str):
    """(map data, start, goal) of a map file's reference problem (jaxprm)."""
    from jaxprm.map_files import read_map_data, reference_problem

    data = read_map_data(map_path)
    ref = reference_problem(map_path)
    if ref is None:
        raise SystemExit(f"{map_path} defines no reference problem")
    return data, ref[0], ref[1]


def save_problem(path: Path, data, start, goal) -> None:
    """Writes the problem for the baseline workers (which skip jax)."""
    np.savez(
        path,
        occupancy=np.asarray(data.occupancy, bool),
        resolution=np.float64(data.resolution),
        origin=np.asarray(data.origin, np.float64),
        start=np.asarray(start, np.float64),
        goal=np.asarray(goal, np.float64),
    )


def baseline_problem(spec: dict):
    """The problem of a baseline worker, read without importing jax.

    Returns:
      (data, start, goal) with data.occupancy, .resolution and .origin.
    """
    if not spec.get("problem"):
        return load_problem(spec["map"])
    z = np.load(spec["problem"])
    data = argparse.Namespace(
        occupancy=z["occupancy"],
        resolution=float(z["resolution"]),
        origin=tuple(z["origin"].tolist()),
    )
    return data, z["start"], z["goal"]


def scaling_path_capacity(n: int) -> int:
    """Path capacity P for the scaling runs: the default 128, raised with N.

    A roadmap path has about (path length / edge length) ~ sqrt(N) nodes;
    at N >= 1e4 it no longer fits 128 (PATH_OVERFLOW, no success), so P
    grows as the next power of two above 4 sqrt(N).
    """
    if n <= 3000:
        return 128
    return max(128, 1 << math.ceil(math.log2(4.0 * math.sqrt(n))))


def status_text(res: dict, plans: int) -> str:
    """'count/plans reason; ...' of a jaxprm worker's status bits."""
    counts = res.get("status_counts") or {}
    return "; ".join(f"{n}/{plans} {text}" for text, n in counts.items())


def geo_note(geo: dict) -> str:
    if geo.get("cached"):
        return "cached"
    return f"computed in {geo['seconds']:.1f} s"


def _fmt(x, digits=3) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int | np.integer):
        return str(int(x))
    if not np.isfinite(x):
        return "-"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    return f"{x:.{digits}g}"


# --------------------------------------------------------------------------
# Workers (each runs in its own subprocess).


def _jax_setup(spec: dict):
    t0 = time.perf_counter()
    import jax

    if spec.get("jax_cache"):
        jax.config.update("jax_compilation_cache_dir", str(ROOT / ".jax_cache"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    import_s = time.perf_counter() - t0
    return jax, import_s


# The phases JAX reports for a jit call it has to compile.
COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


@contextlib.contextmanager
def _compile_seconds():
    """Yields a one-element list that holds, on exit, the seconds JAX
    spent tracing, lowering and compiling inside the block."""
    import jax

    total = [0.0]

    def listener(event, duration, **_):
        if event in COMPILE_EVENTS:
            total[0] += duration

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield total
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def _jax_info(jax) -> dict:
    return dict(
        jax=jax.__version__,
        devices=[str(d) for d in jax.devices()],
        backend=jax.default_backend(),
        xla_flags=os.environ.get("XLA_FLAGS", ""),
    )


def worker_jaxprm(spec: dict) -> dict:
    """Times `plan_batch` for one static configuration and batch size."""
    jax, import_s = _jax_setup(spec)
    from jaxprm.map_files import load_map
    from jaxprm.planner import PlannerConfig, plan_batch

    _, start, goal = load_problem(spec["map"])
    t0 = time.perf_counter()
    grid_map = load_map(spec["map"])
    jax.block_until_ready(grid_map)
    load_s = time.perf_counter() - t0
    extra = {}
    if spec.get("path_capacity"):
        extra["path_capacity"] = spec["path_capacity"]
    if spec.get("smoothing_steps"):
        extra["smoothing_steps"] = spec["smoothing_steps"]
    if spec.get("learning_rate"):
        import optax

        extra["optimizer"] = optax.adam(spec["learning_rate"])
    if spec.get("fast_compile"):
        from jaxprm import FAST_COMPILE

        extra["compiler_options"] = FAST_COMPILE
    config = PlannerConfig(
        n_nodes=spec["n_nodes"],
        k_max=spec["k"],
        method=spec["method"],
        smoothing=spec.get("smoothing", SMOOTHING),
        **extra,
    )
    batch = spec["batch"]
    starts = np.tile(start, (batch, 1))
    goals = np.tile(goal, (batch, 1))
    base = jax.random.key(spec.get("seed", 0))

    def keys_for(call):
        keys = jax.random.split(jax.random.fold_in(base, call), batch)
        return jax.block_until_ready(keys)

    fields = (
        "success",
        "length",
        "raw_length",
        "smoothness",
        "explored_nodes",
        "sweeps",
        "valid_nodes",
        "status",
    )
    per_plan = {f: [] for f in fields}

    def record(result):
        for f in fields:
            per_plan[f].extend(np.asarray(getattr(result, f)).tolist())

    def call(c):
        keys = keys_for(c)
        t = time.perf_counter()
        result = plan_batch(
            grid_map, starts, goals, keys, config, k=spec["k"], radius=RADIUS
        )
        jax.block_until_ready(result)
        return time.perf_counter() - t, result

    with _compile_seconds() as compile_s:
        first_s, result = call(0)
    record(result)
    runs = []
    t_all = time.perf_counter()
    while len(runs) < spec.get("max_runs", 30) and (
        len(runs) < spec.get("min_runs", 3)
        or time.perf_counter() - t_all < spec.get("min_seconds", 2.0)
    ):
        dt, result = call(len(runs) + 1)
        runs.append(dt)
        record(result)
    run_s = statistics.median(runs)
    from jaxprm.planner import describe

    reasons = {}
    for st in per_plan["status"]:
        for text in describe(st):
            reasons[text] = reasons.get(text, 0) + 1
    return dict(
        kind="jaxprm",
        status_counts=reasons,
        path_capacity=config.path_capacity,
        method=spec["method"],
        n_nodes=spec["n_nodes"],
        k=spec["k"],
        batch=batch,
        import_s=import_s,
        map_load_s=load_s,
        first_call_s=first_s,
        compile_s_est=max(first_s - run_s, 0.0),
        compile_s=compile_s[0],
        run_s=runs,
        run_s_median=run_s,
        ms_per_plan=1e3 * run_s / batch,
        plans_per_s=batch / run_s,
        per_plan=per_plan,
        peak_rss_mib=peak_rss_mib(),
        **_jax_info(jax),
    )


def worker_numpy(spec: dict) -> dict:
    """Runs the sequential numpy/scipy PRM over seeds."""
    from numpy_prm import MapChecker, plan_numpy_prm

    data, start, goal = baseline_problem(spec)
    checker = MapChecker(data.occupancy, data.resolution, data.origin)
    # One warm-up plan (imports, caches), not recorded.
    plan_numpy_prm(
        data.occupancy,
        data.resolution,
        data.origin,
        start,
        goal,
        spec["n_nodes"],
        spec["k"],
        RADIUS,
        np.random.default_rng(10_000),
        checker=checker,
    )
    rows = []
    for seed in range(spec["seeds"]):
        t = time.perf_counter()
        out = plan_numpy_prm(
            data.occupancy,
            data.resolution,
            data.origin,
            start,
            goal,
            spec["n_nodes"],
            spec["k"],
            RADIUS,
            np.random.default_rng(seed),
            checker=checker,
            spacing=SPACING_CELLS,
        )
        wall = time.perf_counter() - t
        rows.append(
            dict(
                wall_s=wall,
                success=out["success"],
                length=out["length"],
                raw_length=out["raw_length"],
                smoothness=out["smoothness"],
                explored_nodes=out["explored_nodes"],
                valid_nodes=out["valid_nodes"],
                edges=out["edges"],
                stages=out["seconds"],
            )
        )
    walls = [r["wall_s"] for r in rows]
    stages = {
        k: 1e3 * median([r["stages"][k] for r in rows])
        for k in rows[0]["stages"]
        if k != "edt"
    }
    return dict(
        kind="numpy",
        n_nodes=spec["n_nodes"],
        k=spec["k"],
        edt_s=checker.edt_seconds,
        ms_per_plan=1e3 * median(walls),
        wall_s=walls,
        stage_ms=stages,
        per_plan={
            f: [r[f] for r in rows]
            for f in (
                "success",
                "length",
                "raw_length",
                "smoothness",
                "explored_nodes",
                "valid_nodes",
                "edges",
            )
        },
        peak_rss_mib=peak_rss_mib(),
    )


def _ompl_points(path) -> np.ndarray:
    """[n, 2] waypoints of an OMPL PathGeometric."""
    states = [path.getState(i) for i in range(path.getStateCount())]
    return np.array([[st[0], st[1]] for st in states], np.float64)


def worker_ompl(spec: dict) -> dict:
    """OMPL's PRM: grow the roadmap to N milestones, solve, simplify."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as e:
        return dict(kind="ompl", installed=False, error=str(e))
    from numpy_prm import MapChecker, path_length, path_smoothness

    data, start, goal = baseline_problem(spec)
    checker = MapChecker(data.occupancy, data.resolution, data.origin)
    width, height = checker.extent
    safe = spec["safe"]
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(spec.get("seed", 1))
    rows = []
    for _ in range(spec["seeds"]):
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        for d, (lo, extent) in enumerate(
            zip(checker.origin, (width, height), strict=True)
        ):
            bounds.setLow(d, float(lo))
            bounds.setHigh(d, float(lo + extent))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        si = ss.getSpaceInformation()
        if safe:
            # Samples at most s apart, each with clearance > r + s/2: the
            # discrete motion check certifies the whole segment.
            step = SPACING_CELLS * data.resolution
            si.setStateValidityCheckingResolution(
                step / space.getMaximumExtent()
            )
            clearance = RADIUS + 0.5 * step
        else:
            clearance = RADIUS
        free = checker.scalar_checker(clearance)

        def valid(state, free=free):
            return free(state[0], state[1])

        ss.setStateValidityChecker(valid)
        s_state, g_state = si.allocState(), si.allocState()
        s_state[0], s_state[1] = float(start[0]), float(start[1])
        g_state[0], g_state[1] = float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(s_state, g_state)
        prm = og.PRM(si)
        prm.setMaxNearestNeighbors(spec["k"])
        ss.setPlanner(prm)
        ss.setup()
        target = spec["n_nodes"] - 2  # start and goal join at solve time

        def grown(prm=prm, target=target):
            return prm.milestoneCount() >= target

        t0 = time.perf_counter()
        prm.growRoadmapPtc(ob.PlannerTerminationCondition(grown))
        t1 = time.perf_counter()
        status = ss.solve(spec.get("solve_time_s", 10.0))
        t2 = time.perf_counter()
        ok = bool(ss.haveExactSolutionPath())
        raw = simp = np.zeros((0, 2))
        simplify_s = 0.0
        if ok:
            raw = _ompl_points(ss.getSolutionPath())
            t3 = time.perf_counter()
            ss.simplifySolution()
            simplify_s = time.perf_counter() - t3
            simp = _ompl_points(ss.getSolutionPath())

        def certified(pts):
            if len(pts) < 2:
                return False
            return bool(
                checker.segments_free(pts[:-1], pts[1:], RADIUS, 0.25).all()
            )

        rows.append(
            dict(
                grow_s=t1 - t0,
                solve_s=t2 - t1,
                simplify_s=simplify_s,
                wall_s=t2 - t0,
                status=str(status),
                success=ok,
                milestones=int(prm.milestoneCount()),
                edges=int(prm.edgeCount()),
                checked_motions=int(si.getCheckedMotionCount()),
                raw_length=path_length(raw) if ok else math.inf,
                length=path_length(simp) if ok else math.inf,
                smoothness=path_smoothness(simp) if ok else 0.0,
                raw_smoothness=path_smoothness(raw) if ok else 0.0,
                raw_certified=certified(raw),
                certified=certified(simp),
                explored_nodes=int(prm.milestoneCount()),
            )
        )
    walls = [r["wall_s"] for r in rows]
    return dict(
        kind="ompl",
        installed=True,
        safe=safe,
        n_nodes=spec["n_nodes"],
        k=spec["k"],
        clearance_m=RADIUS + (0.5 * SPACING_CELLS * data.resolution)
        if safe
        else RADIUS,
        ms_per_plan=1e3 * median(walls),
        grow_ms=1e3 * median([r["grow_s"] for r in rows]),
        solve_ms=1e3 * median([r["solve_s"] for r in rows]),
        simplify_ms=1e3 * median([r["simplify_s"] for r in rows]),
        wall_s=walls,
        per_plan={f: [r[f] for r in rows] for f in rows[0]},
        peak_rss_mib=peak_rss_mib(),
    )


def worker_profile(spec: dict) -> dict:
    """Stage timings of one jaxprm plan, each stage jitted and vmapped.

    Mirrors `jaxprm.planner._plan_one` (select="free"): sampling, candidate
    neighbours (+ dynamic k), edge certification, Eq. 1 selection, Bellman
    relaxation, path extraction + shortcut. Relies on jaxprm internals; an
    API change there is reported as an error, not a crash.
    """
    jax, _ = _jax_setup(spec)
    import jax.numpy as jnp

    from jaxprm import planner, roadmap, search
    from jaxprm.map_files import load_map
    from jaxprm.sampling import sample_nodes

    _, start, goal = load_problem(spec["map"])
    grid_map = load_map(spec["map"])
    config = planner.PlannerConfig(
        n_nodes=spec["n_nodes"],
        k_max=spec["k"],
        method=spec["method"],
        smoothing=spec.get("smoothing", SMOOTHING),
    )
    if config.select != "free":
        return dict(kind="profile", error="only select='free' is profiled")
    batch = spec["batch"]
    starts = np.tile(start, (batch, 1))
    goals = np.tile(goal, (batch, 1))
    keys = jax.random.split(jax.random.key(spec.get("seed", 0)), batch)
    prepare_s = []
    for _ in range(3):  # the first call also compiles small host helpers
        t0 = time.perf_counter()
        prep = planner.prepare_batch(
            grid_map, starts, goals, keys, config, k=spec["k"], radius=RADIUS
        )
        jax.block_until_ready(prep[5])
        prepare_s.append(time.perf_counter() - t0)
    prepare_s = statistics.median(prepare_s[1:])
    keys, gm, map_axis, s, g, params, _ = prep
    n = config.n_nodes
    c = config.candidates
    astar = config.method == "astar-prm"

    def st_sample(key, gm, start, goal, p):
        frac = p.corridor_fraction if astar else jnp.float32(0.0)
        nodes = sample_nodes(
            key,
            gm,
            start,
            goal,
            n,
            frac,
            p.corridor_width,
            p.radius,
            config.window,
        )
        same = jnp.all(start == goal)
        return nodes.xy, nodes.valid.at[1].set(nodes.valid[1] & ~same)

    def st_neighbours(xy, valid, goal, p):
        h = roadmap.heuristic(xy, goal, config.heuristic)
        if config.uses_grid:
            cand, dist, _ = roadmap.grid_candidates(
                xy,
                valid,
                c,
                p.cell_size,
                levels=config.grid_levels,
                table=config.table,
                capacity=config.cell_capacity,
            )
        else:
            cand, dist, _ = roadmap.dense_candidates(
                xy, valid, c, full_search_rows=planner.full_search_rows(n)
            )
        rule = config.k_rule if astar else "fixed"
        return h, cand, dist, roadmap.dynamic_k(h, h[0], p.k, rule)

    def st_certify(gm, xy, cand, p):
        free, length, _ = roadmap.certify_table(
            gm,
            xy,
            cand,
            p.radius,
            buffer_size=planner._buffer_size(config, n * c),
            pair_capacity=planner.pair_capacity(config),
            trace_steps=config.trace_steps,
            dense_samples=config.dense_samples,
            window=config.window,
        )
        return free, length

    def st_select(gm, xy, cand, dist, cand_free, cand_length, h, k_node, p):
        free = jnp.where(cand_free, dist, jnp.inf)
        sw = p.score_weight if astar else jnp.float32(0.0)
        nbr, pick = roadmap.select_neighbors(
            cand, free, h, k_node, config.k_max, sw
        )
        length = jnp.take_along_axis(cand_length, pick, axis=1)
        weight = roadmap.edge_weights(gm, xy, nbr, length, p.mu)
        weight = jnp.where(nbr < n, weight, jnp.inf)
        return nbr, weight

    def st_relax(nbr, weight, h, p):
        hs = h if astar else jnp.zeros_like(h)
        eta = p.eta if astar else jnp.float32(1.0)
        found = search.relax(
            nbr, weight, 0, 1, hs, eta, max_sweeps=config.max_sweeps
        )
        return found.cost, found.parent, found.sweeps

    def st_path(gm, parent, xy, cost, p):
        node_path = search.extract_path(parent, 0, 1, config.path_capacity)
        raw = xy[node_path.nodes]
        count = jnp.where(jnp.isfinite(cost[1]), node_path.count, 0)
        return planner.shortcut_path(gm, raw, count, p.radius, config)

    m = map_axis  # None: one map shared by the batch
    stages = [
        ("sampling + node check", st_sample, (0, m, 0, 0, 0)),
        ("neighbour candidates + dynamic k", st_neighbours, (0, 0, 0, 0)),
        ("edge certification", st_certify, (m, 0, 0, 0)),
        ("Eq. 1 selection + weights", st_select, (m,) + (0,) * 8),
        ("Bellman relaxation", st_relax, (0, 0, 0, 0)),
        ("path + shortcut", st_path, (m, 0, 0, 0, 0)),
    ]
    fns = {name: jax.jit(jax.vmap(f, in_axes=axes)) for name, f, axes in stages}

    def run_all():
        out = {}
        xy, valid = fns[stages[0][0]](keys, gm, s, g, params)
        out[0] = (xy, valid)
        h, cand, dist, k_node = fns[stages[1][0]](xy, valid, g, params)
        out[1] = (h, cand, dist, k_node)
        free, length = fns[stages[2][0]](gm, xy, cand, params)
        out[2] = (free, length)
        nbr, weight = fns[stages[3][0]](
            gm, xy, cand, dist, free, length, h, k_node, params
        )
        out[3] = (nbr, weight)
        cost, parent, sweeps = fns[stages[4][0]](nbr, weight, h, params)
        out[4] = (cost, parent, sweeps)
        out[5] = fns[stages[5][0]](gm, parent, xy, cost, params)
        return out

    def timed_stage(i, args):
        fn = fns[stages[i][0]]
        ts = []
        for _ in range(spec.get("repeats", 3)):
            t = time.perf_counter()
            jax.block_until_ready(fn(*args))
            ts.append(time.perf_counter() - t)
        return statistics.median(ts)

    t0 = time.perf_counter()
    out = jax.block_until_ready(run_all())  # compiles every stage
    compile_s = time.perf_counter() - t0
    xy, valid = out[0]
    h, cand, dist, k_node = out[1]
    free, length = out[2]
    nbr, weight = out[3]
    cost, parent, sweeps = out[4]
    args = [
        (keys, gm, s, g, params),
        (xy, valid, g, params),
        (gm, xy, cand, params),
        (gm, xy, cand, dist, free, length, h, k_node, params),
        (nbr, weight, h, params),
        (gm, parent, xy, cost, params),
    ]
    times = [timed_stage(i, a) for i, a in enumerate(args)]
    total = sum(times)
    # The whole plan in the same process, for comparison with the sum.
    t0 = time.perf_counter()
    jax.block_until_ready(
        planner.plan_batch(
            grid_map, starts, goals, keys, config, k=spec["k"], radius=RADIUS
        )
    )
    whole_first = time.perf_counter() - t0
    whole = []
    for _ in range(spec.get("repeats", 3)):
        t0 = time.perf_counter()
        jax.block_until_ready(
            planner.plan_batch(
                grid_map,
                starts,
                goals,
                keys,
                config,
                k=spec["k"],
                radius=RADIUS,
            )
        )
        whole.append(time.perf_counter() - t0)
    whole = statistics.median(whole)
    return dict(
        kind="profile",
        method=spec["method"],
        batch=batch,
        n_nodes=n,
        prepare_ms_per_call=1e3 * prepare_s,
        compile_s=compile_s,
        stages=[
            dict(
                stage=stages[i][0],
                ms_per_call=1e3 * t,
                ms_per_plan=1e3 * t / batch,
                share=t / total,
            )
            for i, t in enumerate(times)
        ],
        total_ms_per_plan=1e3 * total / batch,
        whole_ms_per_plan=1e3 * whole / batch,
        whole_first_call_s=whole_first,
        sweeps_max=int(np.max(np.asarray(sweeps))),
        sweeps_median=float(np.median(np.asarray(sweeps))),
        peak_rss_mib=peak_rss_mib(),
        **_jax_info(jax),
    )


WORKERS = dict(
    jaxprm=worker_jaxprm,
    numpy=worker_numpy,
    ompl=worker_ompl,
    profile=worker_profile,
)


def _batch_row(system: str, method: str, batch: int, res: dict) -> dict:
    """A row of the speed table from a jaxprm worker's result."""
    pp = res["per_plan"]
    return dict(
        section="batch",
        system=system,
        method=method,
        batch=batch,
        first_call_s=res["first_call_s"],
        compile_s_est=res["compile_s_est"],
        compile_s=res.get("compile_s"),
        run_ms_per_call=1e3 * res["run_s_median"],
        runs=len(res["run_s"]),
        ms_per_plan=res["ms_per_plan"],
        plans_per_s=res["plans_per_s"],
        peak_rss_mib=res["peak_rss_mib"],
        success_rate=float(np.mean(pp["success"])),
        status=status_text(res, len(pp["success"])),
        import_s=res["import_s"],
        map_load_s=res["map_load_s"],
    )


def run_worker(kind: str, spec: dict, log) -> dict:
    """Runs one worker in a fresh Python process and returns its result."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        cmd = [
            sys.executable,
            str(Path(__file__).resolve()),
            "--worker",
            kind,
            "--spec",
            json.dumps(spec),
            "--result",
            str(out),
        ]
        env = dict(os.environ)
        if spec.get("devices"):
            env["XLA_FLAGS"] = (
                f"--xla_force_host_platform_device_count={int(spec['devices'])}"
            )
        env["PYTHONPATH"] = os.pathsep.join(
            [str(ROOT), str(HERE), env.get("PYTHONPATH", "")]
        ).rstrip(os.pathsep)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(
                cmd,
                env=env,
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=spec.get("timeout_s", WORKER_TIMEOUT_S),
            )
        except subprocess.TimeoutExpired:
            log(f"    timed out after {time.perf_counter() - t0:.0f} s")
            return dict(kind=kind, error="timeout", spec=spec)
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stderr or proc.stdout or "")[-2000:]
            log(f"    failed (rc {proc.returncode}): {tail.splitlines()[-1:]}")
            return dict(kind=kind, error=tail, spec=spec, worker_wall_s=wall)
        result = json.loads(out.read_text())
        result["worker_wall_s"] = wall
        result["spec"] = spec
        return result


# --------------------------------------------------------------------------
# Summaries.


def quality_row(name: str, per_plan: dict, optimum: float) -> dict:
    """Success and path quality over seeds (paper protocol on the first 12).

    Lengths are divided by the reference optimum.
    """
    success = np.asarray(per_plan["success"], bool)
    n = len(success)
    first = slice(0, min(SEEDS, n))

    def ratio(field):
        v = np.asarray(per_plan[field], float) / optimum
        return np.where(success, v, np.nan)

    length = ratio("length")
    raw = ratio("raw_length")
    smooth = np.where(
        success, np.asarray(per_plan["smoothness"], float), np.nan
    )
    explored = np.asarray(per_plan["explored_nodes"], float)
    row = dict(
        system=name,
        plans=n,
        success_rate=float(success.mean()) if n else math.nan,
        success_first12=f"{int(success[first].sum())}/{len(success[first])}",
        length_ratio=trimmed(length[first]),
        length_ratio_median_all=median(length),
        length_ratio_best_all=float(np.nanmin(length))
        if np.isfinite(length).any()
        else math.nan,
        raw_ratio=trimmed(raw[first]),
        smoothness=trimmed(smooth[first]),
        explored=trimmed(explored[first]),
    )
    if "sweeps" in per_plan:
        row["sweeps"] = trimmed(np.asarray(per_plan["sweeps"], float)[first])
    if "certified" in per_plan:
        cert = np.asarray(per_plan["certified"], bool)
        row["certified"] = f"{int(cert.sum())}/{n}"
    return row


def pm(pair, digits=4) -> str:
    mean, std = pair
    if not np.isfinite(mean):
        return "-"
    if not np.isfinite(std):
        return f"{mean:.{digits}g}"
    return f"{mean:.{digits}g} ± {std:.2g}"


def write_outputs(report: dict, out_dir: Path, log) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench.json").write_text(
        json.dumps(jsonable(report), indent=1, allow_nan=False)
    )
    rows = report["rows"]
    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with open(out_dir / "bench.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r.get(k, "") for k in keys})
    md = render_markdown(report)
    (out_dir / "bench.md").write_text(md)
    try:
        plot(report, out_dir / "bench_scaling.png")
    except Exception as e:  # noqa: BLE001 - a plot must not lose the run
        log(f"plot failed: {e!r}")
    log(f"wrote {out_dir}/bench.csv, bench.json, bench.md, bench_scaling.png")


def render_markdown(report: dict) -> str:
    m = report["machine"]
    p = report["problem"]
    geo = report["geodesic"]
    lines = [
        f"# jaxprm benchmark ({report['mode']})",
        "",
        f"Run {report['started']} ({report['wall_s'] / 60:.1f} min in all). "
        + (
            "**Provisional: the machine was shared** (load average "
            f"{m['loadavg_start']} at the start, {m['loadavg_end']} at the "
            "end, on "
            f"{m['cpu_count']} CPUs)."
            if max(m["loadavg_start"] + m["loadavg_end"]) > 0.5 * m["cpu_count"]
            else "Load average at start/end: "
            f"{m['loadavg_start']} / {m['loadavg_end']}."
        ),
        "",
        f"Machine: {m['cpu_count']} x {m['cpu_model']} ({m['machine']}, "
        f"{m['system']}), Python {m['python']}, numpy {m['numpy']}, scipy "
        f"{m.get('scipy', '?')}, jax {m.get('jax', '?')} on "
        f"{', '.join(m.get('devices', ['?']))}"
        + (f", XLA_FLAGS={m['xla_flags']!r}" if m.get("xla_flags") else "")
        + f"; OMPL: {m.get('ompl', 'not installed')}.",
        "",
        f"Problem: `{p['map']}` ({p['width']} x {p['height']} cells at "
        f"{p['resolution']} m), start {p['start']} m, goal {p['goal']} m, "
        f"N = {p['n_nodes']} nodes (start and goal included), k = {p['k']}, "
        f"robot radius {p['radius']} m. Reference optimum L* = "
        f"{geo['length']:.2f} m ({geo['method']}; exceeds the exact optimum "
        f"by at most {geo['error_bound']:.2f} m; "
        f"{geo_note(geo)}).",
        "",
        "## Speed, amortised per plan",
        "",
        f"jaxprm runs with `smoothing={SMOOTHING!r}` (certified shortcut "
        "paths, as the baselines return; the gradient smoother is timed by "
        "`experiments/bench_smoothing.py`), except the row marked gradient "
        "smoothing: the default pipeline, whose path quality is held "
        "against OMPL's simplified paths. "
        "First call = compile + one run"
        + (
            " (**persistent compilation cache on**: cache loads)"
            if report["jax_cache"]
            else ""
        )
        + "; run = median of the repeated calls after it (fresh keys each, "
        "`block_until_ready`, host-side `plan_batch` validation included). "
        "Baselines run sequentially, median over seeds. Ratio = jaxprm ms "
        "per plan / baseline ms per plan (below 1: jaxprm is faster).",
        "",
        "Compile = what JAX reports for the first call (tracing, lowering "
        "and XLA compilation; `jax.monitoring` durations); compile est. = "
        "first call - run.",
        "",
        "| system | batch | first call (s) | compile (s) | compile est. (s) "
        "| run (ms/call) | ms/plan | plans/s | peak RSS (MiB) | / numpy | "
        "/ OMPL | x faster than numpy | x faster than OMPL |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    base = report["baselines"]
    np_ms = base.get("numpy_ms")
    ompl_ms = base.get("ompl_ms")
    for r in report["rows"]:
        if r["section"] != "batch":
            continue
        if r.get("error"):
            lines.append(
                f"| {r['system']} | {r.get('batch', '-')} | failed: "
                f"{r['error'][:60]!r} |  |  |  |  |  |  |  |  |  |  |"
            )
            continue
        ms = r["ms_per_plan"]
        is_jax = r["system"].startswith("jaxprm")

        def rat(b, ms=ms, is_jax=is_jax):
            return ms / b if (is_jax and b) else None

        def fast(b, ms=ms, is_jax=is_jax):
            return b / ms if (is_jax and b) else None

        lines.append(
            "| "
            + " | ".join(
                [
                    r["system"],
                    _fmt(r.get("batch")),
                    _fmt(r.get("first_call_s")),
                    _fmt(r.get("compile_s")),
                    _fmt(r.get("compile_s_est")),
                    _fmt(r.get("run_ms_per_call")),
                    _fmt(ms),
                    _fmt(r.get("plans_per_s")),
                    _fmt(r.get("peak_rss_mib")),
                    _fmt(rat(np_ms)),
                    _fmt(rat(ompl_ms)),
                    _fmt(fast(np_ms)),
                    _fmt(fast(ompl_ms)),
                ]
            )
            + " |"
        )
    if not report.get("ompl_installed"):
        lines.append(
            "| OMPL PRM | 1 | OMPL not installed |  |  |  |  |  |  |  |  |  |"
        )
    lines += ["", *report.get("baseline_notes", [])]
    lines += [
        "",
        f"## Path quality (the first {SEEDS} seeds of each system, or as many "
        "as it planned; paper protocol: mean without the largest and "
        "smallest value ± std; lengths / L*)",
        "",
        "| system | plans | success (all) "
        f"| success (first {SEEDS}) | length / L* "
        "| median length / L* (all) | best / L* | raw length / L* "
        "| smoothness (deg/m) | explored nodes | sweeps | certified |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for q in report["quality"]:
        lines.append(
            "| "
            + " | ".join(
                [
                    q["system"],
                    str(q["plans"]),
                    f"{100 * q['success_rate']:.0f}%",
                    q["success_first12"],
                    pm(q["length_ratio"]),
                    _fmt(q["length_ratio_median_all"], 4),
                    _fmt(q["length_ratio_best_all"], 4),
                    pm(q["raw_ratio"]),
                    pm(q["smoothness"], 3),
                    pm(q["explored"], 4),
                    pm(q["sweeps"], 3) if "sweeps" in q else "-",
                    q.get("certified", "-"),
                ]
            )
            + " |"
        )
    lines += [
        "",
        "Smoothness: total absolute heading change / length. Explored nodes: "
        "valid sampled nodes plus those the search settles below the goal's "
        "cost (jaxprm, numpy); OMPL: milestones. Certified: paths whose every "
        "segment passes the exact clearance check at r (numpy_prm.MapChecker"
        ", spacing 0.25 cell).",
        "",
        "## Scaling with N (one roadmap, batch 1)",
        "",
        "`PlannerConfig(n_nodes=N, k_max=10, method=...)` with path_capacity "
        "raised above N = 3000 (P column; the default 128 overflows there). "
        "Run = median of 3 calls after the first.",
        "",
        "| system | N | P | first call (s) | run (s, median) | peak RSS (MiB) "
        "| success | valid nodes | sweeps | length / L* |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        if r["section"] != "scaling":
            continue
        if r.get("error"):
            lines.append(
                f"| {r['system']} | {r['n_nodes']} | | failed: "
                f"{r['error'][:60]!r} |  |  |  |  |  |  |"
            )
            continue
        lines.append(
            "| "
            + " | ".join(
                [
                    r["system"],
                    str(r["n_nodes"]),
                    _fmt(r.get("path_capacity")),
                    _fmt(r.get("first_call_s")),
                    _fmt(r.get("run_s_median")),
                    _fmt(r.get("peak_rss_mib")),
                    _fmt(r.get("success_rate")),
                    _fmt(r.get("valid_nodes")),
                    _fmt(r.get("sweeps")),
                    _fmt(r.get("length_ratio"), 4),
                ]
            )
            + " |"
        )
    flagged = [
        f"- {r['system']} "
        + (f"N = {r['n_nodes']}" if r["section"] == "scaling" else "")
        + (f"batch {r['batch']}" if r["section"] == "batch" else "")
        + f": {r['status']}"
        for r in report["rows"]
        if r.get("status")
    ]
    if flagged:
        lines += ["", "Status flags of jaxprm plans (count / plans):", ""]
        lines += flagged
    growth = report.get("growth", {})
    if growth:
        lines += [""]
        for k, v in growth.items():
            lines.append(f"- {k}: {v:.2f}x")
    prof = report.get("profile")
    lines += ["", "## Where the time goes (jaxprm stages, jitted apart)", ""]
    if prof and not prof.get("error"):
        lines += [
            f"{prof['method']}, batch {prof['batch']}, N = {prof['n_nodes']}:"
            f" host-side `prepare_batch` {prof['prepare_ms_per_call']:.1f} ms"
            f" per call; relaxation sweeps median {prof['sweeps_median']:.0f},"
            f" max {prof['sweeps_max']} (a vmapped while_loop runs the "
            "batch's maximum).",
            "",
            "| stage | ms/call | ms/plan | share |",
            "|---|---|---|---|",
        ]
        for st in prof["stages"]:
            lines.append(
                f"| {st['stage']} | {_fmt(st['ms_per_call'])} | "
                f"{_fmt(st['ms_per_plan'])} | {100 * st['share']:.0f}% |"
            )
        lines.append(
            f"| sum of the stages | | {_fmt(prof['total_ms_per_plan'])} | "
            "100% |"
        )
        if prof.get("whole_ms_per_plan"):
            share = prof["whole_ms_per_plan"] / prof["total_ms_per_plan"]
            lines.append(
                "| whole `plan_batch` (same process and keys) | | "
                f"{_fmt(prof['whole_ms_per_plan'])} | {100 * share:.0f}% |"
            )
        if report.get("numpy_stages"):
            lines += [
                "",
                "numpy PRM stages (ms per plan, median): "
                + ", ".join(
                    f"{k} {v:.2f}" for k, v in report["numpy_stages"].items()
                ),
            ]
    else:
        lines.append(
            f"profile unavailable: {(prof or {}).get('error', 'not run')}"
        )
    lines += ["", "## Targets of BENCHMARKS.md (this run)", ""]
    lines += ["| target | goal | measured |", "|---|---|---|"]
    for t in report.get("targets", []):
        lines.append(f"| {t[0]} | {t[1]} | {t[2]} |")
    lines.append("")
    return "\n".join(lines)


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method, marker in (("astar-prm", "o"), ("prm", "s")):
        pts = sorted(
            (r["batch"], r["ms_per_plan"])
            for r in report["rows"]
            if r["section"] == "batch"
            and r.get("method") == method
            and r["system"].startswith("jaxprm")
            and "devices" not in r["system"]
            and "smoothing" not in r["system"]
            and not r.get("error")
        )
        if pts:
            b, ms = zip(*pts, strict=True)
            ax1.plot(b, ms, marker=marker, label=f"jaxprm {method}")
    base = report["baselines"]
    if base.get("numpy_ms"):
        ax1.axhline(base["numpy_ms"], color="k", ls="--", label="numpy PRM")
    if base.get("ompl_ms"):
        ax1.axhline(base["ompl_ms"], color="r", ls=":", label="OMPL PRM")
    ax1.set_xscale("log", base=2)
    ax1.set_yscale("log")
    ax1.set_xlabel("batch size")
    ax1.set_ylabel("ms per plan (amortised)")
    prob = report["problem"]
    ax1.set_title(f"N = {prob['n_nodes']}, k = {prob['k']}")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    for system, marker in (
        ("jaxprm astar-prm", "o"),
        ("jaxprm prm", "s"),
        ("numpy PRM", "^"),
    ):
        pts = sorted(
            (r["n_nodes"], r["run_s_median"])
            for r in report["rows"]
            if r["section"] == "scaling"
            and r["system"] == system
            and not r.get("error")
        )
        if pts:
            n, s = zip(*pts, strict=True)
            ax2.plot(n, s, marker=marker, label=system)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("roadmap nodes N")
    ax2.set_ylabel("seconds per roadmap (batch 1)")
    ax2.set_title("one roadmap")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    m = report["machine"]
    fig.suptitle(
        f"{m['cpu_count']} x {m['cpu_model']}, "
        f"{', '.join(m.get('devices', []))} ({report['mode']})",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------
# The benchmark.


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--out",
        help="output folder (default experiments/results; with --quick or "
        "--smoke experiments/results/quick or smoke, so that the full "
        "run's files stay)",
    )
    parser.add_argument(
        "--map", type=existing_file, default="maps/warehouse.yaml"
    )
    parser.add_argument("--jax-cache", action="store_true")
    parser.add_argument("--no-ompl", action="store_true")
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="a few-minute test of this script (N=300, batch 1, 2 seeds)",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--spec", help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        result = WORKERS[args.worker](json.loads(args.spec))
        Path(args.result).write_text(json.dumps(result))
        return

    t_start = time.perf_counter()
    quick = args.quick
    mode = "smoke" if args.smoke else "quick" if quick else "full"
    if args.out:
        out_dir = Path(args.out)
    else:
        out_dir = HERE / "results" / ("" if mode == "full" else mode)

    def log(msg):
        print(msg, flush=True)

    map_path = args.map
    data, start, goal = load_problem(map_path)
    machine = machine_info()
    machine["loadavg_start"] = [round(x, 2) for x in os.getloadavg()]
    log(
        f"machine: {machine['cpu_count']} x {machine['cpu_model']}, "
        f"load {machine['loadavg_start']}"
    )

    from geodesic import cached_geodesic

    stem = Path(map_path).stem
    geo = cached_geodesic(
        data.occupancy,
        data.resolution,
        data.origin,
        start,
        goal,
        RADIUS,
        HERE / "results" / f"geodesic_{stem}.json",
        extra_key=stem,
    )
    optimum = geo["length"]
    log(
        f"reference optimum {optimum:.2f} m (+- {geo['error_bound']:.2f}, "
        f"{geo_note(geo)})"
    )

    tmp_dir = tempfile.TemporaryDirectory()
    problem_npz = Path(tmp_dir.name) / "problem.npz"
    save_problem(problem_npz, data, start, goal)
    common = dict(map=map_path, jax_cache=args.jax_cache)
    base_common = dict(common, problem=str(problem_npz))
    n_base, seeds_all = N_NODES, SEEDS
    batches = [1, 64] if quick else [1, 16, 64, 256, 1024]
    methods = ("astar-prm",) if quick else ("astar-prm", "prm")
    scale_n = [1000] if quick else [1000, 3000, 10_000, 100_000]
    min_seconds = 1.0 if quick else 3.0
    if args.smoke:
        n_base, seeds_all, batches, scale_n = 300, 2, [1], [300]
        min_seconds = 0.0
    rows, quality, notes = [], [], []
    baselines = {}
    numpy_stages = None
    ompl_installed = False

    # Baselines first.
    log("numpy PRM ...")
    res = run_worker(
        "numpy", dict(base_common, n_nodes=n_base, k=K, seeds=seeds_all), log
    )
    if res.get("error"):
        rows.append(dict(section="batch", system="numpy PRM", **res))
    else:
        baselines["numpy_ms"] = res["ms_per_plan"]
        rows.append(
            dict(
                section="batch",
                system="numpy PRM",
                batch=1,
                run_ms_per_call=res["ms_per_plan"],
                ms_per_plan=res["ms_per_plan"],
                plans_per_s=1e3 / res["ms_per_plan"],
                peak_rss_mib=res["peak_rss_mib"],
                edt_ms=1e3 * res["edt_s"],
            )
        )
        quality.append(quality_row("numpy PRM", res["per_plan"], optimum))
        notes.append(
            f"- numpy PRM: median over {seeds_all} seeds of sequential plans; "
            "the "
            f"distance transform, once per map, took {1e3 * res['edt_s']:.0f}"
            " ms and is not included. Stages (median ms): "
            + ", ".join(f"{k} {v:.2f}" for k, v in res["stage_ms"].items())
            + "."
        )
        numpy_stages = res["stage_ms"]
    log(f"    {baselines.get('numpy_ms', float('nan')):.1f} ms/plan")

    if not args.no_ompl:
        for safe in (True, False):
            label = "OMPL PRM" if safe else "OMPL PRM (default res., unsafe)"
            log(f"{label} ...")
            seeds = (3 if quick else seeds_all) if safe else seeds_all
            seeds = min(seeds, seeds_all)
            res = run_worker(
                "ompl",
                dict(base_common, n_nodes=n_base, k=K, seeds=seeds, safe=safe),
                log,
            )
            if res.get("installed") is False:
                notes.append("- OMPL not installed: " + res["error"])
                log("    OMPL not installed")
                break
            if res.get("error"):
                rows.append(dict(section="batch", system=label, **res))
                continue
            ompl_installed = True
            if safe:
                baselines["ompl_ms"] = res["ms_per_plan"]
            rows.append(
                dict(
                    section="batch",
                    system=label,
                    batch=1,
                    run_ms_per_call=res["ms_per_plan"],
                    ms_per_plan=res["ms_per_plan"],
                    plans_per_s=1e3 / res["ms_per_plan"],
                    peak_rss_mib=res["peak_rss_mib"],
                    grow_ms=res["grow_ms"],
                    solve_ms=res["solve_ms"],
                    simplify_ms=res["simplify_ms"],
                )
            )
            quality.append(quality_row(label, res["per_plan"], optimum))
            motions = median(res["per_plan"]["checked_motions"])
            notes.append(
                f"- {label}: median over {seeds} seeds of grow (to "
                f"{n_base - 2} milestones) + solve = {res['grow_ms']:.0f} + "
                f"{res['solve_ms']:.0f} ms; simplifySolution another "
                f"{res['simplify_ms']:.0f} ms (not in ms/plan); Python "
                f"validity checker with clearance {res['clearance_m']:.2f} m; "
                f"{motions:.0f} motions checked per plan."
            )
            log(f"    {res['ms_per_plan']:.0f} ms/plan")
    else:
        notes.append("- OMPL skipped (--no-ompl).")

    jax_meta = {}
    batch_results = {}
    # The batch sizes of each method, then the largest A*-PRM batch sharded
    # over the two cores as two host devices (plan_batch's default mesh).
    # Then the default pipeline (gradient smoothing, 200 Adam steps of 0.1
    # m) at batch 64, the same with 100 steps, 50 steps of 0.2 m, and the
    # certified B-spline smoothing (the rule of OMPL's smoothBSpline): the
    # time and path quality to hold against OMPL's simplified paths. Last,
    # A*-PRM at batch 1 and 64 compiled with FAST_COMPILE: its compile time
    # and run time. Each run: (method, batch, devices, smoothing, steps,
    # Adam step size in metres, FAST_COMPILE); None: the default.
    sharded, smoothed, fast_compiled = {}, {}, {}
    runs = [
        (m, b, 1, SMOOTHING, None, None, False)
        for m in methods
        for b in batches
    ]
    if quick:
        runs.append(("astar-prm", 64, 1, "gradient", None, None, False))
    elif not args.smoke:
        big = max(batches)
        runs.append(("astar-prm", big, 2, SMOOTHING, None, None, False))
        runs.append(("astar-prm", 64, 1, "gradient", None, None, False))
        runs.append(("astar-prm", 64, 1, "gradient", 100, None, False))
        runs.append(("astar-prm", 64, 1, "gradient", 50, 0.2, False))
        runs.append(("astar-prm", 64, 1, "bspline", None, None, False))
        for b in (1, 64):
            runs.append(("astar-prm", b, 1, SMOOTHING, None, None, True))
    for method, batch, devices, smoothing, steps, rate, fast in runs:
        log(
            f"jaxprm {method} batch {batch}, {devices} device(s), "
            f"smoothing {smoothing!r}"
            + (f", {steps} steps" if steps else "")
            + (f" of {rate:g} m" if rate else "")
            + (", FAST_COMPILE" if fast else "")
            + " ..."
        )
        spec = dict(
            common,
            method=method,
            n_nodes=n_base,
            k=K,
            batch=batch,
            min_seconds=min_seconds,
            devices=devices,
            smoothing=smoothing,
            smoothing_steps=steps,
            learning_rate=rate,
            fast_compile=fast,
        )
        res = run_worker("jaxprm", spec, log)
        system = f"jaxprm {method}"
        if devices > 1:
            system += f" ({devices} CPU devices)"
        if smoothing != SMOOTHING:
            system += f", {smoothing} smoothing"
        if steps:
            system += f" ({steps} steps" + (f" of {rate:g} m)" if rate else ")")
        if fast:
            system += ", FAST_COMPILE"
        if res.get("error"):
            rows.append(
                dict(
                    section="batch",
                    system=system,
                    method=method,
                    batch=batch,
                    error=res["error"],
                )
            )
            continue
        if fast:
            fast_compiled[(method, batch)] = res
        elif smoothing != SMOOTHING:
            smoothed[(system, batch)] = res
            quality.append(
                quality_row(
                    f"{system} (batch {batch})", res["per_plan"], optimum
                )
            )
        elif devices > 1:
            sharded[(method, batch)] = res
        else:
            batch_results[(method, batch)] = res
            for k in ("jax", "devices", "backend", "xla_flags"):
                jax_meta[k] = res[k]
        rows.append(_batch_row(system, method, batch, res))
        log(
            f"    first {res['first_call_s']:.1f} s, "
            f"{res['ms_per_plan']:.2f} ms/plan, "
            f"{res['peak_rss_mib']:.0f} MiB"
        )
    for method in methods:
        # Quality from the largest batch run of this method (>= 12 plans).
        done = [b for b in batches if (method, b) in batch_results]
        if done:
            pick = max(done)
            quality.append(
                quality_row(
                    f"jaxprm {method} (batch {pick})",
                    batch_results[(method, pick)]["per_plan"],
                    optimum,
                )
            )

    # Scaling: one roadmap per call.
    for n in scale_n:
        for method in methods:
            system = f"jaxprm {method}"
            if n == n_base and (method, 1) in batch_results:
                res = batch_results[(method, 1)]
            else:
                log(f"jaxprm {method} N={n} batch 1 ...")
                res = run_worker(
                    "jaxprm",
                    dict(
                        common,
                        method=method,
                        n_nodes=n,
                        k=K,
                        batch=1,
                        min_runs=3,
                        min_seconds=0.0,
                        path_capacity=scaling_path_capacity(n),
                    ),
                    log,
                )
            if res.get("error"):
                rows.append(
                    dict(
                        section="scaling",
                        system=system,
                        n_nodes=n,
                        error=res["error"],
                    )
                )
                continue
            pp = res["per_plan"]
            ok = np.asarray(pp["success"], bool)
            lengths = np.asarray(pp["length"], float)[ok] / optimum
            rows.append(
                dict(
                    section="scaling",
                    system=system,
                    method=method,
                    n_nodes=n,
                    first_call_s=res["first_call_s"],
                    run_s_median=res["run_s_median"],
                    peak_rss_mib=res["peak_rss_mib"],
                    success_rate=float(ok.mean()),
                    valid_nodes=median(pp["valid_nodes"]),
                    sweeps=median(pp["sweeps"]),
                    length_ratio=median(lengths),
                    status=status_text(res, len(ok)),
                    path_capacity=res["path_capacity"],
                )
            )
            log(
                f"    N={n}: first {res['first_call_s']:.1f} s, run "
                f"{res['run_s_median']:.3f} s, {res['peak_rss_mib']:.0f} MiB"
            )
        log(f"numpy PRM N={n} ...")
        res = run_worker(
            "numpy", dict(base_common, n_nodes=n, k=K, seeds=3), log
        )
        if res.get("error"):
            rows.append(
                dict(
                    section="scaling",
                    system="numpy PRM",
                    n_nodes=n,
                    error=res["error"],
                )
            )
        else:
            pp = res["per_plan"]
            ok = np.asarray(pp["success"], bool)
            rows.append(
                dict(
                    section="scaling",
                    system="numpy PRM",
                    n_nodes=n,
                    first_call_s=None,
                    run_s_median=res["ms_per_plan"] / 1e3,
                    peak_rss_mib=res["peak_rss_mib"],
                    success_rate=float(ok.mean()),
                    valid_nodes=median(pp["valid_nodes"]),
                    sweeps=None,
                    length_ratio=median(
                        np.asarray(pp["length"], float)[ok] / optimum
                    ),
                )
            )

    growth = {}
    for system in ("jaxprm astar-prm", "jaxprm prm", "numpy PRM"):
        t = {
            r["n_nodes"]: r["run_s_median"]
            for r in rows
            if r["section"] == "scaling"
            and r["system"] == system
            and not r.get("error")
        }
        if 1000 in t and 3000 in t:
            growth[f"{system} time N=1000 -> 3000"] = t[3000] / t[1000]
        if 1000 in t and 10_000 in t:
            growth[f"{system} time N=1000 -> 10000"] = t[10_000] / t[1000]

    if quick:
        profile = dict(kind="profile", error="not run by --quick")
    else:
        log("profile ...")
        prof_batch = 2 if args.smoke else 64
        profile = run_worker(
            "profile",
            dict(
                common,
                method="astar-prm",
                n_nodes=n_base,
                k=K,
                batch=prof_batch,
            ),
            log,
        )

    machine.update(jax_meta)
    if ompl_installed:
        try:
            from importlib.metadata import version

            machine["ompl"] = version("ompl")
        except Exception:  # noqa: BLE001
            machine["ompl"] = "installed"
    machine["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]

    targets = build_targets(
        rows,
        baselines,
        batch_results,
        growth,
        quality,
        sharded,
        smoothed,
        fast_compiled,
    )
    report = dict(
        mode=mode,
        started=time.strftime("%Y-%m-%d %H:%M:%S"),
        wall_s=time.perf_counter() - t_start,
        jax_cache=args.jax_cache,
        machine=machine,
        problem=dict(
            map=map_path,
            width=int(data.occupancy.shape[1]),
            height=int(data.occupancy.shape[0]),
            resolution=data.resolution,
            start=[round(float(x), 3) for x in start],
            goal=[round(float(x), 3) for x in goal],
            n_nodes=n_base,
            k=K,
            radius=RADIUS,
        ),
        geodesic={k: v for k, v in geo.items() if k != "path"},
        baselines=baselines,
        baseline_notes=notes,
        ompl_installed=ompl_installed,
        rows=rows,
        quality=quality,
        growth=growth,
        profile=profile,
        numpy_stages=numpy_stages,
        targets=targets,
        per_plan={
            f"{m}/{b}": r["per_plan"] for (m, b), r in batch_results.items()
        }
        | {f"{name}/{b}": r["per_plan"] for (name, b), r in smoothed.items()},
    )
    write_outputs(report, out_dir, log)
    print()
    print(render_markdown(report))


def build_targets(
    rows,
    baselines,
    batch_results,
    growth,
    quality,
    sharded=None,
    smoothed=None,
    fast_compiled=None,
) -> list:
    """The BENCHMARKS.md targets beside what this run measured."""
    out = []
    by_system = {q["system"]: q for q in quality}
    big = [
        (f"batch {b}", r)
        for (m, b), r in batch_results.items()
        if m == "astar-prm" and b >= 64
    ] + [
        (f"batch {b}, 2 CPU devices", r)
        for (m, b), r in (sharded or {}).items()
        if m == "astar-prm" and b >= 64
    ]
    if big:
        b, r = min(big, key=lambda x: x[1]["ms_per_plan"])
        out.append(
            (
                "A*-PRM N=1000 k=10 batch >= 64",
                "<= 2.5 ms/plan",
                f"{r['ms_per_plan']:.2f} ms/plan ({b})",
            )
        )
        for name, key, goal in (
            ("vs OMPL PRM", "ompl_ms", ">= 50x"),
            ("vs numpy PRM", "numpy_ms", ">= 4x"),
        ):
            if baselines.get(key):
                out.append(
                    (
                        name,
                        goal,
                        f"{baselines[key] / r['ms_per_plan']:.1f}x",
                    )
                )
            else:
                out.append((name, goal, "not measured"))
    ompl_q = by_system.get("OMPL PRM")
    for (system, b), r in (smoothed or {}).items():
        name = f"{system} (batch {b})"
        q = by_system.get(name)
        if not (baselines.get("ompl_ms") and q and ompl_q):
            continue
        # The target asks for the OMPL ratio at the same or better
        # success and path quality; OMPL's paths are simplified.
        out.append(
            (
                "vs OMPL PRM at its path quality or better",
                ">= 50x, success and length no worse",
                f"{baselines['ompl_ms'] / r['ms_per_plan']:.1f}x "
                f"({r['ms_per_plan']:.2f} ms/plan, {name}); success "
                f"{q['success_first12']} against {ompl_q['success_first12']}; "
                f"length / L* {pm(q['length_ratio'])} against "
                f"{pm(ompl_q['length_ratio'])} (OMPL simplified)",
            )
        )
    compiles = [
        r["compile_s"] for r in batch_results.values() if r["batch"] > 0
    ]
    estimates = [
        r["compile_s_est"] for r in batch_results.values() if r["batch"] > 0
    ]
    if compiles:
        out.append(
            (
                "compile time of one configuration",
                "<= 10 s",
                f"{min(compiles):.1f}-{max(compiles):.1f} s (JAX's trace, "
                f"lower and compile; first call - run: "
                f"{min(estimates):.1f}-{max(estimates):.1f} s)",
            )
        )
    for (method, b), r in sorted((fast_compiled or {}).items()):
        default = batch_results.get((method, b))
        slower = (
            f", {r['ms_per_plan'] / default['ms_per_plan']:.2f}x the "
            f"default's {default['ms_per_plan']:.2f} ms/plan"
            if default
            else ""
        )
        out.append(
            (
                f"compile time, {method} batch {b} with FAST_COMPILE",
                "<= 10 s",
                f"{r['compile_s']:.1f} s; {r['ms_per_plan']:.2f} ms/plan"
                + slower,
            )
        )
    for system in ("jaxprm astar-prm", "jaxprm prm"):
        key = f"{system} time N=1000 -> 3000"
        out.append(
            (
                f"{system} N=1000 -> 3000",
                "<= 3.3x",
                f"{growth[key]:.2f}x" if key in growth else "not measured",
            )
        )
    big_n = [
        r
        for r in rows
        if r["section"] == "scaling"
        and r.get("n_nodes") == 100_000
        and r["system"].startswith("jaxprm")
        and not r.get("error")
    ]
    for r in big_n:
        out.append(
            (
                f"{r['system']} N=100,000",
                "<= 5 s and <= 4 GiB",
                f"{r['run_s_median']:.2f} s, "
                f"{r['peak_rss_mib'] / 1024:.2f} GiB",
            )
        )
    if not big_n:
        out.append(("N=100,000 one roadmap", "<= 5 s, <= 4 GiB", "not run"))
    for q in quality:
        if q["system"].startswith("jaxprm astar-prm"):
            out.append(
                (
                    f"success, first {SEEDS} seeds",
                    "100%",
                    f"{q['success_first12']} ({q['system']})",
                )
            )
            out.append(
                (
                    "final length / geodesic optimum",
                    "<= 1.01",
                    f"{pm(q['length_ratio'])} ({q['system']})",
                )
            )
    return out


if __name__ == "__main__":
    main()
