"""Interleaved A/B timing of plan_batch (or replan_batch) against a commit.

On a shared machine two runs of a benchmark minutes apart differ by more
than most changes gain. This script imports the working tree's `jaxprm`
and a copy of the package at another commit (extracted with `git archive`
and imported as `jaxprm_base`; the package uses relative imports only) into
one process, compiles both, then alternates their calls, so both see the
same load. It checks that both give the same bits (plans of the same keys)
and prints the median and minimum ms per plan of each. With `--replan`
it times `replan_batch` after the local change of `experiments/dynamic.py`
(a 6 x 6 m pallet on the middle of the first path, previous map given)
and compares the plans and the roadmaps' common fields. With `--compile R`
it times compilation instead: R rounds, each clearing JAX's caches and
making each package's first call, alternately; it prints what JAX reports
for tracing, lowering and XLA compilation (as `experiments/bench.py` does).
`--fast-compile` builds the working tree's plans (or replans) with
`jaxprm.FAST_COMPILE` (compare with HEAD for that option alone).

    python experiments/ab_compare.py BASE_COMMIT [--batch 64]
        [--calls 21] [--smoothing none] [--nodes 1000] [--method astar-prm]
        [--path-capacity 128] [--replan] [--recheck CAPACITY] [--chunk C]
        [--fast-compile] [--compile ROUNDS]
"""

from __future__ import annotations

import argparse
import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
from bench import _compile_seconds

import jaxprm

ROOT = Path(__file__).resolve().parent.parent


def import_base(commit: str, into: Path):
    """The package at `commit`, imported as module `jaxprm_base`."""
    known = subprocess.run(
        [
            "git",
            "-C",
            str(ROOT),
            "rev-parse",
            "--verify",
            f"{commit}^{{commit}}",
        ],
        capture_output=True,
    )
    if known.returncode != 0:
        raise SystemExit(f"ab_compare.py: error: {commit!r} is not a commit")
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", commit, "jaxprm"],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    (into / "jaxprm").rename(into / "jaxprm_base")
    sys.path.insert(0, str(into))
    return importlib.import_module("jaxprm_base")


def chunk_option(pkg, args) -> dict:
    """The working tree's batch_chunk from --chunk (0: None), if given."""
    if args.chunk is None or pkg is not jaxprm:
        return {}
    return {"batch_chunk": args.chunk or None}


def fast_compile_option(pkg, args) -> dict:
    """The working tree's compiler_options from --fast-compile, if given."""
    if not args.fast_compile or pkg is not jaxprm:
        return {}
    return {"compiler_options": jaxprm.FAST_COMPILE}


def planner_for(pkg, args):
    """A function of a call number: plan_batch of fresh keys with `pkg`."""
    map_path = ROOT / "maps/warehouse.yaml"
    grid_map = pkg.load_map(map_path)
    start, goal = pkg.reference_problem(map_path)
    config = pkg.PlannerConfig(
        n_nodes=args.nodes,
        method=args.method,
        path_capacity=args.path_capacity,
        smoothing=args.smoothing,
        **chunk_option(pkg, args),
        **fast_compile_option(pkg, args),
    )
    starts = np.tile(start, (args.batch, 1))
    goals = np.tile(goal, (args.batch, 1))

    def run(i):
        keys = jax.random.split(jax.random.key(i), args.batch)
        return pkg.plan_batch(grid_map, starts, goals, keys, config, radius=0.5)

    return run


def replanner_for(pkg, args):
    """A function of a call number: replan_batch of fresh keys with `pkg`."""
    from dynamic import box_cells

    map_path = ROOT / "maps/warehouse.yaml"
    grid_map = pkg.load_map(map_path)
    start, goal = pkg.reference_problem(map_path)
    config = pkg.PlannerConfig(
        n_nodes=args.nodes,
        smoothing=args.smoothing,
        keep_roadmap=True,
        **chunk_option(pkg, args),
    )
    extra = fast_compile_option(pkg, args)
    if args.recheck is not None and pkg is jaxprm:
        extra["recheck_capacity"] = args.recheck
    replan_config = pkg.ReplanConfig(config, repair_nodes=32, **extra)
    starts = np.tile(start, (args.batch, 1))
    goals = np.tile(goal, (args.batch, 1))
    keys = jax.random.split(jax.random.key(0), args.batch)
    first = pkg.plan_batch(grid_map, starts, goals, keys, config, radius=0.5)
    path = first.waypoints(0)
    arc = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(arc)])
    mid = [np.interp(arc[-1] / 2, arc, path[:, k]) for k in (0, 1)]
    occ = np.asarray(grid_map.occupancy).copy()
    box_cells(occ, (mid[0] - 3, mid[1] - 3, mid[0] + 3, mid[1] + 3))
    new_map = pkg.GridMap.from_occupancy(occ, 1.0)

    def run(i):
        keys = jax.random.split(jax.random.key(1000 + i), args.batch)
        out = pkg.replan_batch(
            first.roadmap,
            new_map,
            starts,
            goals,
            keys,
            replan_config,
            previous_maps=grid_map,
            radius=0.5,
        )
        rm = out.plan.roadmap
        common = (rm.nodes, rm.node_valid, rm.nbr, rm.weight, rm.cost)
        fields = [f for f in out.plan._fields if f != "roadmap"]
        plan = [getattr(out.plan, f) for f in fields]
        return plan, common, out.blocked_edges

    return run


def same_bits(a, b) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def compile_rounds(runs: dict, rounds: int) -> dict:
    """{name: [seconds JAX reports compiling each first call]}, the
    packages' first calls alternating, caches cleared before each."""
    seconds = {name: [] for name in runs}
    for _ in range(rounds):
        for name, f in runs.items():
            jax.clear_caches()
            with _compile_seconds() as total:
                jax.block_until_ready(f(0))
            seconds[name].append(total[0])
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="commit to compare with")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--calls", type=int, default=21)
    parser.add_argument("--smoothing", default="none")
    parser.add_argument("--nodes", type=int, default=1000)
    parser.add_argument("--method", default="astar-prm")
    parser.add_argument(
        "--path-capacity",
        type=int,
        default=128,
        help="PlannerConfig.path_capacity of plans (2048 for N = 1e5)",
    )
    parser.add_argument("--replan", action="store_true")
    parser.add_argument(
        "--recheck",
        type=int,
        default=None,
        help="recheck_capacity of the working tree's replans (default: its "
        "default)",
    )
    parser.add_argument(
        "--chunk",
        type=int,
        default=None,
        help="batch_chunk of the working tree's PlannerConfig (0: None, one "
        "vmap; default: its default)",
    )
    parser.add_argument(
        "--fast-compile",
        action="store_true",
        help="the working tree's plans or replans compile with FAST_COMPILE",
    )
    parser.add_argument(
        "--compile",
        type=int,
        default=0,
        metavar="ROUNDS",
        help="time compilation (ROUNDS alternating first calls) instead",
    )
    args = parser.parse_args()
    make = replanner_for if args.replan else planner_for
    with tempfile.TemporaryDirectory() as tmp:
        base = import_base(args.base, Path(tmp))
        runs = {"working tree": make(jaxprm, args)}
        runs[f"base {args.base}"] = make(base, args)
        first = {name: jax.block_until_ready(f(0)) for name, f in runs.items()}
        identical = same_bits(*first.values())
        if args.compile:
            seconds = compile_rounds(runs, args.compile)
            what = "replan_batch" if args.replan else args.method
            print(
                f"compile of the first call ({what}), batch {args.batch}, "
                f"N = {args.nodes}, smoothing {args.smoothing!r}, "
                f"{args.compile} alternating rounds; same bits: {identical}"
            )
            for name, ts in seconds.items():
                print(
                    f"  {name:>24}: median {statistics.median(ts):6.2f} s, "
                    f"min {min(ts):6.2f}, all "
                    + " ".join(f"{t:.2f}" for t in ts)
                )
            return
        times = {name: [] for name in runs}
        for i in range(1, args.calls + 1):
            for name, f in runs.items():
                t0 = time.perf_counter()
                jax.block_until_ready(f(i))
                times[name].append(time.perf_counter() - t0)
    what = "replan_batch" if args.replan else "plan_batch"
    print(
        f"{what}, batch {args.batch}, N = {args.nodes}, "
        f"{'' if args.replan else args.method + ', '}smoothing "
        f"{args.smoothing!r}, {args.calls} alternating calls each; "
        f"same bits: {identical}"
    )
    for name, ts in times.items():
        per_plan = [1e3 * t / args.batch for t in ts]
        print(
            f"  {name:>24}: median {statistics.median(per_plan):6.2f} "
            f"ms/plan, min {min(per_plan):6.2f}"
        )


if __name__ == "__main__":
    main()
