"""How short a route the reference problem's sampled nodes allow at all.

For each seed of the reference problem (warehouse, N = 1000, k = 10,
radius 0.5 m), plans with the default planner and keeps its roadmap, then
searches two graphs over the same valid nodes, with every edge certified
exactly by `experiments/geodesic.py` (segment to obstacle boundary
distance above the radius; nothing from jaxprm's certificate):

- the k nearest neighbours of each node (k = 10, both directions), the
  plain PRM graph of these nodes;
- every pair of nodes at most `--max-edge` metres apart (default: no
  limit), the visibility graph of these nodes: no search over these
  nodes, whatever its edges, finds a shorter polyline through them.

It then bounds what a smoother that keeps to the route of the final path
can make of it: the optimum of `experiments/geodesic.py` (not restricted to the
nodes) on the map with every cell farther than TUBES metres from the
final path made an obstacle, i.e. the shortest path of the robot that
stays within that distance of the final path (to about a cell).

Lengths are over the optimum of `experiments/geodesic.py`. Writes
experiments/results/route_bound.md (about 7 min on a 2-core CPU, most of
it the exact test of the visibility graph's 350,000 pairs per seed).

    python experiments/route_bound.py [--seeds 12] [--max-edge 0]
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
from geodesic import _segments_clear, boundary_runs, geodesic_info
from reference import (
    densify,
    load_reference,
    plan_seeds,
    reference_keys,
    reference_optimum,
    seeds_parser,
)
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from jaxprm import PlannerConfig
from jaxprm.report import trimmed_stats

RADIUS = 0.5
# Widths (m) of the regions around the final path of the in-route bound.
TUBES = (3.0, 6.0, 15.0)


def to_cells(points, grid_map):
    """[P, 2] world metres -> (u, v) cell units of geodesic.py (v down)."""
    h = grid_map.shape[0]
    org = np.asarray(grid_map.origin, np.float64)[:2]
    res = float(grid_map.resolution)
    return np.stack(
        [(points[:, 0] - org[0]) / res, h - (points[:, 1] - org[1]) / res],
        axis=1,
    )


def shortest(points, pairs, grid_map, runs):
    """Length of the shortest path from points[0] to points[1] over the
    given candidate pairs [E, 2] that pass the exact test; inf if none."""
    a, b = points[pairs[:, 0]], points[pairs[:, 1]]
    cells = to_cells(points, grid_map)
    ok = _segments_clear(
        cells[pairs[:, 0]],
        cells[pairs[:, 1]],
        runs,
        RADIUS / float(grid_map.resolution),
    )
    length = np.linalg.norm(a - b, axis=1)
    n = len(points)
    graph = csr_matrix((length[ok], (pairs[ok, 0], pairs[ok, 1])), shape=(n, n))
    return float(dijkstra(graph, directed=False, indices=0)[1])


def within_route(grid_map, path, start, goal, width) -> float:
    """Length (m) of the robot's shortest path that keeps within about
    `width` metres of `path` ([P, 2] world metres): the optimum of
    experiments/geodesic.py with every cell whose centre lies farther
    than `width` from the cells `path` crosses made an obstacle."""
    occupancy = np.asarray(grid_map.occupancy)
    h, w = occupancy.shape
    res = float(grid_map.resolution)
    org = np.asarray(grid_map.origin, np.float64)[:2]
    points = densify(path, 0.2 * res)
    col = np.clip(((points[:, 0] - org[0]) / res).astype(int), 0, w - 1)
    row = np.clip((h - (points[:, 1] - org[1]) / res).astype(int), 0, h - 1)
    crossed = np.zeros((h, w), bool)
    crossed[row, col] = True
    far = distance_transform_edt(~crossed) * res > width
    info = geodesic_info(occupancy | far, res, tuple(org), start, goal, RADIUS)
    return info["length"]


def knn_pairs(points, k):
    _, nbr = cKDTree(points).query(points, k + 1)
    rows = np.repeat(np.arange(len(points)), k)
    return np.stack([rows, nbr[:, 1:].reshape(-1)], axis=1)


def all_pairs(points, max_edge):
    i, j = np.triu_indices(len(points), 1)
    if max_edge > 0:
        keep = np.linalg.norm(points[i] - points[j], axis=1) <= max_edge
        i, j = i[keep], j[keep]
    return np.stack([i, j], axis=1)


def main():
    parser = seeds_parser(__doc__)
    parser.add_argument("--max-edge", type=float, default=0.0)
    args = parser.parse_args()
    grid_map, start, goal = load_reference()
    occupancy = np.asarray(grid_map.occupancy)
    optimum = reference_optimum(grid_map, start, goal, RADIUS)
    runs = boundary_runs(occupancy)
    config = PlannerConfig(n_nodes=1000, k_max=10, keep_roadmap=True)
    b = args.seeds
    keys = reference_keys(b)  # the roadmaps of experiments/reference.py
    plans = plan_seeds(grid_map, start, goal, keys, config, radius=RADIUS)
    rows = []
    t0 = time.perf_counter()
    for i in range(b):
        # Nodes 0 and 1 are the start and the goal (jaxprm.sampling).
        nodes = np.asarray(plans.roadmap.nodes[i], np.float64)
        valid = np.asarray(plans.roadmap.node_valid[i])
        assert valid[0] and valid[1]
        points = nodes[valid]
        rows.append(
            dict(
                seed=i,
                nodes=len(points),
                final=float(plans.length[i]) / optimum,
                raw=float(plans.raw_length[i]) / optimum,
                knn=shortest(points, knn_pairs(points, 10), grid_map, runs)
                / optimum,
                visibility=shortest(
                    points, all_pairs(points, args.max_edge), grid_map, runs
                )
                / optimum,
            )
        )
        for width in TUBES:
            rows[-1][f"tube {width:g}"] = (
                within_route(grid_map, plans.waypoints(i), start, goal, width)
                / optimum
            )
    seconds = time.perf_counter() - t0
    tubes = [f"tube {width:g}" for width in TUBES]
    cols = ("raw", "knn", "visibility", "final", *tubes)
    names = {
        "raw": "jaxprm roadmap path",
        "knn": "k = 10 nearest-neighbour graph, exact edges",
        "visibility": "visibility graph of the nodes, exact edges",
        "final": "jaxprm final (smoothed) path",
    } | {
        t: f"optimum within {w:g} m of the final path (any path, not "
        "only through nodes)"
        for t, w in zip(tubes, TUBES, strict=True)
    }
    limit = (
        f"up to {args.max_edge:g} m" if args.max_edge > 0 else "of any length"
    )
    lines = [
        "# How short a route the reference problem's nodes allow",
        "",
        f"Warehouse, N = 1000, k = 10, radius {RADIUS} m, {b} seeds "
        "(the keys of experiments/reference.py); lengths over the "
        f"{optimum:.2f} m optimum of experiments/geodesic.py; visibility "
        f"edges {limit}. "
        f"Command: `python experiments/route_bound.py --seeds {b}"
        + (f" --max-edge {args.max_edge:g}`" if args.max_edge > 0 else "`")
        + f"; {platform.machine()}, {seconds:.0f} s for the graphs.",
        "",
        'The rows "optimum within D m of the final path": the optimum '
        "of experiments/geodesic.py on the map with every cell farther "
        "than D from the final path made an obstacle, so the best that a "
        "smoother which keeps to the final path's route can reach. Where "
        "the 3 and 6 m rows agree, the route, not the width, bounds them; "
        "at 15 m the path may move to a neighbouring aisle.",
        "",
        "| route | length / optimum, trimmed mean ± std | min | max |",
        "|---|---|---|---|",
    ]
    for c in cols:
        v = np.array([r[c] for r in rows])
        mean, std = trimmed_stats(v)
        lines.append(
            f"| {names[c]} | {mean:.3f} ± {std:.3f} | {v.min():.3f} | "
            f"{v.max():.3f} |"
        )
    lines += [
        "",
        "| seed | valid nodes | roadmap path | k-NN graph | visibility "
        "graph | final | "
        + " | ".join(f"within {w:g} m" for w in TUBES)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(TUBES),
    ]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {r['nodes']} | "
            + " | ".join(f"{r[c]:.3f}" for c in cols)
            + " |"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "route_bound.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
