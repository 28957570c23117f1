"""Interleaved A/B timing of plan_batch against an earlier commit.

On a shared machine two runs of a benchmark minutes apart differ by more
than most changes gain. This script imports the working tree's `jaxprm`
and a copy of the package at another commit (extracted with `git archive`
and imported as `jaxprm_base`; the package uses relative imports only) into
one process, compiles both, then alternates their calls, so both see the
same load. It checks that both give the same bits (plans of the same keys)
and prints the median and minimum ms per plan of each.

    python experiments/ab_compare.py BASE_COMMIT [--batch 64]
        [--calls 21] [--smoothing none] [--nodes 1000]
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

import jaxprm

ROOT = Path(__file__).resolve().parent.parent


def import_base(commit: str, into: Path):
    """The package at `commit`, imported as module `jaxprm_base`."""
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


def planner_for(pkg, args):
    """A function of a call number: plan_batch of fresh keys with `pkg`."""
    map_path = ROOT / "maps/warehouse.yaml"
    grid_map = pkg.load_map(map_path)
    start, goal = pkg.reference_problem(map_path)
    config = pkg.PlannerConfig(n_nodes=args.nodes, smoothing=args.smoothing)
    starts = np.tile(start, (args.batch, 1))
    goals = np.tile(goal, (args.batch, 1))

    def run(i):
        keys = jax.random.split(jax.random.key(i), args.batch)
        return pkg.plan_batch(grid_map, starts, goals, keys, config, radius=0.5)

    return run


def same_bits(a, b) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="commit to compare with")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--calls", type=int, default=21)
    parser.add_argument("--smoothing", default="none")
    parser.add_argument("--nodes", type=int, default=1000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = import_base(args.base, Path(tmp))
        runs = {"working tree": planner_for(jaxprm, args)}
        runs[f"base {args.base}"] = planner_for(base, args)
        first = {name: jax.block_until_ready(f(0)) for name, f in runs.items()}
        identical = same_bits(*first.values())
        times = {name: [] for name in runs}
        for i in range(1, args.calls + 1):
            for name, f in runs.items():
                t0 = time.perf_counter()
                jax.block_until_ready(f(i))
                times[name].append(time.perf_counter() - t0)
    print(
        f"plan_batch, batch {args.batch}, N = {args.nodes}, smoothing "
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
