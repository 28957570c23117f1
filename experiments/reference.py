"""The paper's reference problem at N=1000, k=10, 12 seeds, for each method.

Runs A*-PRM (default variant, the paper's rules as written, and the
Manhattan heuristic), classical PRM and lazy PRM on maps/warehouse.yaml,
and writes
experiments/results/reference.md and reference.csv: success rate, trimmed
mean (max and min removed, the paper's protocol) and std of the raw roadmap
length and the shortcut length, smoothness and explored nodes.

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

from jaxprm import PlannerConfig, load_map, plan_batch, reference_problem
from jaxprm.report import trimmed_stats

ROOT = Path(__file__).resolve().parent.parent
# Tangent visibility graph optimum at radius 0.5 m (experiments/geodesic.py).
GEODESIC = 954.24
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
]


def fmt(values):
    mean, std = trimmed_stats(np.asarray(values, float))
    return f"{mean:.1f} ± {std:.1f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--out", default=str(ROOT / "experiments/results"))
    args = parser.parse_args()
    map_path = ROOT / "maps/warehouse.yaml"
    grid_map = load_map(map_path)
    start, goal = reference_problem(map_path)
    b = args.seeds
    keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(0), s))(
        np.arange(b)
    )
    rows = []
    for name, options in VARIANTS:
        config = PlannerConfig(n_nodes=1000, k_max=10, **options)
        t0 = time.perf_counter()
        res = plan_batch(
            grid_map, [start] * b, [goal] * b, keys, config, radius=0.5
        )
        jax.block_until_ready(res)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = plan_batch(
            grid_map, [start] * b, [goal] * b, keys, config, radius=0.5
        )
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
    header = (
        "| variant | success | raw length (m) | shortcut length (m) | "
        "final length (m) | final / geodesic | smoothed | clearance >= 0.5 "
        "and curvature < 0.3 | smoothness (deg/m) | explored nodes | sweeps "
        "| ms/plan | first call (s) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        "| " + " | ".join(str(v) for v in r.values()) + " |\n" for r in rows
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
        "seeds, after compilation.\n\n" + header + body
    )
    (out / "reference.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
