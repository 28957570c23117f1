"""An independent reference optimum: the shortest path for a disk robot.

`geodesic_length` computes the length of the shortest collision-free path
from start to goal for a disk of radius r among the obstacles of DESIGN.md
(the closed occupied squares plus the outside of the map), with nothing
from jaxprm but nothing sampled either. Method: a tangent visibility graph.

The union of the occupied squares is a rectilinear polygon set, and its
dilation by the robot disk has straight faces (the polygon's edges offset by
r) joined by quarter circles of radius r around its convex corners. A
shortest path consists of straight segments tangent to those arcs, bending
only around convex corners. Each quarter arc is replaced by the polygon
circumscribing it with n = `arc_nodes` vertices (default 4; n = 2 puts them
at 22.5 and 67.5 degrees, radius r' / cos 22.5 deg, with r' = r plus a
1e-4-cell slack). Those vertices, start and goal are the graph's nodes; an
edge joins two nodes when the segment is locally tangent at both ends (a
necessary condition of shortest paths, which prunes most pairs), no sample
of it (every 2 cells) lies in an occupied cell (a cheap proof of collision)
and its exact distance to the obstacle boundary (the axis-aligned boundary
runs of the grid, the map frame included) exceeds r.
`scipy.sparse.csgraph.dijkstra` then gives the length.

Error bound. Every edge is certified exactly, so the result is the length
of a feasible path: an upper bound on the optimum L*. Wrapping the polygon
instead of the arc costs at most r' (2 n tan(pi / (4 n)) - pi / 2) per
convex corner the path bends around (0.0864 r' for n = 2, 0.0205 r' for
n = 4), so

    L* <= length <= L*(r') + bends * r' (2 n tan(pi / (4 n)) - pi / 2),

reported as `error_bound` (with `bends`, the corners the path wraps),
provided no passage on the optimal path is narrower than about 2.2 r (the
circumscribed polygon bulges up to 8% of r' beyond the arc). Checked against
the analytic optimum around a square (within the bound) and, on the
warehouse map at r = 0.5 m, n = 2 and n = 4 agree to 0.14 m (bounds 0.69 m
and 0.17 m) at about 954 m.

Cost: O(V^2) candidate pairs for V = n x (convex corners), of which the
tangency test keeps a few percent. Fine for rectilinear maps (the warehouse:
1328 corners, 5-10 s on a 2-core machine); maps full of rasterised discs
have far more corners and take much longer.

Usage::

    length = geodesic_length(occ, resolution, origin, start, goal, 0.5)
    info = geodesic_info(occ, resolution, origin, start, goal, 0.5)
    info = cached_geodesic(occ, resolution, origin, start, goal, 0.5,
                           "experiments/results/geodesic_warehouse.json")
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from script_support import existing_file  # experiments/ is on the path

# Slack (cells) added to the radius when placing polygon vertices, so that
# vertices and tangent segments are certified with room to spare.
SLACK_CELLS = 1e-4
# Pairs per visibility block (bounds the [pairs, runs] work arrays).
_PAIR_BLOCK = 512
ALGORITHM = "tangent-visibility-v1"


def boundary_runs(occupancy: np.ndarray) -> np.ndarray:
    """Maximal axis-aligned boundary segments of the obstacle set.

    Obstacles are the occupied squares plus the outside of the map, so the
    map's frame is a boundary wherever the cell inside it is free.

    Args:
      occupancy: [H, W] bool, row 0 the top row.

    Returns:
      [M, 4] float64 (u0, v0, u1, v1) in cell units: u the column axis from
      the map's left edge, v the row axis from its top edge (grid lines at
      integers), u0 <= u1 and v0 <= v1.
    """
    pad = np.pad(np.asarray(occupancy, bool), 1, constant_values=True)
    out = []
    # Horizontal runs: the grid line between padded rows i - 1 and i lies at
    # v = i - 1; padded column j spans u in [j - 1, j].
    horiz = pad[:-1, :] != pad[1:, :]
    for i, row in enumerate(horiz):
        if not row.any():
            continue
        d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
        v = float(i)
        for s, e in zip(starts, ends, strict=True):
            out.append((s - 1.0, v, e - 1.0, v))
    vert = pad[:, :-1] != pad[:, 1:]
    for j, col in enumerate(vert.T):
        if not col.any():
            continue
        d = np.diff(np.concatenate([[0], col.astype(np.int8), [0]]))
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
        u = float(j)
        for s, e in zip(starts, ends, strict=True):
            out.append((u, s - 1.0, u, e - 1.0))
    return np.asarray(out, np.float64).reshape(-1, 4)


def convex_corners(occupancy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex corners of the obstacle set and the quadrant of their arc.

    A grid vertex is a convex corner of an occupied square when the two
    cells beside that square around the vertex are free; the robot's arc
    around it lies in the opposite quadrant.

    Returns:
      (points [C, 2] (u, v) cell units, quadrant [C, 2] signs (su, sv) of
      the arc's quadrant, u right and v down).
    """
    pad = np.pad(np.asarray(occupancy, bool), 1, constant_values=True)
    nw, ne = pad[:-1, :-1], pad[:-1, 1:]
    sw, se = pad[1:, :-1], pad[1:, 1:]
    pts, quads = [], []
    # (occupied cell, its two side neighbours, arc quadrant)
    for cell, side_a, side_b, quad in (
        (nw, ne, sw, (1, 1)),
        (ne, nw, se, (-1, 1)),
        (sw, nw, se, (1, -1)),
        (se, ne, sw, (-1, -1)),
    ):
        i, j = np.nonzero(cell & ~side_a & ~side_b)
        # The vertex between padded rows i, i + 1 and columns j, j + 1 lies
        # on the map's grid lines v = i and u = j.
        pts.append(np.stack([j, i], axis=1).astype(np.float64))
        quads.append(np.broadcast_to(np.array(quad, np.float64), (len(i), 2)))
    return np.concatenate(pts), np.concatenate(quads)


def _point_run_dist2(px, py, runs):
    """[n, M] squared distances from points to axis-aligned runs."""
    u0, v0, u1, v1 = (runs[:, k][None, :] for k in range(4))
    dx = np.maximum(np.maximum(u0 - px[:, None], px[:, None] - u1), 0.0)
    dy = np.maximum(np.maximum(v0 - py[:, None], py[:, None] - v1), 0.0)
    return dx * dx + dy * dy


def _segments_clear(a, b, runs, clearance):
    """Whether segments a[i]-b[i] keep a distance > clearance from runs.

    Exact (up to float rounding): a segment is clear of a run when they do
    not intersect and all four endpoint-to-other-segment distances exceed
    the clearance. Only runs whose box comes within `clearance` of the
    segment's box are tested.

    Args:
      a: [P, 2], b: [P, 2] cell units.
      runs: [M, 4] from `boundary_runs`.
      clearance: cells.

    Returns:
      [P] bool.
    """
    ok = np.ones(len(a), bool)
    c2 = clearance * clearance
    for lo in range(0, len(a), _PAIR_BLOCK):
        sl = slice(lo, lo + _PAIR_BLOCK)
        pa, pb = a[sl], b[sl]
        bx0 = np.minimum(pa[:, 0], pb[:, 0])[:, None] - clearance
        bx1 = np.maximum(pa[:, 0], pb[:, 0])[:, None] + clearance
        by0 = np.minimum(pa[:, 1], pb[:, 1])[:, None] - clearance
        by1 = np.maximum(pa[:, 1], pb[:, 1])[:, None] + clearance
        near = (
            (runs[None, :, 0] <= bx1)
            & (runs[None, :, 2] >= bx0)
            & (runs[None, :, 1] <= by1)
            & (runs[None, :, 3] >= by0)
        )
        i, m = np.nonzero(near)
        if len(i) == 0:
            continue
        p, q = pa[i], pb[i]
        e0, e1 = runs[m, :2], runs[m, 2:]
        d = q - p

        def orient(o, s, t):
            return (s[:, 0] - o[:, 0]) * (t[:, 1] - o[:, 1]) - (
                s[:, 1] - o[:, 1]
            ) * (t[:, 0] - o[:, 0])

        o1, o2 = orient(p, q, e0), orient(p, q, e1)
        o3, o4 = orient(e0, e1, p), orient(e0, e1, q)
        crossing = (o1 * o2 <= 0) & (o3 * o4 <= 0)
        # Endpoints of the segment to the run (axis-aligned box distance).
        lo_e, hi_e = np.minimum(e0, e1), np.maximum(e0, e1)

        def box_d2(x, lo_e=lo_e, hi_e=hi_e):
            g = np.maximum(np.maximum(lo_e - x, x - hi_e), 0.0)
            return np.sum(g * g, axis=1)

        # Endpoints of the run to the segment.
        dd = np.maximum(np.sum(d * d, axis=1), 1e-300)

        def seg_d2(x, p=p, d=d, dd=dd):
            t = np.clip(np.sum((x - p) * d, axis=1) / dd, 0.0, 1.0)
            g = p + t[:, None] * d - x
            return np.sum(g * g, axis=1)

        dist2 = np.minimum(
            np.minimum(box_d2(p), box_d2(q)), np.minimum(seg_d2(e0), seg_d2(e1))
        )
        bad = crossing | (dist2 <= c2)
        hit = np.zeros(len(pa), bool)
        hit[i[bad]] = True
        ok[sl] &= ~hit
    return ok


def _samples_hit(a, b, occ, step):
    """Whether a sample (spacing <= step cells) of a[i]-b[i] is occupied.

    A True is a proof of collision; a False proves nothing.
    """
    h, w = occ.shape
    flat_occ = occ.ravel()
    length = np.linalg.norm(b - a, axis=1)
    n_int = np.maximum(np.ceil(length / step), 1).astype(np.int64)
    hit = np.zeros(len(a), bool)
    order = np.argsort(n_int, kind="stable")
    lo = 0
    while lo < len(order):
        hi = min(len(order), lo + 2048)
        m = int(n_int[order[hi - 1]]) + 1
        if (hi - lo) * m > (1 << 20):
            hi = lo + max(1, (1 << 20) // m)
            m = int(n_int[order[hi - 1]]) + 1
        idx = order[lo:hi]
        t = np.minimum(np.arange(m)[None, :] / n_int[idx, None], 1.0)
        u = a[idx, 0, None] + t * (b[idx, 0] - a[idx, 0])[:, None]
        v = a[idx, 1, None] + t * (b[idx, 1] - a[idx, 1])[:, None]
        ci = np.clip(np.floor(u).astype(np.int64), 0, w - 1)
        ri = np.clip(np.floor(v).astype(np.int64), 0, h - 1)
        hit[idx] = flat_occ[ri * w + ci].any(axis=1)
        lo = hi
    return hit


def _arc_nodes(corners, quads, radius_cells, arc_nodes):
    """Vertices of the polygons circumscribing each corner's quarter arc.

    Returns:
      (xy [V, 2], prev_dir [V, 2], next_dir [V, 2], corner [V]): positions
      and the directions to each vertex's two polygon neighbours (for the
      tangency test).
    """
    n = arc_nodes
    half = math.pi / (4 * n)
    rho = (radius_cells + SLACK_CELLS) / math.cos(half)
    phis = (np.arange(n) + 0.5) * (math.pi / 2) / n
    local = rho * np.stack([np.cos(phis), np.sin(phis)], axis=1)  # [n, 2]
    prev = np.empty_like(local)
    nxt = np.empty_like(local)
    prev[0] = (0.0, -1.0)  # along the face x = r', away from the arc
    prev[1:] = local[:-1] - local[1:]
    nxt[-1] = (-1.0, 0.0)  # along the face y = r', away from the arc
    nxt[:-1] = local[1:] - local[:-1]
    c = len(corners)
    q = quads[:, None, :]
    xy = corners[:, None, :] + q * local[None]
    return (
        xy.reshape(-1, 2),
        (q * prev[None]).reshape(-1, 2),
        (q * nxt[None]).reshape(-1, 2),
        np.repeat(np.arange(c), n),
    )


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _tangent(d, prev, nxt):
    """Whether the line along d leaves both polygon neighbours on one side."""
    scale = np.sum(d * d, axis=-1)
    return _cross(d, prev) * _cross(d, nxt) >= -1e-12 * scale


def geodesic_info(
    occupancy,
    resolution,
    origin,
    start,
    goal,
    radius,
    *,
    arc_nodes: int = 4,
) -> dict:
    """Shortest path of a disk robot: length, path and error bound.

    Args:
      occupancy: [H, W] bool, True for obstacles, row 0 the top row.
      resolution: metres per cell.
      origin: world (x, y) of the map's lower-left corner, metres.
      start: (x, y) world metres.
      goal: (x, y) world metres.
      radius: robot radius, metres (> 0).
      arc_nodes: polygon vertices per quarter arc (more: tighter, slower).

    Returns:
      dict with length (metres; inf if start and goal are not connected),
      path ([n, 2] world metres), bends (corners the path wraps), error_bound
      (metres: length - L* is at most this), nodes, candidate_pairs,
      edges, seconds, and method (a description).

    Raises:
      ValueError: if start or goal is within `radius` of an obstacle.
    """
    t0 = time.perf_counter()
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    res = float(resolution)
    org = np.asarray(origin, np.float64)[:2]
    r = float(radius) / res

    def to_uv(xy):
        xy = np.asarray(xy, np.float64)
        return np.array(
            [(xy[0] - org[0]) / res, h - (xy[1] - org[1]) / res], np.float64
        )

    def to_world(uv):
        return np.stack(
            [org[0] + uv[:, 0] * res, org[1] + (h - uv[:, 1]) * res], axis=1
        )

    runs = boundary_runs(occ)
    corners, quads = convex_corners(occ)
    xy, prev, nxt, owner = _arc_nodes(corners, quads, r, arc_nodes)

    def free_points(pts):
        if len(pts) == 0:
            return np.zeros(0, bool)
        inside = (
            (pts[:, 0] > 0)
            & (pts[:, 0] < w)
            & (pts[:, 1] > 0)
            & (pts[:, 1] < h)
        )
        ci = np.clip(np.floor(pts[:, 0]).astype(int), 0, w - 1)
        ri = np.clip(np.floor(pts[:, 1]).astype(int), 0, h - 1)
        ok = inside & ~occ[ri, ci]
        d2 = np.full(len(pts), np.inf)
        for lo in range(0, len(pts), 2048):
            sl = slice(lo, lo + 2048)
            d2[sl] = _point_run_dist2(pts[sl, 0], pts[sl, 1], runs).min(1)
        return ok & (d2 > r * r)

    s_uv, g_uv = to_uv(start), to_uv(goal)
    ends = np.stack([s_uv, g_uv])
    ends_ok = free_points(ends)
    if not ends_ok[0]:
        raise ValueError(f"start {tuple(start)} is within {radius} m of O")
    if not ends_ok[1]:
        raise ValueError(f"goal {tuple(goal)} is within {radius} m of O")
    keep = free_points(xy)
    xy, prev, nxt, owner = xy[keep], prev[keep], nxt[keep], owner[keep]
    v = len(xy)
    # Node 0 = start, 1 = goal, 2.. = polygon vertices.
    pts = np.concatenate([ends, xy])
    n_all = len(pts)
    cand_i, cand_j = [], []
    # Start and goal to everything (no tangency at free endpoints).
    for e in (0, 1):
        j = np.arange(e + 1, n_all)
        ok = np.ones(len(j), bool)
        vert = j >= 2
        d = pts[e][None] - pts[j[vert]]
        ok[vert] = _tangent(d, prev[j[vert] - 2], nxt[j[vert] - 2])
        cand_i.append(np.full(ok.sum(), e))
        cand_j.append(j[ok])
    # Vertex pairs, tangent at both ends.
    for lo in range(0, v, 256):
        i = np.arange(lo, min(lo + 256, v))
        jj = np.arange(v)
        d = xy[None, :, :] - xy[i, None, :]  # from i to j
        ok = jj[None, :] > i[:, None]
        ok &= _tangent(d, prev[i, None], nxt[i, None])
        ok &= _tangent(-d, prev[None, :], nxt[None, :])
        a, b = np.nonzero(ok)
        cand_i.append(i[a] + 2)
        cand_j.append(jj[b] + 2)
    ci = np.concatenate(cand_i)
    cj = np.concatenate(cand_j)
    n_candidates = len(ci)
    # A sample inside an occupied cell proves a collision: cheap rejection.
    hit = _samples_hit(pts[ci], pts[cj], occ, 2.0)
    ci, cj = ci[~hit], cj[~hit]
    clear = _segments_clear(pts[ci], pts[cj], runs, r)
    ci, cj = ci[clear], cj[clear]
    wgt = np.linalg.norm(pts[ci] - pts[cj], axis=1)
    graph = sp.csr_matrix((wgt, (ci, cj)), shape=(n_all, n_all))
    dist, pred = csgraph.dijkstra(
        graph, directed=False, indices=0, return_predecessors=True
    )
    length_cells = float(dist[1])
    path = np.zeros((0, 2))
    bends = 0
    if math.isfinite(length_cells):
        chain = [1]
        while chain[-1] != 0:
            chain.append(int(pred[chain[-1]]))
        chain = chain[::-1]
        path = to_world(pts[chain])
        # Corners wrapped (a corner may contribute several vertices).
        bends = len(np.unique(owner[np.asarray(chain[1:-1], int) - 2]))
    n = arc_nodes
    per_bend = (r + SLACK_CELLS) * (
        2 * n * math.tan(math.pi / (4 * n)) - math.pi / 2
    )
    seconds = time.perf_counter() - t0
    return dict(
        length=length_cells * res,
        path=path,
        bends=bends,
        error_bound=(bends * per_bend + 2 * SLACK_CELLS * (bends + 1)) * res,
        nodes=int(n_all),
        corners=int(len(corners)),
        boundary_runs=int(len(runs)),
        candidate_pairs=int(n_candidates),
        edges=int(clear.sum()),
        seconds=seconds,
        method=(
            f"tangent visibility graph, {arc_nodes} circumscribed vertices "
            "per quarter arc, exact segment-to-boundary distances, Dijkstra"
        ),
    )


def geodesic_length(
    occupancy, resolution, origin, start, goal, radius, arc_nodes: int = 4
):
    """Length (metres) of the shortest path of a disk robot.

    See `geodesic_info` (this returns its ``length``): an upper bound on
    the exact optimum, above it by at most ``error_bound``.
    """
    info = geodesic_info(
        occupancy, resolution, origin, start, goal, radius, arc_nodes=arc_nodes
    )
    return info["length"]


def map_hash(occupancy, resolution, origin) -> str:
    """sha256 of a map's occupancy, shape, resolution and origin."""
    occ = np.ascontiguousarray(np.asarray(occupancy, bool))
    hsh = hashlib.sha256()
    hsh.update(repr((occ.shape, float(resolution))).encode())
    hsh.update(repr(tuple(float(x) for x in origin)).encode())
    hsh.update(np.packbits(occ).tobytes())
    return hsh.hexdigest()


def cached_geodesic(
    occupancy,
    resolution,
    origin,
    start,
    goal,
    radius,
    cache_path,
    *,
    arc_nodes: int = 4,
    extra_key: str = "",
) -> dict:
    """`geodesic_info` through a JSON cache file.

    Entries are keyed by the map hash, the radius, start, goal, arc_nodes
    and the algorithm version; the file keeps every key it has seen.

    Args:
      occupancy, resolution, origin, start, goal, radius, arc_nodes: as
        in `geodesic_info`.
      cache_path: JSON file (created if missing).
      extra_key: anything else to key on (e.g. the map file name).

    Returns:
      The info dict (path as a list of [x, y]) plus ``cached`` (bool) and
      ``key``.
    """
    cache_path = Path(cache_path)
    key = json.dumps(
        dict(
            map=map_hash(occupancy, resolution, origin),
            radius=float(radius),
            start=[float(x) for x in start],
            goal=[float(x) for x in goal],
            algorithm=ALGORITHM,
            arc_nodes=int(arc_nodes),
            extra=extra_key,
        ),
        sort_keys=True,
    )
    table = {}
    if cache_path.exists():
        try:
            table = json.loads(cache_path.read_text())
        except json.JSONDecodeError:
            table = {}
    if key in table:
        return table[key] | dict(cached=True, key=key)
    info = geodesic_info(
        occupancy, resolution, origin, start, goal, radius, arc_nodes=arc_nodes
    )
    info["path"] = np.asarray(info["path"]).tolist()
    table[key] = info
    cache_path.parent.mkdir(parents=True, exist_ok=True)
    cache_path.write_text(json.dumps(table, indent=1))
    return info | dict(cached=False, key=key)


def main() -> None:
    """Prints the reference optimum of a map file's reference problem."""
    import argparse
    import sys

    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root))
    from jaxprm.map_files import read_map_data, reference_problem

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument(
        "--map", type=existing_file, default=str(root / "maps/warehouse.yaml")
    )
    parser.add_argument("--radius", type=float, default=0.5)
    parser.add_argument("--arc-nodes", type=int, default=4)
    args = parser.parse_args()
    data = read_map_data(args.map)
    start, goal = reference_problem(args.map)
    info = geodesic_info(
        data.occupancy,
        data.resolution,
        data.origin,
        start,
        goal,
        args.radius,
        arc_nodes=args.arc_nodes,
    )
    for k, val in info.items():
        if k != "path":
            print(f"{k}: {val}")
    print("path:", np.round(info["path"], 3).tolist())


if __name__ == "__main__":
    main()
