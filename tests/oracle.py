"""Independent numpy oracle for collisions: exact point-to-square distances.

Obstacles are the closed occupied squares plus everything outside the map.
Nothing here imports jaxprm's collision code.
"""

from __future__ import annotations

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
            best = np.full(len(q), np.inf)
            groups = self.tree.query_ball_point(q, d_centre + 0.7072)
            for i, idx in enumerate(groups):
                c = self.centres[idx]
                gap = np.maximum(np.abs(q[i] - c) - 0.5, 0.0)
                best[i] = np.sqrt((gap**2).sum(1)).min()
            out[inside] = best
        return (out * self.res).reshape(shape)

    def segment_distance(self, a, b, spacing_cells=0.02) -> float:
        """Minimum distance (metres) over dense samples of segment a-b."""
        a = np.asarray(a, np.float64)
        b = np.asarray(b, np.float64)
        length = np.linalg.norm(b - a) / self.res
        n = max(2, int(np.ceil(length / spacing_cells)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return float(self.distance(a + t * (b - a)).min())

    def path_distance(self, points, spacing_cells=0.02) -> float:
        """Minimum distance (metres) along a polyline [n, 2]."""
        pts = np.asarray(points, np.float64)
        if len(pts) == 1:
            return float(self.distance(pts)[0])
        return min(
            self.segment_distance(p, q, spacing_cells)
            for p, q in zip(pts[:-1], pts[1:], strict=True)
        )
