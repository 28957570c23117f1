"""A sequential numpy/scipy PRM: the baseline a Python user writes by hand.

This is the honest "without jaxprm" reference of `experiments/bench.py`: one
problem at a time, vectorised numpy inside each stage, scipy for the heavy
lifting, and the same collision model as jaxprm (DESIGN.md):

1. sample N - 2 nodes uniformly over the map's rectangle, plus start and
   goal (N counts them, as `PlannerConfig.n_nodes` does); invalid nodes are
   dropped, not resampled;
2. node check: exact distance to the obstacles > r;
3. k nearest neighbours of every valid node with `scipy.spatial.cKDTree`,
   symmetrised into an undirected edge set;
4. edge check: each edge sampled at a spacing s <= 0.5 cell (endpoints
   included), every sample needing an exact obstacle distance > r + s/2,
   which certifies the whole segment (the distance is 1-Lipschitz). A
   coarse first pass drops the edges that visibly cross an occupied cell;
5. `scipy.sparse.csgraph.dijkstra` from the start, path extraction;
6. greedy shortcut: from each vertex jump to the farthest later vertex whose
   segment is certified.

The collision primitive is `MapChecker`: obstacles are the closed occupied
squares plus everything outside the map, the robot a disk. A cheap lower
bound from `scipy.ndimage.distance_transform_edt` (computed once per map,
timed apart) settles the points far from obstacles; the rest are tested
exactly against the occupied squares in a small window, so the check never
accepts a colliding point and stays tight in one-cell corridors.

Usage::

    checker = MapChecker(occupancy, resolution, origin)      # once per map
    out = plan_numpy_prm(occupancy, resolution, origin, start, goal,
                         n_nodes=1000, k=10, radius=0.5,
                         rng=np.random.default_rng(0), checker=checker)
    out["success"], out["length"], out["path"]
"""

from __future__ import annotations

import array
import math
import time

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

HALF_DIAGONAL = math.sqrt(2.0) / 2.0
# Exact-stage chunk size (points), to bound the window arrays' memory.
_CHUNK = 1 << 16
# Slack (cells) on the segment certificate for float32 sample positions.
_TOL_CELLS = 1e-3


class MapChecker:
    """Exact clearance tests of points and segments against one grid map.

    Args:
      occupancy: [H, W] bool, True for obstacles, row 0 the top row.
      resolution: metres per cell.
      origin: world (x, y) of the map's lower-left corner, metres.

    Attributes:
      edt_seconds: wall time of the distance transform (the once-per-map
        precomputation).
    """

    def __init__(self, occupancy, resolution=1.0, origin=(0.0, 0.0)):
        t0 = time.perf_counter()
        occ = np.asarray(occupancy, bool)
        self.occ = occ
        self.h, self.w = occ.shape
        self.res = float(resolution)
        self.origin = np.asarray(origin, np.float64)[:2].copy()
        padded = np.pad(occ, 1, constant_values=True)
        edt = ndi.distance_transform_edt(~padded)[1:-1, 1:-1]
        # Lower bound (cells) on the distance from each cell centre to O:
        # the nearest occupied centre is edt away and a square reaches at
        # most half its diagonal from its centre.
        self.centre_bound = (edt - HALF_DIAGONAL).astype(np.float32).ravel()
        # ... and from any point of the cell, at most another half diagonal.
        self.cell_bound = self.centre_bound - np.float32(HALF_DIAGONAL)
        self.occ_flat = occ.ravel()
        self._padded = {}
        self.edt_seconds = time.perf_counter() - t0

    @property
    def extent(self) -> tuple[float, float]:
        """(width, height) of the map in metres."""
        return self.w * self.res, self.h * self.res

    def to_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World metres to (column, row) in cell-centre units."""
        col = (xy[..., 0] - self.origin[0]) / self.res - 0.5
        row = self.h - 0.5 - (xy[..., 1] - self.origin[1]) / self.res
        return col, row

    def _padded_occ(self, pad: int) -> np.ndarray:
        if pad not in self._padded:
            self._padded[pad] = np.pad(self.occ, pad, constant_values=True)
        return self._padded[pad]

    def _exact_free(self, col, row, ci, ri, thresh) -> np.ndarray:
        """Exact test dist(q, O) > thresh (cells) for points inside the map.

        Only occupied squares within `floor(max thresh) + 1` cells (per axis)
        of a point's cell can be closer than `thresh`, so a window of that
        half-width is exhaustive. The arithmetic keeps the inputs' dtype.
        """
        out = np.empty(len(col), bool)
        if len(col) == 0:
            return out
        half = int(math.floor(float(np.max(thresh)) + 1.0))
        padded = self._padded_occ(half + 1)
        width = padded.shape[1]
        offs = np.arange(-half, half + 1, dtype=np.int32)
        dtype = col.dtype
        for lo in range(0, len(col), _CHUNK):
            sl = slice(lo, lo + _CHUNK)
            rr = ri[sl, None] + offs[None, :]
            cc = ci[sl, None] + offs[None, :]
            gy = np.maximum(np.abs(row[sl, None] - rr.astype(dtype)) - 0.5, 0)
            gx = np.maximum(np.abs(col[sl, None] - cc.astype(dtype)) - 0.5, 0)
            flat = (rr + half + 1)[:, :, None] * width + (cc + half + 1)[
                :, None, :
            ]
            d2 = (gy * gy)[:, :, None] + (gx * gx)[:, None, :]
            d2 = np.where(padded.ravel()[flat], d2, np.inf)
            t = thresh[sl]
            out[sl] = d2.min(axis=(1, 2)) > t * t
        return out

    def points_free(self, xy, clearance) -> np.ndarray:
        """Whether each point's exact obstacle distance exceeds `clearance`.

        Args:
          xy: [n, 2] world metres.
          clearance: scalar or [n] metres (the robot radius, plus the
            sample spacing's half for segment certificates).

        Returns:
          [n] bool; never True for a point within `clearance` of O.
        """
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        n = len(xy)
        thresh = np.broadcast_to(
            np.asarray(clearance, np.float64) / self.res, (n,)
        )
        col, row = self.to_cells(xy)
        inside = (
            (col > -0.5)
            & (col < self.w - 0.5)
            & (row > -0.5)
            & (row < self.h - 0.5)
        )
        ci = np.clip(np.rint(col), 0, self.w - 1).astype(np.int64)
        ri = np.clip(np.rint(row), 0, self.h - 1).astype(np.int64)
        flat = ri * self.w + ci
        bound = self.centre_bound[flat] - np.hypot(col - ci, row - ri)
        ok = inside & (bound > thresh)
        todo = inside & ~ok & ~self.occ_flat[flat]
        if todo.any():
            idx = np.nonzero(todo)[0]
            ok[idx] = self._exact_free(
                col[idx], row[idx], ci[idx], ri[idx], thresh[idx]
            )
        return ok

    def scalar_checker(self, clearance: float):
        """A pure-Python point test, for planners that call back per state.

        Same decision as `points_free` for one point, without numpy's
        per-call overhead (OMPL's state validity checker calls it hundreds
        of thousands of times per plan).

        Args:
          clearance: metres; the test is dist(q, O) > clearance.

        Returns:
          A function (x, y) -> bool of world metres.
        """
        bound = array.array("f", self.centre_bound.tobytes())
        occ = array.array("b", self.occ_flat.astype(np.int8).tobytes())
        w, h = self.w, self.h
        ox, oy = float(self.origin[0]), float(self.origin[1])
        inv = 1.0 / self.res
        t = float(clearance) * inv
        half = int(math.floor(t + 1.0))
        hi_c, hi_r = w - 0.5, h - 0.5
        sqrt = math.sqrt

        def exact(col, row, ci, ri):
            best = math.inf
            for rr in range(ri - half, ri + half + 1):
                gy = max(abs(row - rr) - 0.5, 0.0)
                for cc in range(ci - half, ci + half + 1):
                    if 0 <= rr < h and 0 <= cc < w and not occ[rr * w + cc]:
                        continue
                    gx = max(abs(col - cc) - 0.5, 0.0)
                    best = min(best, gx * gx + gy * gy)
            return best > t * t

        def free(x, y):
            col = (x - ox) * inv - 0.5
            row = hi_r - (y - oy) * inv
            if not (-0.5 < col < hi_c and -0.5 < row < hi_r):
                return False
            ci = int(col + 0.5)
            ri = int(row + 0.5)
            dc = col - ci
            dr = row - ri
            k = ri * w + ci
            if bound[k] - sqrt(dc * dc + dr * dr) > t:
                return True
            if occ[k]:
                return False
            return exact(col, row, ci, ri)

        return free

    def segments_free(
        self, a, b, radius: float, spacing_cells: float = 0.5
    ) -> np.ndarray:
        """Certifies straight segments a[i]-b[i] for a disk of `radius`.

        Each segment is sampled at a spacing s <= `spacing_cells` cells,
        endpoints included, and every sample needs an exact distance greater
        than radius + s/2. A coarse pass first rejects the segments with a
        sample inside an occupied cell; the fine pass settles most samples
        with one lookup of a per-cell lower bound and sends the rest to the
        exact window test.

        Args:
          a: [E, 2] world metres.
          b: [E, 2] world metres.
          radius: robot radius, metres.
          spacing_cells: the largest sample spacing, in cells.

        Returns:
          [E] bool, True only for segments that are certified free.
        """
        a = np.asarray(a, np.float64).reshape(-1, 2)
        b = np.asarray(b, np.float64).reshape(-1, 2)
        ca, ra = self.to_cells(a)
        cb, rb = self.to_cells(b)
        free = self._inside(ca, ra) & self._inside(cb, rb)
        dc, dr = cb - ca, rb - ra
        length = np.hypot(dc, dr)
        # Coarse pass: a sample inside an occupied cell proves a collision.
        ca32, ra32 = ca.astype(np.float32), ra.astype(np.float32)
        dc32, dr32 = dc.astype(np.float32), dr.astype(np.float32)
        chunk_args = (ca32, ra32, dc32, dr32)
        todo = np.nonzero(free)[0]
        coarse = np.maximum(np.ceil(length / (8.0 * spacing_cells)), 1)
        for idx, col, row in self._sample_chunks(todo, coarse, *chunk_args):
            flat = np.rint(row).astype(np.int32) * self.w
            flat += np.rint(col).astype(np.int32)
            free[idx[self.occ_flat[flat].any(axis=1)]] = False
        # Fine pass: the certificate.
        todo = np.nonzero(free)[0]
        n_int = np.maximum(np.ceil(length / spacing_cells), 1)
        # The float32 sample positions may sit up to ~1e-4 cells off the
        # ideal ones; the tolerance keeps the certificate strict.
        thresh = radius / self.res + 0.5 * length / n_int + _TOL_CELLS
        thresh = thresh.astype(np.float32)
        for idx, col, row in self._sample_chunks(todo, n_int, *chunk_args):
            ri = np.rint(row).astype(np.int32)
            ci = np.rint(col).astype(np.int32)
            flat = ri * self.w + ci
            t_e = thresh[idx]
            unsure = self.cell_bound[flat] <= t_e[:, None]
            if not unsure.any():
                continue
            e, s = np.nonzero(unsure)
            f = flat[e, s]
            blocked = self.occ_flat[f]
            bad = np.zeros(len(idx), bool)
            bad[e[blocked]] = True
            rest = ~blocked & ~bad[e]
            e, s = e[rest], s[rest]
            # The tighter bound: the point's own offset from its centre.
            qc, qr, qi, qj = col[e, s], row[e, s], ci[e, s], ri[e, s]
            near = self.centre_bound[flat[e, s]] - np.hypot(qc - qi, qr - qj)
            rest = near <= t_e[e]
            e, qc, qr, qi, qj = e[rest], qc[rest], qr[rest], qi[rest], qj[rest]
            if len(e):
                ok = self._exact_free(qc, qr, qi, qj, t_e[e])
                bad[e[~ok]] = True
            free[idx[bad]] = False
        return free

    def _inside(self, col, row):
        return (
            (col > -0.5)
            & (col < self.w - 0.5)
            & (row > -0.5)
            & (row < self.h - 0.5)
        )

    @staticmethod
    def _sample_chunks(todo, n_int, ca, ra, dc, dr, budget=1 << 17):
        """Dense [edges, samples] blocks of sample points, in cell units.

        Edges are sorted by their number of intervals and cut into blocks of
        about `budget` samples; within a block, samples beyond an edge's end
        repeat its endpoint (harmless duplicates).

        Yields:
          (edge indices [e], col [e, m], row [e, m]) float32 cells.
        """
        if len(todo) == 0:
            return
        order = todo[np.argsort(n_int[todo], kind="stable")]
        counts = (n_int[order] + 1).astype(np.int64)
        lo = 0
        while lo < len(order):
            hi = min(len(order), lo + 1024)
            if (hi - lo) * counts[hi - 1] > budget:
                hi = lo + max(1, int(budget // counts[hi - 1]))
            idx = order[lo:hi]
            steps = np.arange(counts[hi - 1], dtype=np.float32)[None, :]
            t = np.minimum(steps / n_int[idx, None].astype(np.float32), 1.0)
            col = ca[idx, None] + t * dc[idx, None]
            row = ra[idx, None] + t * dr[idx, None]
            yield idx, col, row
            lo = hi


def path_length(points: np.ndarray) -> float:
    """Length of a polyline [n, 2] (0 for fewer than two points)."""
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def path_smoothness(points: np.ndarray) -> float:
    """Total absolute heading change (degrees) per metre of a polyline.

    Zero-length segments are skipped, as in `jaxprm.metrics.smoothness`.
    """
    if len(points) < 3:
        return 0.0
    d = np.diff(points, axis=0)
    seg = np.linalg.norm(d, axis=1)
    d = d[seg > 1e-6]
    total = float(seg.sum())
    if len(d) < 2 or total <= 0:
        return 0.0
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = np.sum(d[:-1] * d[1:], axis=1)
    turn = np.degrees(np.abs(np.arctan2(cross, dot)).sum())
    return float(turn / total)


def shortcut(
    checker: MapChecker, points: np.ndarray, radius: float, spacing=0.5
) -> np.ndarray:
    """Greedy redundant-node removal with certified segments.

    From the current vertex, jump to the farthest later vertex whose
    straight segment is certified (the next vertex always qualifies: it is
    a certified roadmap edge).

    Args:
      checker: the map's `MapChecker`.
      points: [n, 2] path, metres.
      radius: robot radius, metres.
      spacing: sample spacing of the certificate, cells.

    Returns:
      [m, 2] the shortcut path (m <= n), same endpoints.
    """
    n = len(points)
    if n <= 2:
        return points.copy()
    out = [0]
    current = 0
    while current < n - 1:
        later = np.arange(current + 2, n)
        best = current + 1
        if len(later):
            a = np.broadcast_to(points[current], (len(later), 2))
            ok = checker.segments_free(a, points[later], radius, spacing)
            if ok.any():
                best = int(later[np.nonzero(ok)[0][-1]])
        out.append(best)
        current = best
    return points[out]


def plan_numpy_prm(
    occupancy,
    resolution,
    origin,
    start,
    goal,
    n_nodes: int = 1000,
    k: int = 10,
    radius: float = 0.5,
    rng: np.random.Generator | None = None,
    *,
    checker: MapChecker | None = None,
    spacing: float = 0.5,
) -> dict:
    """Plans one problem with a classical PRM in numpy/scipy.

    Args:
      occupancy: [H, W] bool, True for obstacles, row 0 the top row.
      resolution: metres per cell.
      origin: world (x, y) of the lower-left corner, metres.
      start: (x, y) world metres.
      goal: (x, y) world metres.
      n_nodes: roadmap nodes, start and goal included.
      k: neighbours per node (k nearest valid nodes).
      radius: robot radius (plus margin), metres.
      rng: numpy Generator (default: seed 0).
      checker: a precomputed `MapChecker` of this map (built here, and its
        time reported, if None).
      spacing: largest edge-sample spacing, cells (<= 0.5 recommended).

    Returns:
      A dict with success (bool), length (shortcut path, metres; inf on
      failure), raw_length (roadmap path), path and raw_path ([n, 2]
      arrays, empty on failure), smoothness and raw_smoothness (deg/m),
      explored_nodes (valid nodes plus those Dijkstra settles below the
      goal's cost, the goal included), valid_nodes, edges (certified
      undirected edges), candidate_edges, and seconds: a dict of stage wall
      times (edt is the once-per-map precomputation, 0 when `checker` was
      given; total excludes it).
    """
    t = {}
    if checker is None:
        checker = MapChecker(occupancy, resolution, origin)
        edt_s = checker.edt_seconds
    else:
        edt_s = 0.0
    rng = np.random.default_rng(0) if rng is None else rng
    start = np.asarray(start, np.float64)
    goal = np.asarray(goal, np.float64)
    t1 = time.perf_counter()

    width, height = checker.extent
    lo = checker.origin
    free = rng.uniform(lo, lo + np.array([width, height]), (n_nodes - 2, 2))
    xy = np.concatenate([start[None], goal[None], free], axis=0)
    t["sample"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    valid = checker.points_free(xy, radius)
    valid[1] &= not np.array_equal(start, goal)
    ids = np.nonzero(valid)[0]
    t["nodes"] = time.perf_counter() - t1

    fail = dict(
        success=False,
        length=math.inf,
        raw_length=math.inf,
        path=np.zeros((0, 2)),
        raw_path=np.zeros((0, 2)),
        smoothness=0.0,
        raw_smoothness=0.0,
        explored_nodes=int(len(ids)),
        valid_nodes=int(len(ids)),
        edges=0,
        candidate_edges=0,
    )
    if not (valid[0] and valid[1]) or len(ids) < 2:
        t["total"] = sum(t.values())
        return fail | dict(seconds=t | dict(edt=edt_s))

    t1 = time.perf_counter()
    pts = xy[ids]
    n_valid = len(ids)
    kk = min(k, n_valid - 1)
    _, nb = cKDTree(pts).query(pts, k=kk + 1)
    nb = nb[:, 1:]  # drop the node itself
    i = np.repeat(np.arange(n_valid), kk)
    j = nb.ravel()
    lo_i, hi_i = np.minimum(i, j), np.maximum(i, j)
    pair = np.unique(lo_i * n_valid + hi_i)
    ea, eb = pair // n_valid, pair % n_valid
    ea, eb = ea[ea != eb], eb[ea != eb]
    t["knn"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    ok = checker.segments_free(pts[ea], pts[eb], radius, spacing)
    ea, eb = ea[ok], eb[ok]
    w = np.linalg.norm(pts[ea] - pts[eb], axis=1)
    t["edges"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    graph = sp.csr_matrix((w, (ea, eb)), shape=(n_valid, n_valid))
    dist, pred = csgraph.dijkstra(
        graph, directed=False, indices=0, return_predecessors=True
    )
    # Valid node 0 is the start and valid node 1 the goal (both valid).
    cost = dist[1]
    success = bool(np.isfinite(cost))
    raw = np.zeros((0, 2))
    if success:
        chain = [1]
        while chain[-1] != 0:
            chain.append(int(pred[chain[-1]]))
        raw = pts[chain[::-1]]
    explored = n_valid + int(np.sum(dist < cost)) + int(success)
    t["search"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    path = shortcut(checker, raw, radius, spacing) if success else raw
    t["shortcut"] = time.perf_counter() - t1
    t["total"] = sum(t.values())
    t["edt"] = edt_s
    if not success:
        return fail | dict(
            explored_nodes=explored,
            edges=int(len(ea)),
            candidate_edges=int(len(ok)),
            seconds=t,
        )
    return dict(
        success=True,
        length=path_length(path),
        raw_length=path_length(raw),
        path=path,
        raw_path=raw,
        smoothness=path_smoothness(path),
        raw_smoothness=path_smoothness(raw),
        explored_nodes=explored,
        valid_nodes=n_valid,
        edges=int(len(ea)),
        candidate_edges=int(len(ok)),
        seconds=t,
    )
