"""Reproduces the paper's section IV experiment on the warehouse map.

Wang et al. (arXiv 2509.05701), IV.A1: an 897 x 550 warehouse grid, start
(50, 50), goal (847, 500) pixels; N in {500, 1000, 3000} sampled nodes, k in
{5, 10, 20} neighbours; each experiment repeated 12 times and averaged after
removing the maximum and the minimum. Methods: A*-PRM with the Manhattan
heuristic (the paper's abstract), classical PRM, and lazy PRM when the
planner offers it. Metrics (IV.B1): path length (m), running time (s),
smoothness (deg/m), explored nodes, plus success.

The sweep is resumable (rerun the same command after an interruption) and
writes ``results.csv``, ``table.md`` and the figures (the Fig. 3 grid of
final paths for each N and k, trends against N and k) to
``experiments/results/paper/``. Compiles go to JAX's persistent cache in
``.jax_cache/`` so a rerun does not pay them again.

Two departures from the paper's set-up (see the table's notes and the
``options`` column of results.csv): running
time is the batched wall time per plan (12 seeds per call) with compile
reported apart, and by default the planner's improved neighbour rules
(``k_rule="half"``, ``select="free"``) are used; ``--as-written`` runs the
rules as the paper words them.

Usage (from the repository root)::

    python experiments/paper.py                  # the full experiment
    python experiments/paper.py --nodes 100 --seeds 2 --k 5 \\
        --out experiments/results/smoke/paper   # a quick check
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from jaxprm import planner, report
from jaxprm.sweep import SweepSpec, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _rel(path: Path) -> str:
    """A path relative to the working directory (portable row identity)."""
    return os.path.relpath(path)


def specs(args) -> list[SweepSpec]:
    """The sweeps: A*-PRM with Manhattan h, then the baselines."""
    common = dict(
        maps=[args.map],
        nodes=args.nodes,
        k=args.k,
        seeds=args.seeds,
        radius=[args.radius],
        chunk_size=args.chunk_size,
        out=args.out,
        compile_cache=args.compile_cache,
        options=(
            {"k_rule": "paper", "select": "paper"} if args.as_written else {}
        ),
    )
    baselines = ["prm"] + (
        ["lazy-prm"] if "lazy-prm" in planner.METHODS else []
    )
    return [
        SweepSpec(methods=["astar-prm"], heuristics=["manhattan"], **common),
        # PRM does not use a heuristic; the column records the default.
        SweepSpec(methods=baselines, heuristics=["euclidean"], **common),
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--map", default=_rel(ROOT / "maps" / "warehouse.yaml"))
    p.add_argument("--nodes", type=int, nargs="+", default=[500, 1000, 3000])
    p.add_argument("--k", type=int, nargs="+", default=[5, 10, 20])
    p.add_argument("--seeds", type=int, default=12)
    p.add_argument("--radius", type=float, default=0.5, help="metres")
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument(
        "--out", default=_rel(ROOT / "experiments" / "results" / "paper")
    )
    p.add_argument("--compile-cache", default=_rel(ROOT / ".jax_cache"))
    p.add_argument(
        "--as-written",
        action="store_true",
        help="k_rule='paper', select='paper' (the paper's wording)",
    )
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        for spec in specs(args):
            csv_path = run_sweep(spec, progress=not args.no_progress)
        written = report.write_report(csv_path, args.out)
    except (ValueError, FileNotFoundError) as e:
        print(f"paper.py: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print((Path(args.out) / "table.md").read_text())
    for path in written:
        print(path)
    print(f"total {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
