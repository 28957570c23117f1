"""Per-stage profile of one A*-PRM plan on the warehouse reference problem.

Each stage of `planner._plan_one` (node sampling, dense neighbours, edge
certification, Eq. 1 selection, relaxation, path extraction + shortcuts) is
jitted on its own, vmapped over a batch of problems that share the map, and
fed the previous stage's outputs; the whole plan is timed too. Prints the
compile time and the median run time (ms per plan) of each.

    python experiments/profile_stages.py [--batch 16] [--repeats 3]

Run it against another copy of the package (for a before/after table on the
same machine) by putting that copy first on PYTHONPATH.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from script_support import positive_int  # experiments/ is on the path

import jaxprm
from jaxprm import planner, roadmap, search
from jaxprm.sampling import sample_nodes

ROOT = Path(__file__).resolve().parent.parent


def timed(fn, args, repeats):
    """(compile seconds, median run seconds, output) of a jitted fn."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    if os.environ.get("PROFILE_KERNELS"):
        text = compiled.as_text()
        print(
            f"  kernels {text.count('fusion(')}, loops {text.count(' while(')}"
        )
    out = jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t0)
    return compile_s, statistics.median(runs), out


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=positive_int, default=16)
    parser.add_argument("--repeats", type=positive_int, default=3)
    parser.add_argument("--nodes", type=int, default=1000)
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument(
        "--smoothing",
        default="none",
        help="the full plan's smoothing stage (where the planner has one)",
    )
    args = parser.parse_args()

    map_path = ROOT / "maps/warehouse.yaml"
    grid_map = jaxprm.load_map(map_path)
    start, goal = jaxprm.reference_problem(map_path)
    options = {}
    if "smoothing" in {
        f.name for f in dataclasses.fields(planner.PlannerConfig)
    }:
        options["smoothing"] = args.smoothing
    config = planner.PlannerConfig(n_nodes=args.nodes, k_max=args.k, **options)
    b, n, c = args.batch, config.n_nodes, config.candidates
    keys = jax.random.split(jax.random.key(0), b)
    starts = jnp.asarray(np.tile(start, (b, 1)), jnp.float32)
    goals = jnp.asarray(np.tile(goal, (b, 1)), jnp.float32)
    radius = jnp.full((b,), 0.5, jnp.float32)
    mu = jnp.zeros((b,), jnp.float32)
    k = jnp.full((b,), args.k, jnp.int32)
    frac = jnp.full((b,), 0.7, jnp.float32)
    width = jnp.asarray(
        0.25
        * np.linalg.norm(np.asarray(goal) - np.asarray(start))
        * np.ones(b),
        jnp.float32,
    )
    certify = dict(
        trace_steps=config.trace_steps,
        dense_samples=config.dense_samples,
        window=config.window,
    )
    field = None
    collision_field = getattr(jaxprm.collision, "collision_field", None)
    if collision_field is not None:
        field = jax.jit(collision_field)(grid_map)

    def vm(fn):
        # The map (and its collision field) is an argument, not a closed-over
        # constant, as in the planner: constants would slow compilation.
        def lifted(m, fld, *xs):
            return jax.vmap(lambda *ys: fn(m, fld, *ys))(*xs)

        return lambda *xs: (jax.jit(lifted), (grid_map, field) + xs)

    def sample(grid_map, field, key, s, g, r, f, w):
        nodes = sample_nodes(key, grid_map, s, g, n, f, w, r, config.window)
        return nodes.xy, nodes.valid.at[1].set(
            nodes.valid[1] & ~jnp.all(s == g)
        )

    def knn(grid_map, field, xy, valid):
        # Older package copies return (idx, dist), newer ones add `exact`.
        return roadmap.dense_candidates(xy, valid, c)[:2]

    # The planner's pair dedupe, where the package copy has one.
    pairs = {}
    if hasattr(planner, "pair_capacity"):
        pairs["pair_capacity"] = planner.pair_capacity(config)

    def edges(grid_map, field, xy, cand, r):
        free, length, check = roadmap.certify_table(
            grid_map,
            xy,
            cand,
            r,
            buffer_size=max(1, math.ceil(config.edge_buffer * n * c)),
            field=field,
            **pairs,
            **certify,
        )
        return free, length, check.buffered, check.overflow

    def select(grid_map, field, xy, cand, cand_dist, free, length, g, kk, m):
        h = roadmap.heuristic(xy, g, config.heuristic)
        k_node = roadmap.dynamic_k(h, h[0], kk, config.k_rule)
        free_dist = jnp.where(free, cand_dist, jnp.inf)
        nbr, pick = roadmap.select_neighbors(
            cand, free_dist, h, k_node, config.k_max, 0.5
        )
        length = jnp.take_along_axis(length, pick, axis=1)
        weight = roadmap.edge_weights(grid_map, xy, nbr, length, m)
        weight = jnp.where(nbr < n, weight, jnp.inf)
        return nbr, weight, h

    def relax(grid_map, field, nbr, weight, h):
        found = search.relax(nbr, weight, 0, 1, h, 1.0)
        return found.cost, found.parent, found.sweeps

    def path(grid_map, field, xy, parent, cost, r):
        node_path = search.extract_path(parent, 0, 1, config.path_capacity)
        pts = xy[node_path.nodes]
        count = jnp.where(jnp.isfinite(cost[1]), node_path.count, 0)
        return planner.shortcut_path(grid_map, pts, count, r, config)

    prepared = planner.prepare_batch(
        grid_map,
        np.tile(start, (b, 1)),
        np.tile(goal, (b, 1)),
        keys,
        config,
        radius=0.5,
    )
    params = prepared[5]

    def full(grid_map, keys, s, g, p):
        return planner._plan_vmapped(keys, grid_map, s, g, p, config, None)

    rows = []
    rep = args.repeats

    def stage(name, fn_args):
        fn, fargs = fn_args
        compile_s, run_s, out = timed(fn, fargs, rep)
        rows.append((name, compile_s, 1e3 * run_s / b))
        return out

    xy, valid = stage(
        "sample nodes", vm(sample)(keys, starts, goals, radius, frac, width)
    )
    cand, cand_dist = stage("dense knn + top_k", vm(knn)(xy, valid))
    free, length, buffered, overflow = stage(
        "edge certification", vm(edges)(xy, cand, radius)
    )
    nbr, weight, h = stage(
        "select + weigh",
        vm(select)(xy, cand, cand_dist, free, length, goals, k, mu),
    )
    cost, parent, sweeps = stage("relaxation", vm(relax)(nbr, weight, h))
    stage("path + shortcut", vm(path)(xy, parent, cost, radius))
    res = stage(
        "full plan", (jax.jit(full), (grid_map, keys, starts, goals, params))
    )
    total = sum(r[2] for r in rows[:-1])

    print(f"jaxprm from {os.path.dirname(jaxprm.__file__)}")
    print(
        f"{jax.devices()[0].device_kind}, {os.cpu_count()} cpus, "
        f"batch {b}, N={n}, C={c}, medians of {rep} runs"
    )
    print(f"{'stage':<22}{'compile s':>10}{'ms/plan':>10}")
    for name, compile_s, ms in rows:
        print(f"{name:<22}{compile_s:>10.2f}{ms:>10.2f}")
    print(f"{'sum of stages':<22}{'':>10}{total:>10.2f}")
    print(
        f"buffered slots per plan: {float(np.mean(buffered)):.0f} of "
        f"{n * c} (overflow: {bool(np.any(overflow))}); "
        f"sweeps {float(np.mean(sweeps)):.1f}; success "
        f"{int(np.sum(res.success))}/{b}; mean length "
        f"{float(np.mean(np.asarray(res.length))):.2f}; valid edges "
        f"{float(np.mean(np.asarray(res.valid_edges))):.1f}"
    )


if __name__ == "__main__":
    main()
