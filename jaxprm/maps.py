"""Grid maps and their exact signed distance fields.

A `GridMap` holds an occupancy grid (row 0 is the top row of the image), its
signed distance field in metres, the resolution (metres per cell) and the
world position of the map's lower-left corner (the ROS map_server
convention). World coordinates are metres, x right, y up.

The distance field is the exact Euclidean distance transform between cell
centres, the quantity `scipy.ndimage.distance_transform_edt` computes, with
everything outside the map counted as obstacle: positive in free cells (the
distance to the nearest occupied cell centre) and negative in occupied cells
(minus the distance to the nearest free cell centre). It is computed in JAX
by the separable method: a linear pass along one axis (the distance to the
nearest target in each row) and an exact min-plus pass along the other,
D^2[i, j] = min_k (d_row[k, j]^2 + (i - k)^2), in integer arithmetic, so the
result is exact, jit-compatible and vmap-able over maps of one shape.

Typical use::

    grid_map = jaxprm.load_map("maps/warehouse.yaml")
    d = jaxprm.sdf_at(grid_map, jnp.array([[50.5, 499.5]]))  # metres
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

# Squared distances stay exact in int32 for maps up to this many cells a side.
MAX_MAP_SIDE = 30_000
# Row distance (cells) that stands for "no target in this row" in the EDT:
# above every real one (< MAX_MAP_SIDE + 2 with the padding) and small
# enough that its square plus the square of any column offset fits int32.
NO_TARGET_CELLS = 32_768


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GridMap:
    """An occupancy grid with its signed distance field.

    Every field is traced data, so one compile serves every map of one shape.
    A batch of maps carries a leading batch axis on every field.

    Attributes:
      occupancy: [H, W] bool, True where a cell is an obstacle; row 0 is the
        top row of the image.
      sdf: [H, W] float32, signed distance field in metres between cell
        centres (positive free, negative occupied).
      resolution: [] float32, metres per cell.
      origin: [2] float32, world (x, y) in metres of the map's lower-left
        corner.
    """

    occupancy: jax.Array
    sdf: jax.Array
    resolution: jax.Array
    origin: jax.Array

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W), the number of rows and columns (static)."""
        return tuple(self.occupancy.shape[-2:])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch axes (empty for a single map)."""
        return tuple(self.occupancy.shape[:-2])

    @classmethod
    def from_occupancy(
        cls,
        occupancy,
        resolution: float = 1.0,
        origin: Sequence[float] = (0.0, 0.0),
    ) -> GridMap:
        """Builds a map and its distance field from an occupancy grid.

        Args:
          occupancy: [H, W] array, truthy where a cell is an obstacle; row 0
            is the top row.
          resolution: metres per cell, finite and > 0.
          origin: world (x, y) of the lower-left corner, metres.

        Returns:
          A `GridMap`.

        Raises:
          ValueError: for a grid that is not 2-D, is empty or too large, or a
            resolution or origin that is not finite (and positive).

        Examples:
          >>> import numpy as np
          >>> m = GridMap.from_occupancy(np.zeros((3, 4), bool))
          >>> float(m.sdf[1, 1])
          2.0
        """
        occ = np.asarray(occupancy)
        if occ.ndim != 2:
            raise ValueError(
                f"occupancy must be a 2-D [H, W] grid, got shape {occ.shape}"
            )
        if occ.shape[0] < 1 or occ.shape[1] < 1:
            raise ValueError(f"occupancy has zero size: shape {occ.shape}")
        if max(occ.shape) > MAX_MAP_SIDE:
            raise ValueError(
                f"occupancy shape {occ.shape} exceeds {MAX_MAP_SIDE} cells a "
                "side"
            )
        if occ.dtype != bool:
            if not (
                np.issubdtype(occ.dtype, np.integer)
                or np.issubdtype(occ.dtype, np.floating)
            ):
                raise ValueError(
                    f"occupancy must be boolean or numeric, got {occ.dtype}"
                )
            if not np.all(np.isfinite(occ)):
                raise ValueError("occupancy contains NaN or inf")
            occ = occ != 0
        resolution = check_resolution(resolution)
        origin = check_origin(origin)
        check_coordinate_precision(occ.shape, resolution, origin)
        occ_j = jnp.asarray(occ)
        return cls(
            occupancy=occ_j,
            sdf=signed_distance_field(occ_j) * jnp.float32(resolution),
            resolution=jnp.float32(resolution),
            origin=jnp.asarray(origin, jnp.float32),
        )


_FLOAT32_TINY = float(np.finfo(np.float32).tiny)
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_resolution(resolution) -> float:
    """Returns `resolution` as a float, or raises if it is not finite > 0."""
    if isinstance(resolution, bool | np.bool_):
        raise ValueError(f"resolution must be a number, got {resolution!r}")
    try:
        value = float(resolution)
    except OverflowError:  # an int beyond float range
        value = math.inf
    except (TypeError, ValueError):
        raise ValueError(
            f"resolution must be a number, got {resolution!r}"
        ) from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"resolution={resolution!r} must be finite and > 0")
    # Maps store float32: it must neither overflow nor underflow there.
    if not _FLOAT32_TINY <= value <= _FLOAT32_MAX:
        raise ValueError(
            f"resolution={resolution!r} is outside float32's normal range "
            f"[{_FLOAT32_TINY:.3g}, {_FLOAT32_MAX:.3g}]"
        )
    return value


def check_origin(origin) -> tuple[float, float]:
    """Returns `origin` as (x, y), or raises if it is not two finite floats."""
    try:
        values = [_to_float(v) for v in origin]
    except (TypeError, ValueError):
        raise ValueError(
            f"origin must be two numbers (x, y), got {origin!r}"
        ) from None
    if len(values) < 2:
        raise ValueError(f"origin must be (x, y), got {origin!r}")
    if not all(abs(v) <= _FLOAT32_MAX for v in values[:2]):
        raise ValueError(f"origin={origin!r} must be finite in float32")
    return values[0], values[1]


# World coordinates are float32: a map whose coordinates are stored more
# coarsely than this share of a cell is refused (a UTM origin with 5 cm
# cells puts them 0.5 m, 10 cells, apart).
MIN_STEPS_PER_CELL = 4


def check_coordinate_precision(shape, resolution: float, origin) -> None:
    """Raises ValueError if float32 world coordinates on a map of `shape`
    [H, W] cells of `resolution` metres at `origin` (x, y) are farther apart
    than 1 / MIN_STEPS_PER_CELL of a cell somewhere on the map."""
    h, w = shape
    far = max(
        abs(origin[0]),
        abs(origin[0] + w * resolution),
        abs(origin[1]),
        abs(origin[1] + h * resolution),
    )
    step = float(np.spacing(np.float32(min(far, _FLOAT32_MAX))))
    if step > resolution / MIN_STEPS_PER_CELL:
        raise ValueError(
            f"origin=({origin[0]:.9g}, {origin[1]:.9g}) is too far from 0 "
            f"for {resolution:g} m cells: float32 world coordinates there "
            f"are {step:g} m apart, more than 1/{MIN_STEPS_PER_CELL} of a "
            "cell; give the map an origin near 0 and shift the start and "
            "goal by the same offset"
        )


def _to_float(v) -> float:
    try:
        return float(v)
    except OverflowError:  # an int beyond float range
        return math.inf


def _row_distance(target: jax.Array, sentinel: int) -> jax.Array:
    """Distance in cells to the nearest True cell along the last axis.

    Args:
      target: [..., W] bool.
      sentinel: value used where a row has no True cell.

    Returns:
      [..., W] int32.
    """
    # Full-shape iota: no implicit rank promotion (tests run with "raise").
    idx = jax.lax.broadcasted_iota(jnp.int32, target.shape, target.ndim - 1)
    big = jnp.int32(4 * MAX_MAP_SIDE)
    left = jax.lax.cummax(jnp.where(target, idx, -big), axis=target.ndim - 1)
    right = jax.lax.cummin(
        jnp.where(target, idx, big), axis=target.ndim - 1, reverse=True
    )
    d = jnp.minimum(idx - left, right - idx)
    return jnp.minimum(d, jnp.int32(sentinel))


def _squared_edt(target: jax.Array) -> jax.Array:
    """Exact squared distance (cells^2) to the nearest True cell.

    The linear pass runs along the longer axis and the quadratic min-plus
    pass along the shorter one, chunked over rows to bound memory.

    Args:
      target: [H, W] bool.

    Returns:
      [H, W] int32 squared distances; a value of at least
      min(H + W, NO_TARGET_CELLS)^2 where the grid has no target.
    """
    transpose = target.shape[0] > target.shape[1]
    t = target.T if transpose else target
    h = t.shape[0]
    sentinel = min(t.shape[0] + t.shape[1], NO_TARGET_CELLS)
    d_row = _row_distance(t, sentinel)  # [h, w]
    f = d_row * d_row
    ks = jnp.arange(h, dtype=jnp.int32)

    def column_pass(i):
        di = i - ks  # [h]
        return jnp.min(f + (di * di)[:, None], axis=0)  # [w]

    batch = max(1, min(h, (1 << 22) // max(1, f.size)))
    out = jax.lax.map(column_pass, ks, batch_size=batch)
    return out.T if transpose else out


@jax.jit
def signed_distance_field(occupancy: jax.Array) -> jax.Array:
    """Signed Euclidean distance field between cell centres, in cells.

    Positive in free cells (distance to the nearest occupied cell centre,
    the outside of the map counted as occupied), negative in occupied cells
    (minus the distance to the nearest free cell centre). Equals
    `scipy.ndimage.distance_transform_edt` applied to each side of an
    obstacle-padded grid.

    Args:
      occupancy: [H, W] bool, True for obstacles. vmap over a leading axis
        for a batch.

    Returns:
      [H, W] float32. Where a grid has no free cell at all, occupied cells
      hold -min(H + W, NO_TARGET_CELLS).
    """
    occ = jnp.pad(occupancy.astype(bool), 1, constant_values=True)
    to_occupied = _squared_edt(occ)[1:-1, 1:-1]
    to_free = _squared_edt(~occ)[1:-1, 1:-1]
    h, w = occupancy.shape
    cap = float(min(h + w, NO_TARGET_CELLS))
    pos = jnp.sqrt(to_occupied.astype(jnp.float32))
    neg = jnp.minimum(jnp.sqrt(to_free.astype(jnp.float32)), cap)
    return jnp.where(occupancy, -neg, pos)


def check_single_map(
    grid_map, api: str, hint: str = "vmap over the maps instead"
) -> None:
    """Raises ValueError unless `grid_map` is one unbatched `GridMap`.

    api: the function's name, for the message; hint: what to do with a
    batch.
    """
    if not isinstance(grid_map, GridMap):
        raise ValueError(
            f"{api} needs a GridMap, got {type(grid_map).__name__}"
        )
    if grid_map.batch_shape:
        raise ValueError(
            f"{api} needs a single (unbatched) GridMap, got batch shape "
            f"{grid_map.batch_shape} ({hint})"
        )


def check_points(xy, name: str) -> None:
    """Raises ValueError unless `xy` has shape [..., 2] (x, y pairs)."""
    shape = np.shape(xy)
    if len(shape) == 0 or shape[-1] != 2:
        raise ValueError(f"{name} must have shape [..., 2], got {shape}")


def concrete_array(value, dtype=np.float64) -> np.ndarray | None:
    """`value` as a numpy array (of `dtype`; None keeps its own), or None
    while it is traced."""
    try:
        return np.asarray(value, dtype)
    except (
        jax.errors.TracerArrayConversionError,
        jax.errors.ConcretizationTypeError,
    ):
        return None


def pixel_to_world(grid_map: GridMap, pixels) -> jax.Array:
    """World coordinates (metres) of cell centres.

    Args:
      grid_map: a single map.
      pixels: [..., 2] (column, row) from the top-left, float or int.

    Returns:
      [..., 2] world (x, y), float32 (float64 for float64 input under x64).

    Raises:
      ValueError: for a batched map or pixels not [..., 2].
    """
    check_single_map(grid_map, "pixel_to_world")
    check_points(pixels, "pixels")
    p = _as_float(pixels)
    h = grid_map.occupancy.shape[-2]
    res = grid_map.resolution
    x = grid_map.origin[0] + (p[..., 0] + 0.5) * res
    y = grid_map.origin[1] + (h - p[..., 1] - 0.5) * res
    return jnp.stack([x, y], axis=-1)


def world_to_pixel(grid_map: GridMap, xy) -> jax.Array:
    """Continuous pixel coordinates (column, row) of world points.

    Cell centres map to integers; round to get the containing cell.

    Args:
      grid_map: a single map.
      xy: [..., 2] world (x, y) in metres.

    Returns:
      [..., 2] (column, row) from the top-left, float32 (float64 for
      float64 input under x64).

    Raises:
      ValueError: for a batched map or xy not [..., 2].
    """
    check_single_map(grid_map, "world_to_pixel")
    check_points(xy, "xy")
    p = _as_float(xy)
    h = grid_map.occupancy.shape[-2]
    res = grid_map.resolution
    col = (p[..., 0] - grid_map.origin[0]) / res - 0.5
    row = h - 0.5 - (p[..., 1] - grid_map.origin[1]) / res
    return jnp.stack([col, row], axis=-1)


def _as_float(x) -> jax.Array:
    """`x` as a float array of at least float32 (float64 kept under x64)."""
    x = jnp.asarray(x)
    return x.astype(jnp.promote_types(x.dtype, jnp.float32))


def bilinear_cell(grid_map: GridMap, xy):
    """The cell and weights of a bilinear lookup at world points.

    Points are clamped to the span of cell centres; the distance beyond it
    is returned apart (the lookups subtract it).

    Args:
      grid_map: a single map (or one with the same geometry).
      xy: [..., 2] world (x, y) in metres.

    Returns:
      (i0 [..., 2] int32 (column, row) of the top-left corner of the four
      cells, frac [..., 2] in [0, 1] towards the next column and row,
      excess [...] metres beyond the clamped span).
    """
    h, w = grid_map.shape
    # Column and row counted from the lower-left cell centre: no term
    # depends on the map's height, so a map padded above (`stack_maps`)
    # gives the same bits wherever the lookup stays inside the original.
    q, res = _as_float(xy), grid_map.resolution
    # A multiplication by the reciprocal, rounded before the subtraction:
    # XLA turns a division by a batched resolution into one (and may fuse
    # it into a multiply-add), so written out the lookup has the same bits
    # in every batch shape (exactly the division where res is a power of 2).
    inv = 1.0 / res
    p = jnp.stack(
        [
            round_product((q[..., i] - grid_map.origin[i]) * inv) - 0.5
            for i in (0, 1)
        ],
        -1,
    )
    hi = jnp.broadcast_to(jnp.array([w - 1, h - 1], p.dtype), p.shape)
    pc = jnp.clip(p, 0.0, hi)
    excess = safe_norm(p - pc) * grid_map.resolution
    c0 = jnp.clip(jnp.floor(pc), 0.0, jnp.maximum(hi - 1.0, 0.0))
    frac = pc - c0
    c0 = c0.astype(jnp.int32)
    if h == 1:
        return c0, frac, excess
    # Rows from the top: the upper of the two rows, and the fraction
    # downwards from it.
    i0 = jnp.stack([c0[..., 0], h - 2 - c0[..., 1]], axis=-1)
    return i0, jnp.stack([frac[..., 0], 1.0 - frac[..., 1]], axis=-1), excess


def sdf_at(grid_map: GridMap, xy) -> jax.Array:
    """Bilinear lookup of the distance field at world points (metres).

    Differentiable in `xy` and in the field. Outside the span of cell centres
    the lookup is clamped to the border and the distance beyond it is
    subtracted, so the value keeps falling away from the map.

    Args:
      grid_map: a single map.
      xy: [..., 2] world (x, y) in metres.

    Returns:
      [...] float32 distance-field value in metres.

    Raises:
      ValueError: for a batched map or xy not [..., 2].
    """
    check_single_map(grid_map, "sdf_at")
    check_points(xy, "xy")
    h, w = grid_map.shape
    i0, frac, excess = bilinear_cell(grid_map, xy)
    col0, row0 = i0[..., 0], i0[..., 1]
    col1 = jnp.minimum(col0 + 1, w - 1)
    row1 = jnp.minimum(row0 + 1, h - 1)
    s = grid_map.sdf
    fx, fy = frac[..., 0], frac[..., 1]
    top = s[row0, col0] * (1 - fx) + s[row0, col1] * fx
    bottom = s[row1, col0] * (1 - fx) + s[row1, col1] * fx
    return top * (1 - fy) + bottom * fy - excess


def map_fingerprint(grid_map: GridMap) -> jax.Array:
    """A 64-bit fingerprint of a map's distance field, resolution and origin.

    Two position-weighted sums of the float32 bits of the field, modulo
    2^32: any single-cell change alters both, and maps that differ
    anywhere share a fingerprint only by a chance of about 2^-64.
    Replanning uses it to tell whether a `previous_map` is the one a
    roadmap was certified on.

    Returns:
      [2] uint32.
    """
    bits = jax.lax.bitcast_convert_type(grid_map.sdf, jnp.int32)
    h, w = bits.shape
    cell = jax.lax.broadcasted_iota(jnp.int32, (h, w), 0) * w
    cell = cell + jax.lax.broadcasted_iota(jnp.int32, (h, w), 1)
    # Odd multipliers (int32 arithmetic wraps): invertible modulo 2^32.
    m1 = (cell * jnp.int32(-1640531535)) | 1
    m2 = ((cell ^ jnp.int32(0x5BD1E995)) * jnp.int32(-2048144777)) | 1
    mixed = bits ^ jax.lax.shift_right_logical(bits, jnp.int32(15))
    geometry = jax.lax.bitcast_convert_type(
        jnp.concatenate(
            [grid_map.resolution.reshape(1), grid_map.origin.reshape(2)]
        ).astype(jnp.float32),
        jnp.int32,
    )
    # Rows first: XLA adds whole rows vectorised, then reduces one row.
    first = jnp.sum(jnp.sum(bits * m1, axis=0))
    second = jnp.sum(jnp.sum(mixed * m2, axis=0))
    first = first + jnp.sum(geometry * jnp.array([3, 5, 7]))
    second = second + jnp.sum(geometry * jnp.array([11, 13, 17]))
    return jax.lax.bitcast_convert_type(jnp.stack([first, second]), jnp.uint32)


def round_product(p: jax.Array) -> jax.Array:
    """p, a float32 product, rounded before anything is added to it.

    XLA on CPU contracts a product that feeds an addition into one fused
    multiply-add (one rounding instead of two) in some fusions and not in
    others; `optimization_barrier` does not stop it. A maximum with
    -FLT_MAX leaves every finite product unchanged and does: the sum of
    rounded products then has numpy's float32 bits in every batch shape.
    """
    return jnp.maximum(p, -jnp.finfo(jnp.float32).max)


def safe_norm(v: jax.Array, axis: int = -1) -> jax.Array:
    """Euclidean norm whose gradient is finite (zero) at v = 0."""
    sq = jnp.sum(v * v, axis=axis)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def stack_maps(maps: Sequence[GridMap]) -> GridMap:
    """Stacks maps into one batch, padding smaller ones with obstacles.

    Rows are added at the top and columns at the right, so each map's
    lower-left corner, origin and world coordinates are unchanged; the
    padded cells are obstacles, exactly what the distance field already
    assumed outside each map, so free-space distances do not change.
    Planning on the stack samples the padded extent; `plan_batch` given
    the list keeps each map's own.

    Args:
      maps: single (unbatched) maps; resolutions and origins may differ.

    Returns:
      A `GridMap` with a leading batch axis of len(maps).

    Raises:
      ValueError: for an empty sequence or an already batched map.
    """
    maps = list(maps)
    if not maps:
        raise ValueError("stack_maps needs at least one map")
    for i, m in enumerate(maps):
        if m.batch_shape:
            raise ValueError(
                f"stack_maps: map {i} is already batched "
                f"(batch shape {m.batch_shape})"
            )
    h = max(m.shape[0] for m in maps)
    w = max(m.shape[1] for m in maps)
    padded = []
    for m in maps:
        dh, dw = h - m.shape[0], w - m.shape[1]
        if dh or dw:
            occ = jnp.pad(m.occupancy, ((dh, 0), (0, dw)), constant_values=True)
            sdf = signed_distance_field(occ) * m.resolution
            m = GridMap(occ, sdf, m.resolution, m.origin)
        padded.append(m)
    return jax.tree.map(lambda *xs: jnp.stack(xs), *padded)
