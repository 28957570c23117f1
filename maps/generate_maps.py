"""Writes the shipped maps into this folder, deterministically.

Run from anywhere::

    python maps/generate_maps.py

Every map is drawn from fixed numpy seeds, so the outputs are identical on
every run. Each ROS map (YAML + PGM) carries its reference problem
(``reference_start`` / ``reference_goal``, [column, row] pixels from the
top-left); the script checks that both ends are free with clearance, that
they are connected for the robot the map is meant for, and that the straight
line between them is blocked, so that the problem is not trivial. The maze
is a MovingAI ``.map`` file, whose format has no reference keys; its start
and goal are listed in README.md.

Requires numpy, scipy and the jaxprm package (for the writers).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp
import scipy.sparse.csgraph as csg

from jaxprm.map_files import save_movingai_map, save_ros_map

HERE = Path(__file__).resolve().parent


# --------------------------------------------------------------------------
# Checks.


def centre_distance(occ: np.ndarray) -> np.ndarray:
    """Distance (cells) from each cell centre to the nearest occupied centre.

    The outside of the map counts as occupied, as in jaxprm's distance field.
    """
    pad = np.pad(occ, 1, constant_values=True)
    return ndi.distance_transform_edt(~pad)[1:-1, 1:-1]


def clearance_lower_bound(occ: np.ndarray, resolution: float) -> np.ndarray:
    """A lower bound (metres) on the distance from each cell centre to O.

    A centre-to-centre distance overestimates the distance to an occupied
    square by at most half its diagonal.
    """
    d = centre_distance(occ) - math.sqrt(2.0) / 2.0
    return np.maximum(d, 0.0) * resolution


def connected(occ, resolution, start, goal, radius) -> bool:
    """Whether start and goal cells share a 4-connected component of cells
    whose clearance bound exceeds `radius` (a sanity check, not a proof)."""
    ok = clearance_lower_bound(occ, resolution) > radius
    labels, _ = ndi.label(ok)
    a = labels[start[1], start[0]]
    b = labels[goal[1], goal[0]]
    return bool(a) and a == b


def segment_blocked(occ, start, goal) -> bool:
    """Whether the straight segment between two cells touches an obstacle."""
    n = 4 * int(math.hypot(goal[0] - start[0], goal[1] - start[1])) + 2
    t = np.linspace(0.0, 1.0, n)
    cols = np.round(start[0] + t * (goal[0] - start[0])).astype(int)
    rows = np.round(start[1] + t * (goal[1] - start[1])).astype(int)
    return bool(occ[rows, cols].any())


def geodesic_estimate(occ, start, goal, clearance_cells=2.0) -> float:
    """Shortest-path length estimate (cells) among cells with clearance.

    A 16-connected grid Dijkstra over cells whose centre is at least
    `clearance_cells` from every occupied centre (so every move stays clear
    of obstacles), then greedy line-of-sight shortcutting. An upper estimate
    of the geodesic within a few percent.
    """
    h, w = occ.shape
    ok = centre_distance(occ) >= clearance_cells
    idx = -np.ones((h, w), np.int64)
    n = int(ok.sum())
    idx[ok] = np.arange(n)
    src, dst, wts = [], [], []
    moves = [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]
    for dr, dc in moves:
        r0 = np.arange(max(0, -dr), h - max(0, dr))
        c0 = np.arange(max(0, -dc), w - max(0, dc))
        rr, cc = np.meshgrid(r0, c0, indexing="ij")
        m = ok[rr, cc] & ok[rr + dr, cc + dc]
        src.append(idx[rr[m], cc[m]])
        dst.append(idx[rr[m] + dr, cc[m] + dc])
        wts.append(np.full(int(m.sum()), math.hypot(dr, dc)))
    graph = sp.coo_matrix(
        (np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))),
        shape=(n, n),
    ).tocsr()
    s, g = idx[start[1], start[0]], idx[goal[1], goal[0]]
    assert s >= 0 and g >= 0, "start or goal lacks clearance"
    dist, pred = csg.dijkstra(
        graph, directed=False, indices=s, return_predecessors=True
    )
    if not np.isfinite(dist[g]):
        return math.inf
    cells = np.argwhere(ok)  # [n, 2] (row, col), in index order
    chain = [g]
    while chain[-1] != s:
        chain.append(pred[chain[-1]])
    pts = cells[chain[::-1]][:, ::-1].astype(float)  # (col, row)

    def visible(p, q):
        k = max(2, int(4 * math.hypot(*(q - p))))
        ps = p + np.linspace(0.0, 1.0, k)[:, None] * (q - p)
        ci = np.round(ps).astype(int)
        return bool(ok[ci[:, 1], ci[:, 0]].all())

    length, i = 0.0, 0
    while i < len(pts) - 1:
        j = i + 1
        while j + 1 < len(pts) and visible(pts[i], pts[j + 1]):
            j += 1
        length += math.hypot(*(pts[j] - pts[i]))
        i = j
    return length


def check_problem(name, occ, resolution, start, goal, radius, min_clear):
    """Asserts a reference problem is free, connected and not trivial."""
    lb = clearance_lower_bound(occ, resolution)
    for label, (c, r) in (("start", start), ("goal", goal)):
        assert not occ[r, c], f"{name}: {label} {(c, r)} is occupied"
        assert lb[r, c] >= min_clear, (
            f"{name}: {label} clearance {lb[r, c]:.2f} m < {min_clear} m"
        )
    assert connected(occ, resolution, start, goal, radius), (
        f"{name}: start and goal are not connected for radius {radius} m"
    )
    assert segment_blocked(occ, start, goal), (
        f"{name}: the straight line from start to goal is free"
    )


# --------------------------------------------------------------------------
# Drawing helpers (row 0 = top; rectangles are [r0, r1) x [c0, c1)).


def border(occ: np.ndarray, t: int) -> None:
    occ[:t] = True
    occ[-t:] = True
    occ[:, :t] = True
    occ[:, -t:] = True


def disc(occ: np.ndarray, col: float, row: float, radius: float) -> None:
    h, w = occ.shape
    rr, cc = np.ogrid[:h, :w]
    occ[(rr - row) ** 2 + (cc - col) ** 2 <= radius**2] = True


def clear_disc(occ: np.ndarray, col: float, row: float, radius: float):
    h, w = occ.shape
    rr, cc = np.ogrid[:h, :w]
    occ[(rr - row) ** 2 + (cc - col) ** 2 <= radius**2] = False


# --------------------------------------------------------------------------
# Maps.


def warehouse() -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """The paper-style warehouse: 897 x 550 cells at 1 m per cell.

    Receiving area on the left (start), shipping area on the right (goal),
    and six shelving blocks between them, three across and two down,
    separated by 30 m main aisles. Blocks alternate between shelf rows
    running along x and along y (4 m deep shelves, 12 m aisles), each row
    cut by three 14 m cross aisles. Pallets (2-5 m rectangles) stand in the open
    areas.
    """
    w, h = 897, 550
    occ = np.zeros((h, w), bool)
    border(occ, 3)
    start, goal = (50, 50), (847, 500)
    shelf, aisle, cross, n_cross = 4, 12, 14, 3
    x_blocks = [(160, 335), (365, 540), (570, 745)]
    y_blocks = [(30, 255), (285, 520)]
    orient = ["xyx", "yxy"]  # shelf direction of each block
    for bj, (y0, y1) in enumerate(y_blocks):
        for bi, (x0, x1) in enumerate(x_blocks):
            along_x = orient[bj][bi] == "x"
            a0, a1 = (x0, x1) if along_x else (y0, y1)  # along the rows
            b0, b1 = (y0, y1) if along_x else (x0, x1)  # across the rows
            seg = (a1 - a0 - n_cross * cross) / (n_cross + 1)
            pieces = [
                (
                    round(a0 + k * (seg + cross)),
                    round(a0 + k * (seg + cross) + seg),
                )
                for k in range(n_cross + 1)
            ]
            b = b0
            while b + shelf <= b1:
                for p0, p1 in pieces:
                    if along_x:
                        occ[b : b + shelf, p0:p1] = True
                    else:
                        occ[p0:p1, b : b + shelf] = True
                b += shelf + aisle
    # Pallets in the receiving and shipping areas, away from start and goal.
    rng = np.random.default_rng(20250905)
    areas = [(8, 155, 8, 542), (755, 889, 8, 542)]  # c0, c1, r0, r1
    placed = 0
    while placed < 28:
        c0, c1, r0, r1 = areas[placed % 2]
        pw, ph = rng.integers(2, 6, size=2)
        c = int(rng.integers(c0, c1 - pw))
        r = int(rng.integers(r0, r1 - ph))
        cc, rc = c + pw / 2, r + ph / 2
        if (
            min(
                math.hypot(cc - start[0], rc - start[1]),
                math.hypot(cc - goal[0], rc - goal[1]),
            )
            < 25
        ):
            continue
        occ[r : r + ph, c : c + pw] = True
        placed += 1
    return occ, start, goal


def narrow_passage():
    """Two rooms, 12 m x 8 m in all at 0.1 m per cell, joined by one door.

    The dividing wall is 0.2 m thick; its only door is 0.8 m wide (8 cells),
    barely wider than a robot of radius 0.3 m, and lies off the straight line
    between start and goal.
    """
    w, h = 120, 80
    occ = np.zeros((h, w), bool)
    border(occ, 2)
    occ[:, 59:61] = True
    occ[12:20, 59:61] = False  # the door, rows 12..19
    return occ, (20, 60), (100, 60)


def cluttered():
    """A random obstacle field: 300 x 300 cells at 0.5 m per cell.

    140 rectangles (2 to 10.5 m a side) and 90 discs (radius 1.5 to 6 m),
    cleared within 5 m of start and goal; about 65% of the cells are free.
    """
    w, h = 300, 300
    occ = np.zeros((h, w), bool)
    rng = np.random.default_rng(7)
    for _ in range(140):
        rw, rh = rng.integers(4, 22, size=2)
        c, r = rng.integers(0, w - rw), rng.integers(0, h - rh)
        occ[r : r + rh, c : c + rw] = True
    for _ in range(90):
        c, r = rng.uniform(0, w, size=2)
        disc(occ, c, r, rng.uniform(3, 12))
    start, goal = (20, 280), (280, 20)
    for c, r in (start, goal):
        clear_disc(occ, c, r, 10)
    return occ, start, goal


def office():
    """An office floor, 40 m x 25 m at 0.05 m per cell (800 x 500 cells).

    Walls are 0.15 m (3 cells) thick. A 2 m corridor runs along the floor,
    with rooms of several widths above and below it, each entered by one
    0.9 m door (18 cells); desks and a meeting table furnish the rooms.
    """
    w, h = 800, 500
    t = 3  # wall thickness, cells
    door = 18
    occ = np.zeros((h, w), bool)
    border(occ, t)
    corr0, corr1 = 230, 270  # corridor rows (2 m)
    occ[corr0 - t : corr0, :] = True
    occ[corr1 : corr1 + t, :] = True
    occ[corr0:corr1, :t] = True
    occ[corr0:corr1, w - t :] = True
    rng = np.random.default_rng(11)

    def rooms(edges, r0, r1, door_row0, door_row1):
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if a > 0:
                occ[r0:r1, a : a + t] = True
            # Door near the room's left or right side, alternating.
            lo = a + t + 20 if (a // 10) % 2 == 0 else b - 20 - door
            occ[door_row0:door_row1, lo : lo + door] = False
            # Desks: 1.6 m x 0.8 m, two per room, against the far wall.
            inner0, inner1 = a + t + 10, b - 10
            far = r0 + 15 if r0 < corr0 else r1 - 15 - 16
            for k in range(2):
                c = inner0 + k * (inner1 - inner0) // 2 + 5
                c += int(rng.integers(0, 10))
                if c + 32 < inner1:
                    occ[far : far + 16, c : c + 32] = True

    top = [0, 120, 220, 380, 500, 620, 800]
    bottom = [0, 160, 260, 360, 520, 660, 800]
    rooms(top, t, corr0 - t, corr0 - t, corr0)
    rooms(bottom, corr1 + t, h - t, corr1, corr1 + t)
    # Meeting table in the wide top room (220..380).
    occ[90:140, 260:340] = True
    start = (60, 120)  # top-left room
    goal = (730, 400)  # bottom-right room
    return occ, start, goal


def maze():
    """A 64 x 64 MovingAI maze with one-cell corridors (a perfect maze).

    Corridor cells sit at odd (row, column) indices 1..61, carved by a
    seeded depth-first search; row and column 62..63 stay wall.
    """
    n = 31
    occ = np.ones((64, 64), bool)
    rng = np.random.default_rng(5)
    seen = np.zeros((n, n), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    occ[1, 1] = False
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc)
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
            if 0 <= r + dr < n and 0 <= c + dc < n and not seen[r + dr, c + dc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        seen[nr, nc] = True
        occ[2 * nr + 1, 2 * nc + 1] = False
        occ[r + nr + 1, c + nc + 1] = False  # the wall between the two
        stack.append((nr, nc))
    return occ, (1, 1), (61, 61)


def world(px, h, resolution, origin=(0.0, 0.0)):
    """World (x, y) metres of a (column, row) cell centre."""
    return (
        origin[0] + (px[0] + 0.5) * resolution,
        origin[1] + (h - px[1] - 0.5) * resolution,
    )


def maze_path_length(occ, start, goal) -> int:
    """Length in moves of the shortest 4-connected path between two cells."""
    h, w = occ.shape
    dist = np.full((h, w), -1, np.int64)
    dist[start[1], start[0]] = 0
    frontier = [(start[1], start[0])]
    while frontier:
        nxt = []
        for r, c in frontier:
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and not occ[rr, cc]:
                    if dist[rr, cc] < 0:
                        dist[rr, cc] = dist[r, c] + 1
                        nxt.append((rr, cc))
        frontier = nxt
    return int(dist[goal[1], goal[0]])


def main() -> None:
    ros_maps = {
        # name: (builder, resolution, robot radius (m), min clearance at the
        # ends (m), clearance (cells) for the path-length estimate)
        "warehouse": (warehouse, 1.0, 1.0, 3.0, 2.0),
        "narrow_passage": (narrow_passage, 0.1, 0.3, 0.5, 4.0),
        "cluttered": (cluttered, 0.5, 0.5, 2.0, 2.0),
        "office": (office, 0.05, 0.3, 0.5, 8.0),
    }
    for name, (build, res, radius, min_clear, est_cells) in ros_maps.items():
        occ, start, goal = build()
        check_problem(name, occ, res, start, goal, radius, min_clear)
        save_ros_map(
            occ,
            HERE / f"{name}.yaml",
            res,
            (0.0, 0.0),
            reference_start=start,
            reference_goal=goal,
        )
        h, w = occ.shape
        straight = math.dist(start, goal) * res
        geo = geodesic_estimate(occ, start, goal, est_cells) * res
        ratio = geo / straight
        sx, sy = world(start, h, res)
        gx, gy = world(goal, h, res)
        print(
            f"{name}: {w} x {h} cells at {res} m/cell, "
            f"free {1 - occ.mean():.3f}"
        )
        print(
            f"  start {start} px = ({sx:.3f}, {sy:.3f}) m, "
            f"goal {goal} px = ({gx:.3f}, {gy:.3f}) m"
        )
        print(
            f"  straight line {straight:.2f} m, shortest path estimate "
            f"{geo:.2f} m ({ratio - 1:+.1%}) at {est_cells * res:.2f} m "
            "clearance"
        )
        if name == "warehouse":
            assert 1.03 < ratio < 1.12, f"warehouse geodesic ratio {ratio}"
        if name == "narrow_passage":
            assert not connected(occ, res, start, goal, 0.45), (
                "narrow_passage: a robot of radius 0.45 m fits the door"
            )
    occ, start, goal = maze()
    assert connected(occ, 1.0, start, goal, 0.25)
    save_movingai_map(occ, HERE / "maze.map")
    print(
        f"maze: 64 x 64 cells, start {start} px, goal {goal} px, shortest "
        f"4-connected path {maze_path_length(occ, start, goal)} moves, "
        f"free {1 - occ.mean():.3f}"
    )


if __name__ == "__main__":
    main()
