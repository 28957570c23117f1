"""Independent numpy oracle for collisions: exact point-to-square distances.

Obstacles are the closed occupied squares plus everything outside the map.
Nothing here imports jaxprm's collision code.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


class ObstacleOracle:
    """Exact distance from world points to a grid map's obstacles.

    Args:
      occupancy: [H, W] bool, row 0 the top row.
      resolution: metres per cell.
      origin: world (x, y) of the lower-left corner, metres.
    """

    def __init__(self, occupancy, resolution=1.0, origin=(0.0, 0.0)):
        occ = np.asarray(occupancy, bool)
        self.h, self.w = occ.shape
        self.res = float(resolution)
        self.origin = np.asarray(origin, np.float64)[:2]
        padded = np.pad(occ, 1, constant_values=True)
        rows, cols = np.nonzero(padded)
        # Centres in cell units: column c, row r (top-left origin).
        self.centres = np.stack([cols - 1.0, rows - 1.0], axis=1)
        self.tree = cKDTree(self.centres)

    def to_cells(self, xy):
        xy = np.asarray(xy, np.float64)
        col = (xy[..., 0] - self.origin[0]) / self.res - 0.5
        row = self.h - 0.5 - (xy[..., 1] - self.origin[1]) / self.res
        return np.stack([col, row], axis=-1)

    def distance(self, xy) -> np.ndarray:
        """[...] exact distance (metres) from points to obstacles."""
        xy = np.asarray(xy, np.float64)
        shape = xy.shape[:-1]
        uv = self.to_cells(xy).reshape(-1, 2)
        out = np.zeros(len(uv))
        inside = (
            (uv[:, 0] > -0.5)
            & (uv[:, 0] < self.w - 0.5)
            & (uv[:, 1] > -0.5)
            & (uv[:, 1] < self.h - 0.5)
        )
        q = uv[inside]
        if len(q):
            d_centre, _ = self.tree.query(q)
            # Every square whose centre is within d_centre + sqrt(2)/2 (each
            # group holds at least the nearest centre), all groups at once.
            groups = self.tree.query_ball_point(q, d_centre + 0.7072)
            counts = np.fromiter(map(len, groups), int, len(groups))
            idx = np.fromiter(itertools.chain.from_iterable(groups), int)
            owner = np.repeat(np.arange(len(q)), counts)
            gap = np.maximum(np.abs(q[owner] - self.centres[idx]) - 0.5, 0.0)
            d = np.sqrt((gap**2).sum(1))
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            out[inside] = np.minimum.reduceat(d, starts)
        return (out * self.res).reshape(shape)

    def segment_distance(self, a, b, spacing_cells=0.02) -> float:
        """Minimum distance (metres) over dense samples of segment a-b."""
        return float(self.segment_distances([a], [b], spacing_cells)[0])

    def segment_distances(self, a, b, spacing_cells=0.02) -> np.ndarray:
        """[M] minimum distance (metres) over dense samples of each segment.

        Segment i runs from a[i] to b[i] ([M, 2] world points); its samples
        are np.linspace(0, 1, n) along it, n at least 2 and spaced at most
        spacing_cells cells apart, all segments in one distance query.
        """
        a = np.asarray(a, np.float64).reshape(-1, 2)
        b = np.asarray(b, np.float64).reshape(-1, 2)
        length = np.linalg.norm(b - a, axis=1) / self.res
        n = np.maximum(2, np.ceil(length / spacing_cells).astype(int) + 1)
        owner = np.repeat(np.arange(len(a)), n)
        starts = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(int)
        k = np.arange(n.sum()) - starts[owner]
        # np.linspace's arithmetic: k * (1 / (n - 1)), the end exactly 1.
        t = k * (1.0 / (n[owner] - 1))
        t[k == n[owner] - 1] = 1.0
        t = t[:, None]
        d = self.distance(a[owner] + t * (b[owner] - a[owner]))
        return np.minimum.reduceat(d, starts)

    def path_distance(self, points, spacing_cells=0.02) -> float:
        """Minimum distance (metres) along a polyline [n, 2]."""
        pts = np.asarray(points, np.float64)
        if len(pts) == 1:
            return float(self.distance(pts)[0])
        return float(
            self.segment_distances(pts[:-1], pts[1:], spacing_cells).min()
        )


def _point_square(p, c):
    """[M] exact distance from points p [M, 2] to unit squares at c [M, 2]."""
    gap = np.maximum(np.abs(p - c) - 0.5, 0.0)
    return np.sqrt((gap**2).sum(-1))


def _point_segment(p, a, b):
    """[M] exact distance from points p to segments a-b (all [M, 2])."""
    d = b - a
    dd = (d**2).sum(-1)
    t = ((p - a) * d).sum(-1) / np.where(dd > 0, dd, 1.0)
    t = np.clip(np.where(dd > 0, t, 0.0), 0.0, 1.0)
    return np.sqrt(((a + t[:, None] * d - p) ** 2).sum(-1))


def segment_square_distance(a, b, c):
    """[M] exact distance from segments a-b to closed unit squares at c.

    Zero where they intersect (separating-axis test on x, y and the
    segment's normal); otherwise the nearest pair of features involves a
    vertex of one of the two convex sets, so the distance is the least of
    the endpoint-to-square and corner-to-segment distances. All in cells.
    """
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    overlap = np.all((hi >= c - 0.5) & (lo <= c + 0.5), axis=-1)
    n = np.stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]], axis=-1)
    reach = 0.5 * np.abs(n).sum(-1)
    overlap &= np.abs(((c - a) * n).sum(-1)) <= reach
    best = np.minimum(_point_square(a, c), _point_square(b, c))
    for corner in ((-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)):
        best = np.minimum(best, _point_segment(c + np.array(corner), a, b))
    return np.where(overlap, 0.0, best)


class ExactOracle(ObstacleOracle):
    """Exact, vectorised distances from many points and segments.

    The same obstacles as `ObstacleOracle` (closed occupied squares plus the
    outside of the map), computed in closed form instead of by sampling.
    """

    def _inside(self, uv):
        return np.all(
            (uv > -0.5) & (uv < np.array([self.w, self.h]) - 0.5), axis=-1
        )

    def points(self, xy) -> np.ndarray:
        """[M] exact distance (metres) from world points [M, 2]."""
        uv = self.to_cells(np.asarray(xy, np.float64).reshape(-1, 2))
        out = np.empty(len(uv))
        for i in range(0, len(uv), 256):  # every square, in chunks
            q = uv[i : i + 256]
            gap = np.maximum(np.abs(q[:, None] - self.centres[None]) - 0.5, 0)
            out[i : i + 256] = np.sqrt((gap**2).sum(-1)).min(-1)
        return np.where(self._inside(uv), out, 0.0) * self.res

    def segments(self, a, b, cap) -> np.ndarray:
        """[M] min(exact distance, cap) from world segments a-b, metres.

        Args:
          a, b: [M, 2] world end points.
          cap: metres; squares farther than this are not looked at.
        """
        ua = self.to_cells(np.asarray(a, np.float64).reshape(-1, 2))
        ub = self.to_cells(np.asarray(b, np.float64).reshape(-1, 2))
        out = np.full(len(ua), float(cap) / self.res)
        if not len(ua):
            return out * self.res
        mid = 0.5 * (ua + ub)
        half = 0.5 * np.sqrt(((ub - ua) ** 2).sum(-1))
        groups = self.tree.query_ball_point(mid, half + out + 0.7072)
        counts = np.array([len(g) for g in groups])
        if counts.sum():
            idx = np.concatenate([np.asarray(g, int) for g in groups])
            owner = np.repeat(np.arange(len(ua)), counts)
            d = segment_square_distance(ua[owner], ub[owner], self.centres[idx])
            np.minimum.at(out, owner, d)
        outside = ~(self._inside(ua) & self._inside(ub))
        return np.where(outside, 0.0, out) * self.res


def free_space_bound(occupancy, sub):
    """Sub-cell grid of `may_connect`: (occupied [H*sub, W*sub], U in cells).

    U at a sub-cell is the distance from its centre to the nearest centre
    of an obstacle sub-cell (scipy's exact EDT, the outside of the map
    counted as obstacle): an upper bound on the true distance D there.
    """
    from scipy import ndimage

    occ = np.repeat(np.repeat(np.asarray(occupancy, bool), sub, 0), sub, 1)
    padded = np.pad(occ, 1, constant_values=True)
    upper = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1] / sub
    return occ, upper


def may_connect(oracle, bound, sub, start, goal, radius):
    """False only if no free path joins start and goal (grid search).

    Over-approximates the free space {q : D(q) > r} on sub-cells (`sub`
    per cell side): a closed sub-cell is kept unless it lies in an occupied
    cell or U + half its diagonal is at most r (U from `free_space_bound`;
    D is 1-Lipschitz). Any free path runs through kept sub-cells that touch
    each other, so start and goal in different 8-connected components of
    the kept ones cannot be joined.

    Args:
      oracle: the map's oracle (frame and resolution).
      bound: `free_space_bound(occupancy, sub)`.
      sub: sub-cells per cell side.
      start, goal: world points (free ones).
      radius: metres.
    """
    from scipy import ndimage

    occ, upper = bound
    half = np.sqrt(2.0) / (2 * sub)
    keep = ~occ & (upper + half > radius / oracle.res)
    labels, _ = ndimage.label(keep, structure=np.ones((3, 3), int))
    h, w = labels.shape
    ids = []
    for p in (start, goal):
        col, row = oracle.to_cells(p) + 0.5
        i = min(max(int(np.floor(row * sub)), 0), h - 1)
        j = min(max(int(np.floor(col * sub)), 0), w - 1)
        ids.append(labels[i, j])
    return ids[0] != 0 and ids[0] == ids[1]
