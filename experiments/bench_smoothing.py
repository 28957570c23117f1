"""Benchmark: batched gradient smoothing of shortcut PRM paths.

Times `jax.jit(jax.vmap(smooth_path))` on 64 paths x 128 waypoints x 200
adam steps, and the same run one path after another as `plan_batch`
smooths (`sharding.one_problem_at_a_time`), on the warehouse map
(maps/warehouse.yaml when present, else a synthetic 550 x 897 map of
rectangular racks with 1 m cells). Compile time is reported apart; the
figure is the median of 5 timed runs. The paths are certified shortcut
paths of a small host-side PRM (numpy + scipy, kept here so the benchmark
does not depend on the planner), resampled to 128 waypoints. Path quality
before and after smoothing is printed as well.

Usage::

    python experiments/bench_smoothing.py [--paths 64] [--steps 200]
"""

from __future__ import annotations

import argparse
import functools
import os
import pathlib
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from jaxprm.collision import certify_segments, clearance_lower_bound
from jaxprm.maps import GridMap
from jaxprm.metrics import path_metrics
from jaxprm.sharding import one_problem_at_a_time
from jaxprm.smoothing import resample_path, smooth_path

ROOT = pathlib.Path(__file__).resolve().parents[1]


def warehouse_map() -> tuple[GridMap, str]:
    """The shipped warehouse map, or a synthetic one of the same size."""
    yaml_path = ROOT / "maps" / "warehouse.yaml"
    if yaml_path.exists():
        from jaxprm.map_files import load_map

        return load_map(str(yaml_path)), str(yaml_path.relative_to(ROOT))
    return synthetic_warehouse(), "synthetic 550x897 racks"


def synthetic_warehouse(height: int = 550, width: int = 897) -> GridMap:
    """Racks (long rectangles) in aisles, walls and a few pillars, 1 m."""
    occ = np.zeros((height, width), bool)
    rng = np.random.default_rng(7)
    # Rack blocks: 8 m deep, 60-90 m long, with cross aisles.
    for top in range(90, height - 90, 40):
        x = 100
        while x < width - 120:
            length = int(rng.integers(60, 90))
            occ[top : top + 8, x : x + length] = True
            x += length + int(rng.integers(14, 24))
    # Interior walls with doors.
    occ[20:260, 440:446] = True
    occ[300:530, 620:626] = True
    # Pillars.
    for _ in range(40):
        r, c = rng.integers(20, height - 20), rng.integers(20, width - 20)
        occ[r : r + 4, c : c + 4] = True
    # Keep the paper's start (50, 50) and goal (847, 500) regions open.
    occ[30:70, 30:70] = False
    occ[480:520, 827:867] = False
    return GridMap.from_occupancy(occ, resolution=1.0)


def shortcut_paths(
    grid_map: GridMap,
    n_paths: int,
    capacity: int,
    radius: float,
    seed: int = 0,
    n_nodes: int = 3000,
    k: int = 12,
):
    """Certified shortcut paths of a host-side PRM, padded to capacity.

    Returns:
      (points [n_paths, capacity, 2] float32, counts [n_paths] int32).
    """
    rng = np.random.default_rng(seed)
    h, w = grid_map.shape
    res = float(grid_map.resolution)
    origin = np.asarray(grid_map.origin)
    lo, hi = origin, origin + res * np.array([w, h])
    cand = rng.uniform(lo, hi, size=(4 * n_nodes, 2)).astype(np.float32)
    bound = np.asarray(clearance_lower_bound(grid_map, jnp.asarray(cand), 2))
    nodes = cand[bound > radius + 0.05][:n_nodes]
    tree = cKDTree(nodes)
    _, nbr = tree.query(nodes, k + 1)
    src = np.repeat(np.arange(len(nodes)), k)
    dst = nbr[:, 1:].reshape(-1)
    check = jax.jit(certify_segments, static_argnames=("dense_samples",))
    free = np.asarray(
        check(
            grid_map,
            jnp.asarray(nodes[src]),
            jnp.asarray(nodes[dst]),
            radius,
            dense_samples=64,
        ).free
    )
    length = np.linalg.norm(nodes[src] - nodes[dst], axis=1)
    graph = coo_matrix(
        (length[free], (src[free], dst[free])), shape=(len(nodes),) * 2
    ).tocsr()
    points = np.zeros((n_paths, capacity, 2), np.float32)
    counts = np.zeros((n_paths,), np.int32)
    made = 0
    while made < n_paths:
        s, g = rng.choice(len(nodes), 2, replace=False)
        if np.linalg.norm(nodes[s] - nodes[g]) < 0.5 * min(h, w) * res:
            continue
        dist, pred = dijkstra(
            graph, directed=False, indices=s, return_predecessors=True
        )
        if not np.isfinite(dist[g]):
            continue
        path = [g]
        while path[-1] != s:
            path.append(pred[path[-1]])
        path = nodes[np.array(path[::-1])]
        path = _shortcut(grid_map, path, radius, check)
        if len(path) > capacity:
            continue
        points[made, : len(path)] = path
        points[made, len(path) :] = path[-1]
        counts[made] = len(path)
        made += 1
    return points, counts


def _shortcut(grid_map, path, radius, check, pad: int = 64):
    """Greedy shortcutting: from each vertex jump to the furthest visible.

    Pairs are padded to a fixed number so that one compile serves all.
    """
    n = len(path)
    i_idx, j_idx = np.triu_indices(n, 1)
    size = max(pad * (pad - 1) // 2, len(i_idx))
    starts = np.zeros((size, 2), np.float32)
    ends = np.zeros((size, 2), np.float32)
    starts[: len(i_idx)] = path[i_idx]
    ends[: len(i_idx)] = path[j_idx]
    active = np.arange(size) < len(i_idx)
    free = np.asarray(
        check(
            grid_map,
            jnp.asarray(starts),
            jnp.asarray(ends),
            radius,
            dense_samples=64,
            active=jnp.asarray(active),
        ).free
    )[: len(i_idx)]
    visible = np.zeros((n, n), bool)
    visible[i_idx, j_idx] = free
    out, i = [0], 0
    while i < n - 1:
        j = max(jj for jj in range(i + 1, n) if visible[i, jj] or jj == i + 1)
        out.append(j)
        i = j
    return path[np.array(out)]


def timed_calls(fn, inputs, runs: int):
    """(compile seconds, run seconds per call, last result) of jit(fn)."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*inputs).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        result = jax.block_until_ready(compiled(*inputs))
        times.append(time.perf_counter() - t0)
    return compile_s, times, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=64)
    parser.add_argument("--waypoints", type=int, default=128)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument(
        "--radius", type=float, default=0.5, help="certification radius, m"
    )
    parser.add_argument(
        "--smooth-radius",
        type=float,
        default=0.0,
        help="radius passed to smooth_path (its default), m",
    )
    args = parser.parse_args()

    grid_map, map_name = warehouse_map()
    points, counts = shortcut_paths(grid_map, args.paths, 64, args.radius)
    waypoints = jax.vmap(resample_path, in_axes=(0, 0, None))(
        jnp.asarray(points), jnp.asarray(counts), args.waypoints
    )
    smooth = functools.partial(smooth_path, steps=args.steps)

    def one(q, m, r):
        return smooth(q, m, radius=r)

    radius = jnp.float32(args.smooth_radius)
    inputs = (waypoints, grid_map, radius)
    compile_s, times, result = timed_calls(
        jax.vmap(one, (0, None, None)), inputs, args.runs
    )
    # As plan_batch runs it: one path after another under the vmap, so
    # each path's bits do not depend on the batch.
    compile_seq_s, times_seq, seq = timed_calls(
        jax.vmap(one_problem_at_a_time(one), (0, None, None)), inputs, args.runs
    )
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())

    m = waypoints.shape[1]
    full = jnp.full((args.paths,), m, jnp.int32)
    metrics = jax.jit(jax.vmap(path_metrics, in_axes=(None, 0, 0)))
    before_poly = metrics(grid_map, jnp.asarray(points), jnp.asarray(counts))
    before = metrics(grid_map, waypoints, full)
    after = result.metrics  # path_metrics of the smoothed waypoints

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, "
        f"jax {jax.__version__} on {jax.devices()[0].platform}, "
        f"load average {load}"
    )
    print(
        f"map: {map_name} {grid_map.shape}, resolution "
        f"{float(grid_map.resolution)} m"
    )
    print(
        f"batch: {args.paths} paths x {m} waypoints x {args.steps} adam "
        f"steps; paths certified at radius {args.radius} m, smoothed with "
        f"radius {args.smooth_radius} m and the default weights"
    )
    print(f"compile: {compile_s:.2f} s")
    print(
        f"run: median {statistics.median(times):.3f} s of {args.runs} "
        f"(min {min(times):.3f}, max {max(times):.3f})"
    )
    print(
        f"one path at a time (as in plan_batch): compile {compile_seq_s:.2f}"
        f" s, run median {statistics.median(times_seq):.3f} s (min "
        f"{min(times_seq):.3f}, max {max(times_seq):.3f}); cost "
        f"{float(seq.cost_after.mean()):.1f}"
    )
    print(
        f"cost: mean {float(result.cost_before.mean()):.1f} -> "
        f"{float(result.cost_after.mean()):.1f}, never increased: "
        f"{bool(jnp.all(result.cost_after <= result.cost_before))}"
    )
    for name, v in (
        ("shortcut polyline", before_poly),
        ("resampled", before),
        ("smoothed", after),
    ):
        print(
            f"{name:>17}: length {float(v.length.mean()):7.1f} m, "
            f"smoothness {float(v.smoothness.mean()):6.3f} deg/m, "
            f"max curvature {float(v.max_curvature.mean()):6.3f} 1/m "
            f"(< 0.3: {int(v.curvature_ok.sum())}/{args.paths}), "
            f"min clearance {float(v.min_clearance.mean()):5.2f} m "
            f"(worst {float(v.min_clearance.min()):5.2f}, "
            f">= 0.5 m: {int(v.clearance_ok.sum())}/{args.paths})"
        )


if __name__ == "__main__":
    main()
