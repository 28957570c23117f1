"""The paper's reference problem at N=1000, k=10, 12 seeds, for each method.

Runs A*-PRM (default variant, the paper's rules as written, and the
Manhattan heuristic), classical PRM and lazy PRM on maps/warehouse.yaml,
and writes
experiments/results/reference.md and reference.csv: success rate, trimmed
mean (max and min removed, the paper's protocol) and std of the raw roadmap
length and the shortcut length, smoothness and explored nodes. A second
table runs the default planner at N = 1000, 3000 and 10000 and gives each
final path's Hausdorff distance to the optimal path (experiments/geodesic.py):
how far the roadmap's route lies from the optimum's.

    python experiments/reference.py [--seeds 12] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np
import optax
from geodesic import cached_geodesic, geodesic_length
from scipy.spatial.distance import directed_hausdorff
from script_support import positive_int  # experiments/ is on the path

from jaxprm import (
    PlannerConfig,
    SmoothingWeights,
    load_map,
    plan_batch,
    reference_problem,
)
from jaxprm.report import trimmed_stats

ROOT = Path(__file__).resolve().parent.parent
# Tangent visibility graph optimum at radius 0.5 m (experiments/geodesic.py).
GEODESIC = 954.24
# Roadmap sizes of the second table, with their path capacities.
SIZES = [(1000, 128), (3000, 128), (10000, 512)]
VARIANTS = [
    ("astar-prm (default: euclidean, k_rule=half, select=free)", {}),
    ("astar-prm, manhattan heuristic", {"heuristic": "manhattan"}),
    (
        "astar-prm, paper rules as written (k_rule=paper, select=paper)",
        {"k_rule": "paper", "select": "paper"},
    ),
    ("astar-prm, k_rule=paper, select=free", {"k_rule": "paper"}),
    (
        "astar-prm, paper rules + manhattan",
        {"k_rule": "paper", "select": "paper", "heuristic": "manhattan"},
    ),
    ("prm", {"method": "prm"}),
    ("lazy-prm", {"method": "lazy-prm"}),
    ("astar-prm, no smoothing (shortcut only)", {"smoothing": "none"}),
    (
        "astar-prm, certified B-spline smoothing (16 rounds)",
        {"smoothing": "bspline"},
    ),
    ("astar-prm, 1000 smoothing steps", {"smoothing_steps": 1000}),
    ("astar-prm, adam steps of 0.3 m", {"optimizer": optax.adam(0.3)}),
    (
        "astar-prm, low safety weight (w = 1, 2, 1)",
        {"smoothing_weights": SmoothingWeights(1.0, 2.0, 1.0)},
    ),
]


def fmt(values):
    mean, std = trimmed_stats(np.asarray(values, float))
    return f"{mean:.1f} ± {std:.1f}"


def densify(points, step=0.5):
    """[n, 2] polyline -> points at most `step` metres apart on it."""
    points = np.asarray(points, float)
    parts = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        parts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(parts)


def hausdorff(path, optimal):
    """Symmetric Hausdorff distance (m) between two polylines."""
    a, b = densify(path), densify(optimal)
    return max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])


def optimal_path(grid_map, start, goal):
    """The optimum's polyline (cached by experiments/geodesic.py)."""
    info = cached_geodesic(
        np.asarray(grid_map.occupancy),
        float(grid_map.resolution),
        tuple(float(x) for x in np.asarray(grid_map.origin)),
        start,
        goal,
        0.5,
        ROOT / "experiments/results/geodesic_warehouse.json",
        extra_key="warehouse",
    )
    return np.asarray(info["path"]), info["length"]


def size_rows(grid_map, start, goal, keys):
    """The default planner at each of SIZES: length against the optimum."""
    optimal, length = optimal_path(grid_map, start, goal)
    b = keys.shape[0]
    rows = []
    for n_nodes, capacity in SIZES:
        config = PlannerConfig(n_nodes=n_nodes, path_capacity=capacity)
        res = plan_seeds(grid_map, start, goal, keys, config)
        ok = np.asarray(res.success)
        found = np.flatnonzero(ok)
        gaps = [hausdorff(res.waypoints(i), optimal) for i in found]
        final = np.asarray(res.length)[ok]
        rows.append(
            {
                "n_nodes": n_nodes,
                "success": f"{ok.sum()}/{b}",
                "shortcut_length": fmt(np.asarray(res.shortcut_length)[ok]),
                "final_length": fmt(final),
                "final_over_optimum": f"{np.mean(final) / length:.3f}",
                "best_over_optimum": f"{np.min(final) / length:.3f}",
                "hausdorff_median": f"{np.median(gaps):.1f}",
                "hausdorff_min": f"{np.min(gaps):.1f}",
            }
        )
        print(rows[-1], flush=True)
    return rows


def markdown_table(rows, header):
    """Rows of dicts -> a markdown table under the given header line."""
    rule = "|" + "---|" * len(rows[0]) + "\n"
    body = "".join(
        "| " + " | ".join(str(v) for v in r.values()) + " |\n" for r in rows
    )
    return header + "\n" + rule + body


def reference_keys(seeds: int) -> jax.Array:
    """[seeds] PRNG keys of the reference runs (key 0 folded with 0, 1, ...):
    every experiment on the reference problem plans the same roadmaps."""
    return jax.vmap(lambda s: jax.random.fold_in(jax.random.key(0), s))(
        np.arange(seeds)
    )


def seeds_parser(description: str) -> argparse.ArgumentParser:
    """Command-line options of a reference-problem experiment: --seeds
    (12) and --out (experiments/results)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seeds", type=positive_int, default=12)
    parser.add_argument("--out", default=str(ROOT / "experiments/results"))
    return parser


def load_reference():
    """(grid map, start, goal) of the reference problem: the shipped
    warehouse with its start and goal."""
    map_path = ROOT / "maps/warehouse.yaml"
    return (load_map(map_path), *reference_problem(map_path))


def reference_optimum(grid_map, start, goal, radius=0.5) -> float:
    """Length of the optimal path at `radius` (experiments/geodesic.py,
    computed afresh), metres."""
    return geodesic_length(
        np.asarray(grid_map.occupancy),
        grid_map.resolution,
        grid_map.origin,
        start,
        goal,
        radius,
    )


def plan_seeds(grid_map, start, goal, keys, config, **params):
    """`plan_batch` of one start and goal for each key (radius 0.5 m unless
    `params` say otherwise)."""
    b = keys.shape[0]
    params = {"radius": 0.5} | params
    return plan_batch(grid_map, [start] * b, [goal] * b, keys, config, **params)


def main():
    args = seeds_parser(__doc__).parse_args()
    grid_map, start, goal = load_reference()
    b = args.seeds
    keys = reference_keys(b)
    rows = []
    for name, options in VARIANTS:
        options = dict(options)
        weights = options.pop("smoothing_weights", None)
        config = PlannerConfig(n_nodes=1000, k_max=10, **options)

        def run_all(config=config, weights=weights):
            return plan_seeds(
                grid_map, start, goal, keys, config, smoothing_weights=weights
            )

        t0 = time.perf_counter()
        res = jax.block_until_ready(run_all())
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = run_all()
        jax.block_until_ready(res)
        run = time.perf_counter() - t0
        ok = np.asarray(res.success)
        both_ok = np.asarray(res.clearance_ok) & np.asarray(res.curvature_ok)
        row = {
            "variant": name,
            "success": f"{ok.sum()}/{b}",
            "raw_length": fmt(np.asarray(res.raw_length)[ok]),
            "shortcut_length": fmt(np.asarray(res.shortcut_length)[ok]),
            "final_length": fmt(np.asarray(res.length)[ok]),
            "final_over_geodesic": (
                f"{np.mean(np.asarray(res.length)[ok]) / GEODESIC:.3f}"
            ),
            "smoothed": f"{np.asarray(res.smoothed).sum()}/{b}",
            "constraints_met": f"{np.sum(both_ok)}/{b}",
            "smoothness_deg_per_m": fmt(np.asarray(res.smoothness)[ok]),
            "explored_nodes": fmt(np.asarray(res.explored_nodes)),
            "sweeps": fmt(np.asarray(res.sweeps)),
            "ms_per_plan_batch": f"{run / b * 1e3:.1f}",
            "first_call_s": f"{first:.1f}",
        }
        rows.append(row)
        print(row, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "reference.csv.tmp", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    os.replace(out / "reference.csv.tmp", out / "reference.csv")
    table = markdown_table(
        rows,
        "| variant | success | raw length (m) | shortcut length (m) | "
        "final length (m) | final / geodesic | smoothed | clearance >= 0.5 "
        "and curvature < 0.3 | smoothness (deg/m) | explored nodes | sweeps "
        "| ms/plan | first call (s) |",
    )
    sizes = markdown_table(
        size_rows(grid_map, start, goal, keys),
        "| N | success | shortcut length (m) | final length (m) | "
        "final / optimum | best / optimum | Hausdorff to the optimal path, "
        "median (m) | Hausdorff, least (m) |",
    )
    machine = (
        f"{os.cpu_count()} CPU cores ({platform.machine()}), "
        f"jax {jax.__version__}, {jax.devices()[0].platform}"
    )
    text = (
        "# Reference problem: warehouse, N=1000, k=10, radius 0.5 m, "
        f"{b} seeds\n\nCommand: `python experiments/reference.py`. Machine: "
        f"{machine}. Lengths, smoothness, explored nodes and sweeps are the "
        "mean with the maximum and minimum removed ± std (successful plans "
        "for lengths and smoothness). Times are one batched call of all "
        "seeds, after compilation.\n\n" + table + "\n## Final length "
        "against the roadmap size\n\nThe default planner (gradient "
        "smoothing) at three roadmap sizes, the same keys. The Hausdorff "
        "distance between a final path and the optimal path (both sampled "
        "every 0.5 m) says how far its route lies from the optimum's: tens "
        "of metres means other aisles, which smoothing cannot change.\n\n"
        + sizes
    )
    (out / "reference.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
