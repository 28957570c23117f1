"""Random maps and problems for the fuzz tests (numpy, seeded).

Each generator returns an [h, w] bool occupancy grid (True = obstacle, row 0
the top row). `build_problems` draws start/goal pairs and traced
parameters for a list of maps, including invalid and borderline ones, and
classifies every endpoint with the exact oracle.
"""

from __future__ import annotations

import dataclasses

import numpy as np

KINDS = (
    "empty",
    "rectangles",
    "noise",
    "maze",
    "narrow",
    "almost_full",
    "border",
    "tiny",
)


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """What hypothesis draws for one map; the grid follows from `seed`."""

    kind: str
    h: int
    w: int
    resolution: float
    origin: tuple[float, float]
    seed: int
    param: float  # kind-specific: density, gap width, braid share


def _rectangles(rng, h, w, density):
    occ = np.zeros((h, w), bool)
    side = max(1, min(h, w) // 3)
    for _ in range(int(density * h * w / max(1, side)) + 1):
        r, c = rng.integers(0, h), rng.integers(0, w)
        dr, dc = rng.integers(1, side + 1, size=2)
        occ[r : r + dr, c : c + dc] = True
    return occ


def _maze(rng, h, w, braid):
    """A perfect maze (depth-first) with one-cell corridors and walls."""
    occ = np.ones((h, w), bool)
    ch, cw = (h - 1) // 2, (w - 1) // 2
    if ch < 1 or cw < 1:
        return np.zeros((h, w), bool)
    seen = np.zeros((ch, cw), bool)
    stack = [(int(rng.integers(ch)), int(rng.integers(cw)))]
    seen[stack[0]] = True
    occ[2 * stack[0][0] + 1, 2 * stack[0][1] + 1] = False
    while stack:
        r, c = stack[-1]
        nbrs = [
            (r + dr, c + dc)
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= r + dr < ch
            and 0 <= c + dc < cw
            and not seen[r + dr, c + dc]
        ]
        if not nbrs:
            stack.pop()
            continue
        nr, nc = nbrs[rng.integers(len(nbrs))]
        seen[nr, nc] = True
        occ[2 * nr + 1, 2 * nc + 1] = False
        occ[r + nr + 1, c + nc + 1] = False
        stack.append((nr, nc))
    # Braiding: knock out some inner walls, making loops.
    walls = np.argwhere(occ[1:-1, 1:-1]) + 1
    for r, c in walls[rng.random(len(walls)) < braid]:
        occ[r, c] = False
    return occ


def _narrow(rng, h, w, width):
    """Walls across the map, each with one gap `width` cells wide."""
    occ = np.zeros((h, w), bool)
    gap = max(1, int(width))
    for _ in range(int(rng.integers(1, 3))):
        if rng.random() < 0.5 and w >= 3:
            c = int(rng.integers(1, w - 1))
            r = int(rng.integers(0, max(1, h - gap + 1)))
            occ[:, c] = True
            occ[r : r + gap, c] = False
        elif h >= 3:
            r = int(rng.integers(1, h - 1))
            c = int(rng.integers(0, max(1, w - gap + 1)))
            occ[r, :] = True
            occ[r, c : c + gap] = False
    return occ


def _almost_full(rng, h, w, share):
    """Obstacles everywhere but a winding one-cell tunnel and a few cells."""
    occ = np.ones((h, w), bool)
    r, c = int(rng.integers(h)), int(rng.integers(w))
    for _ in range(max(1, int(share * h * w))):
        occ[r, c] = False
        dr, dc = ((1, 0), (-1, 0), (0, 1), (0, -1))[rng.integers(4)]
        r, c = min(max(r + dr, 0), h - 1), min(max(c + dc, 0), w - 1)
    occ[rng.random((h, w)) < 0.01] = False
    return occ


def _border(rng, h, w, gap):
    """A block from one border that leaves only a strip along another."""
    occ = np.zeros((h, w), bool)
    g = max(1, int(gap))
    c0 = int(rng.integers(1, max(2, w // 2)))
    c1 = int(rng.integers(c0 + 1, max(c0 + 2, w)))
    occ[: max(0, h - g), c0:c1] = True
    for _ in range(int(rng.integers(4))):
        occ = np.rot90(occ)
    return occ


def _tiny(rng, h, w):
    choice = int(rng.integers(6))
    if choice == 0:
        return np.zeros((1, 1), bool)
    if choice == 1:
        return np.zeros((1, w), bool)
    if choice == 2:
        return np.zeros((h, 1), bool)
    if choice == 3:
        return np.zeros((2, 2), bool)
    occ = np.ones((min(h, 5), min(w, 5)), bool)
    if choice == 4:  # one free cell
        occ[rng.integers(occ.shape[0]), rng.integers(occ.shape[1])] = False
    return occ  # choice 5: all obstacle


def make_occupancy(spec: MapSpec) -> np.ndarray:
    """The [h, w] grid of a spec (at most spec.h x spec.w)."""
    rng = np.random.default_rng(spec.seed)
    h, w, p = spec.h, spec.w, spec.param
    if spec.kind == "empty":
        occ = np.zeros((h, w), bool)
    elif spec.kind == "rectangles":
        occ = _rectangles(rng, h, w, 0.4 * p)
    elif spec.kind == "noise":
        occ = rng.random((h, w)) < 0.5 * p
    elif spec.kind == "maze":
        occ = _maze(rng, h, w, 0.2 * p)
    elif spec.kind == "narrow":
        occ = _narrow(rng, h, w, 1 + 2 * p)
    elif spec.kind == "almost_full":
        occ = _almost_full(rng, h, w, 0.05 + 0.1 * p)
    elif spec.kind == "border":
        occ = _border(rng, h, w, 1 + 2 * p)
    elif spec.kind == "tiny":
        occ = _tiny(rng, h, w)
    else:
        raise ValueError(spec.kind)
    return np.ascontiguousarray(occ)


def pad_to(occ: np.ndarray, side: int) -> np.ndarray:
    """Pads with obstacle rows at the top and columns at the right, as
    `jaxprm.stack_maps` does (the lower-left corner stays put)."""
    h, w = occ.shape
    return np.pad(occ, ((side - h, 0), (0, side - w)), constant_values=True)


# Robot radius as a share of the cell side: point robot, below and at a
# quarter cell (a one-cell corridor stays passable), up to 1.5 cells.
def _radius_share(rng) -> float:
    u = rng.random()
    if u < 0.1:
        return 0.0
    if u < 0.4:
        return float(rng.uniform(0.0, 0.25))
    if u < 0.5:
        return 0.25
    if u < 0.75:
        return float(rng.uniform(0.25, 0.5))
    return float(rng.uniform(0.5, 1.5))


ENDPOINT_KINDS = (
    "free",
    "off_map",
    "in_obstacle",
    "near_obstacle",
    "equal",
    "close",
    "adjacent",
)


@dataclasses.dataclass
class Problems:
    """A batch of problems over maps (numpy, one entry per problem)."""

    map_index: np.ndarray  # [B] int
    start: np.ndarray  # [B, 2] float32 metres
    goal: np.ndarray  # [B, 2] float32 metres
    radius: np.ndarray  # [B] float32 metres
    k: np.ndarray  # [B] int
    eta: np.ndarray  # [B] float32
    mu: np.ndarray  # [B] float32
    corridor_fraction: np.ndarray  # [B] float32
    kind: list  # [B] endpoint kind (ENDPOINT_KINDS)
    d_start: np.ndarray  # [B] exact start clearance, metres (oracle)
    d_goal: np.ndarray  # [B] exact goal clearance, metres (oracle)


def _free_points(rng, oracle, occ, n):
    """n random points in free cells (anywhere if there is none)."""
    free = np.argwhere(~occ)
    if len(free) == 0:
        free = np.argwhere(occ)
    rows_cols = free[rng.integers(len(free), size=n)]
    u = rows_cols[:, 1] + rng.uniform(-0.5, 0.5, n)
    v = rows_cols[:, 0] + rng.uniform(-0.5, 0.5, n)
    return _to_world(oracle, u, v)


def _to_world(oracle, u, v):
    x = oracle.origin[0] + (u + 0.5) * oracle.res
    y = oracle.origin[1] + (oracle.h - 0.5 - v) * oracle.res
    return np.stack([x, y], axis=-1).astype(np.float32)


def _pick(rng, oracle, occ, radius, want):
    """A float32 point whose exact clearance satisfies want(d)."""
    pts = _free_points(rng, oracle, occ, 48)
    d = oracle.points(pts)
    ok = np.nonzero(want(d))[0]
    if len(ok):
        return pts[ok[0]]
    return pts[int(np.argmax(d))]


def _adjacent(rng, oracle, occ, radius):
    """A point just clear of an obstacle: clearance r + 0.002..0.01 cell."""
    rows, cols = np.nonzero(occ)
    if len(rows) == 0:
        return None
    i = rng.integers(len(rows))
    side = rng.integers(4)
    du, dv = ((1, 0), (-1, 0), (0, 1), (0, -1))[side]
    push = 0.5 + radius / oracle.res + rng.uniform(0.002, 0.01)
    along = rng.uniform(-0.45, 0.45)
    u = cols[i] + du * push + dv * along
    v = rows[i] + dv * push + du * along
    return _to_world(oracle, np.array([u]), np.array([v]))[0]


def build_problems(rng, occupancies, oracles, per_map, k_max):
    """Draws `per_map` problems on each map.

    Returns:
      `Problems`.
    """
    cols = {f.name: [] for f in dataclasses.fields(Problems)}
    for m, (occ, oracle) in enumerate(zip(occupancies, oracles, strict=True)):
        for _ in range(per_map):
            r = np.float32(_radius_share(rng) * oracle.res)
            kind = "free"
            if rng.random() < 0.2:
                kind = ENDPOINT_KINDS[1 + rng.integers(len(ENDPOINT_KINDS) - 1)]

            start = _pick(rng, oracle, occ, r, lambda d, r=r: d > r)
            goal = _pick(rng, oracle, occ, r, lambda d, r=r: d > r)
            if kind == "off_map":
                lo = oracle.origin
                hi = lo + np.array([oracle.w, oracle.h]) * oracle.res
                out = rng.uniform(lo - 3 * oracle.res, hi + 3 * oracle.res)
                axis = rng.integers(2)
                out[axis] = (lo if rng.random() < 0.5 else hi)[axis] + (
                    rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 2) * oracle.res
                )
                start = out.astype(np.float32)
            elif kind == "in_obstacle" and occ.any():
                rc = np.argwhere(occ)[rng.integers(occ.sum())]
                start = _to_world(
                    oracle,
                    rc[1:2] + rng.uniform(-0.5, 0.5, 1),
                    rc[0:1] + rng.uniform(-0.5, 0.5, 1),
                )[0]
            elif kind == "near_obstacle" and r > 0:
                start = _pick(
                    rng, oracle, occ, r, lambda d, r=r: (d > 0) & (d <= r)
                )
            elif kind == "equal":
                goal = start.copy()
            elif kind == "close":
                step = rng.choice([1e-4, 1e-3, 1e-2, 0.1]) * oracle.res
                angle = rng.uniform(0, 2 * np.pi)
                goal = start + step * np.array([np.cos(angle), np.sin(angle)])
                goal = goal.astype(np.float32)
            elif kind == "adjacent":
                adj = _adjacent(rng, oracle, occ, float(r))
                if adj is not None:
                    start = adj
            d_start, d_goal = oracle.points(np.stack([start, goal]))
            cols["map_index"].append(m)
            cols["start"].append(start)
            cols["goal"].append(goal)
            cols["radius"].append(r)
            k_choice = rng.integers(1, k_max + 1)
            cols["k"].append(k_max if rng.random() < 0.4 else k_choice)
            cols["eta"].append(1.0 if rng.random() < 0.8 else rng.uniform(1, 2))
            cols["mu"].append(0.0 if rng.random() < 0.8 else rng.uniform(0, 1))
            cols["corridor_fraction"].append(
                0.7 if rng.random() < 0.7 else rng.uniform(0, 1)
            )
            cols["kind"].append(kind)
            cols["d_start"].append(d_start)
            cols["d_goal"].append(d_goal)
    return Problems(
        map_index=np.asarray(cols["map_index"]),
        start=np.asarray(cols["start"], np.float32),
        goal=np.asarray(cols["goal"], np.float32),
        radius=np.asarray(cols["radius"], np.float32),
        k=np.asarray(cols["k"]),
        eta=np.asarray(cols["eta"], np.float32),
        mu=np.asarray(cols["mu"], np.float32),
        corridor_fraction=np.asarray(cols["corridor_fraction"], np.float32),
        kind=cols["kind"],
        d_start=np.asarray(cols["d_start"]),
        d_goal=np.asarray(cols["d_goal"]),
    )


def occupancy_text(occ: np.ndarray) -> str:
    """MovingAI-style rows ('.' free, '@' blocked) for reproducers."""
    return "\n".join("".join("@" if v else "." for v in row) for row in occ)
