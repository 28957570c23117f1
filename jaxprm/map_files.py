"""Reading and writing map files: ROS map_server YAML, images, MovingAI, .npy.

`load_map` turns a file into a `GridMap` (occupancy plus exact distance
field); `read_map_data` stops before the distance field and returns the
validated occupancy grid and metadata as numpy data. The format is chosen by
the file extension:

* ``.yaml`` / ``.yml``: a ROS map_server map description. Keys ``image``
  (path relative to the YAML file unless absolute) and ``resolution``
  (metres per pixel) are required; ``origin`` ([x, y, yaw] of the lower-left
  pixel; yaw is ignored), ``negate`` (0/1), ``occupied_thresh``,
  ``free_thresh`` and ``mode`` (``trinary``, ``scale`` or ``raw``) default to
  ``[0, 0, 0]``, 0, 0.65, 0.196 and ``trinary``. Two optional keys of our own,
  ``reference_start`` and ``reference_goal`` ([column, row] pixels from the
  top-left), give the map's reference planning problem
  (`reference_problem`).
* ``.pgm``, ``.png``, ``.bmp``, ``.jpg`` and other images: read as a ROS map
  with trinary defaults (dark = obstacle), resolution 1.0 and origin (0, 0)
  unless given.
* ``.map``: a MovingAI benchmark grid (``type``, ``height``, ``width``,
  ``map`` header, then one line per row; ``.``, ``G``, ``S`` passable and
  ``@``, ``O``, ``T``, ``W`` blocked).
* ``.npy``: a 2-D bool or 0/1 integer array, True (1) = obstacle.

Pixel semantics follow ROS map_server's image loader (ROS 1
``map_server/src/image_loader.cpp``, documented at
http://wiki.ros.org/map_server): a pixel's value ``v`` is the mean of its
colour channels (in trinary mode the alpha channel is averaged in as well,
as map_server does); with ``negate`` it becomes ``255 - v``; then the
occupancy probability is ``p = (255 - v) / 255``, a cell is occupied if
``p > occupied_thresh``, free if ``p < free_thresh`` and otherwise, in
trinary mode, unknown. map_server's scale mode writes such intermediate
cells as costs 1..99 (unknown only where the pixel is fully transparent);
costmaps treat costs below 100 as passable, so here they are free. In raw
mode the value ``v`` itself is the occupancy in percent: values above 100
(map_server's unknown is 255) are unknown, ``v / 100`` is compared with the
thresholds and intermediate values are free as in scale mode. Unknown cells
are obstacles unless ``unknown_is_obstacle=False``. Two deliberate
departures from map_server: palette images are read by colour (map_server
reads the palette index), and an RGB image without alpha has no alpha
(map_server takes its blue channel as alpha in scale mode). 16-bit
greyscale images are scaled to 0..255 by 1/257.

Every input is validated before the distance field is computed; a bad file
raises `FileNotFoundError` (missing file) or `ValueError` with the file name
and the problem in the message. Images with more than `MAX_PIXELS` pixels are
rejected from their header, before decoding.

Typical use::

    grid_map = load_map("maps/warehouse.yaml")
    start_xy, goal_xy = reference_problem("maps/warehouse.yaml")
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml
from PIL import Image

from .maps import (
    MAX_MAP_SIDE,
    GridMap,
    check_origin,
    check_resolution,
    check_single_map,
)

# Largest map accepted from any file, in cells (decompression-bomb guard).
MAX_PIXELS = 100_000_000

# map_server's defaults (and map_saver's output).
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
MODES = ("trinary", "scale", "raw")

YAML_EXTENSIONS = (".yaml", ".yml")
IMAGE_EXTENSIONS = (
    ".pgm",
    ".ppm",
    ".pbm",
    ".pnm",
    ".png",
    ".bmp",
    ".jpg",
    ".jpeg",
    ".tif",
    ".tiff",
    ".gif",
)
MOVINGAI_EXTENSIONS = (".map",)
NPY_EXTENSIONS = (".npy",)

# map_saver's pixel values.
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 205

MOVINGAI_PASSABLE = ".GS"
MOVINGAI_BLOCKED = "@OTW"


class MapData(NamedTuple):
    """A validated map file, before its distance field is computed.

    Attributes:
      occupancy: [H, W] bool numpy array, True for obstacles (unknown cells
        already resolved); row 0 is the top row.
      unknown: [H, W] bool numpy array, True where the file marks a cell
        unknown (always False for .map and .npy files).
      resolution: metres per cell.
      origin: world (x, y) in metres of the lower-left corner.
      reference_start: (column, row) pixel of the reference start, or None.
      reference_goal: (column, row) pixel of the reference goal, or None.
    """

    occupancy: np.ndarray  # [H, W], bool
    unknown: np.ndarray  # [H, W], bool
    resolution: float
    origin: tuple[float, float]
    reference_start: tuple[float, float] | None
    reference_goal: tuple[float, float] | None


class _RosMeta(NamedTuple):
    """The validated contents of a map_server YAML file."""

    image: Path
    resolution: float
    origin: tuple[float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str
    reference_start: tuple[float, float] | None
    reference_goal: tuple[float, float] | None


def load_map(
    path,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    *,
    unknown_is_obstacle: bool = True,
) -> GridMap:
    """Loads a map file into a `GridMap` with its distance field.

    Args:
      path: a ``.yaml``/``.yml`` map_server file, an image (``.pgm``,
        ``.png``, ``.bmp``, ``.jpg``, ...), a MovingAI ``.map`` or a
        ``.npy`` array.
      resolution: metres per cell; overrides the YAML file's value. Default
        for the other formats: 1.0.
      origin: world (x, y) (or (x, y, yaw), yaw ignored) of the lower-left
        corner in metres; overrides the YAML file's value. Default for the
        other formats: (0, 0).
      unknown_is_obstacle: whether cells the file marks unknown are
        obstacles (default) or free.

    Returns:
      A single (unbatched) `GridMap`.

    Raises:
      FileNotFoundError: if the file (or the image a YAML file names) does
        not exist.
      ValueError: for an unknown extension or any malformed content; the
        message names the file and the problem.

    Examples:
      >>> m = load_map("maps/warehouse.yaml")  # doctest: +SKIP
      >>> m.shape  # doctest: +SKIP
      (550, 897)
    """
    data = read_map_data(
        path, resolution, origin, unknown_is_obstacle=unknown_is_obstacle
    )
    return GridMap.from_occupancy(data.occupancy, data.resolution, data.origin)


def read_map_data(
    path,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    *,
    unknown_is_obstacle: bool = True,
) -> MapData:
    """Reads and validates a map file without computing its distance field.

    Args:
      path: map file; see `load_map` for the formats.
      resolution: metres per cell, overriding the file's value.
      origin: world (x, y) of the lower-left corner, overriding the file's.
      unknown_is_obstacle: whether unknown cells are obstacles.

    Returns:
      A `MapData` of numpy arrays and Python floats.

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: for an unknown extension or malformed content.
    """
    path = _existing_file(path)
    ext = path.suffix.lower()
    res_override = _resolution_arg(path, resolution)
    origin_override = _origin_arg(path, origin)
    if ext in YAML_EXTENSIONS:
        meta = _read_ros_yaml(path)
        pixels, has_alpha = _read_image(meta.image)
        values, alpha = grey_values(pixels, has_alpha, meta.mode)
        h, w = values.shape
        for name, px in (
            ("reference_start", meta.reference_start),
            ("reference_goal", meta.reference_goal),
        ):
            _check_pixel_in_bounds(path, name, px, h, w)
        occupied, unknown = classify_pixels(
            values,
            alpha,
            negate=meta.negate,
            occupied_thresh=meta.occupied_thresh,
            free_thresh=meta.free_thresh,
            mode=meta.mode,
        )
        res, org = meta.resolution, meta.origin
        ref_start, ref_goal = meta.reference_start, meta.reference_goal
    elif ext in IMAGE_EXTENSIONS:
        pixels, has_alpha = _read_image(path)
        occupied, unknown = classify_pixels(*grey_values(pixels, has_alpha))
        res, org, ref_start, ref_goal = 1.0, (0.0, 0.0), None, None
    elif ext in MOVINGAI_EXTENSIONS:
        occupied = _read_movingai(path)
        unknown = np.zeros_like(occupied)
        res, org, ref_start, ref_goal = 1.0, (0.0, 0.0), None, None
    elif ext in NPY_EXTENSIONS:
        occupied = _read_npy(path)
        unknown = np.zeros_like(occupied)
        res, org, ref_start, ref_goal = 1.0, (0.0, 0.0), None, None
    else:
        raise ValueError(f"{path}: {_unknown_extension(ext)}")
    if res_override is not None:
        res = res_override
    if origin_override is not None:
        org = origin_override
    occupancy = occupied | (unknown & bool(unknown_is_obstacle))
    return MapData(occupancy, unknown, res, org, ref_start, ref_goal)


def reference_problem(
    path,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The reference start and goal a map file defines, in world metres.

    Only map_server YAML files can carry one (keys ``reference_start`` and
    ``reference_goal``, [column, row] pixels from the top-left); the points
    are the centres of those cells.

    Args:
      path: a map file.
      resolution: metres per cell, overriding the file's (as in `load_map`).
      origin: world (x, y) of the lower-left corner, overriding the file's.

    Returns:
      (start_xy, goal_xy), each a [2] float64 numpy array in metres, or None
      if the file defines no reference problem (always for non-YAML files).

    Raises:
      FileNotFoundError: if the file or its image does not exist.
      ValueError: for a malformed file, a reference pixel outside the image
        or only one of the two keys.
    """
    path = _existing_file(path)
    res_override = _resolution_arg(path, resolution)
    origin_override = _origin_arg(path, origin)
    if path.suffix.lower() not in YAML_EXTENSIONS:
        if path.suffix.lower() not in (
            IMAGE_EXTENSIONS + MOVINGAI_EXTENSIONS + NPY_EXTENSIONS
        ):
            raise ValueError(
                f"{path}: {_unknown_extension(path.suffix.lower())}"
            )
        return None
    meta = _read_ros_yaml(path)
    if meta.reference_start is None:
        return None
    w, h = _image_size(meta.image)
    for name, px in (
        ("reference_start", meta.reference_start),
        ("reference_goal", meta.reference_goal),
    ):
        _check_pixel_in_bounds(path, name, px, h, w)
    res = meta.resolution if res_override is None else res_override
    org = meta.origin if origin_override is None else origin_override

    def to_world(px):
        col, row = px
        return np.array(
            [org[0] + (col + 0.5) * res, org[1] + (h - row - 0.5) * res],
            np.float64,
        )

    return to_world(meta.reference_start), to_world(meta.reference_goal)


def classify_pixels(
    values: np.ndarray,
    alpha: np.ndarray | None = None,
    *,
    negate: bool = False,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
    mode: str = "trinary",
) -> tuple[np.ndarray, np.ndarray]:
    """Occupied and unknown cells from grey values, as map_server does.

    Args:
      values: [H, W] float grey values in 0..255 (mean of colour channels).
      alpha: [H, W] alpha channel in 0..255, or None for opaque images. Only
        scale mode uses it (a fully transparent intermediate cell is
        unknown).
      negate: whether white means occupied.
      occupied_thresh: occupancy probability above which a cell is occupied.
      free_thresh: occupancy probability below which a cell is free.
      mode: ``"trinary"``, ``"scale"`` or ``"raw"``.

    Returns:
      (occupied, unknown): two [H, W] bool numpy arrays, never both True.

    Raises:
      ValueError: for an unknown mode.
    """
    v = np.asarray(values, np.float64)
    if negate:
        v = 255.0 - v
    if mode == "raw":
        # map_server stores the (truncated) value itself as the occupancy.
        raw = np.floor(v)
        unknown = raw > 100
        p = raw / 100.0
        occupied = ~unknown & (p > occupied_thresh)
        return occupied, unknown
    p = (255.0 - v) / 255.0
    occupied = p > occupied_thresh
    intermediate = ~occupied & ~(p < free_thresh)
    if mode == "trinary":
        return occupied, intermediate
    if mode == "scale":
        if alpha is None:
            return occupied, np.zeros_like(occupied)
        return occupied, intermediate & (np.asarray(alpha) < 1)
    raise ValueError(f"mode={mode!r} must be one of {MODES}")


def save_ros_map(
    grid_map_or_occupancy,
    yaml_path,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    image_format: str = "pgm",
    reference_start: Sequence[float] | None = None,
    reference_goal: Sequence[float] | None = None,
    *,
    unknown=None,
) -> Path:
    """Writes a map as a map_server YAML file plus an image beside it.

    The image (same stem as the YAML file) holds 0 for occupied, 254 for free
    and 205 for unknown cells, as map_saver writes; the YAML file names it
    relative to itself, with trinary mode and the default thresholds.

    Args:
      grid_map_or_occupancy: a single `GridMap` or an [H, W] bool (or 0/1)
        array, True for obstacles; row 0 is the top row.
      yaml_path: where to write the ``.yaml`` file.
      resolution: metres per cell; default the map's (1.0 for an array).
      origin: world (x, y) of the lower-left corner in metres; default the
        map's ((0, 0) for an array).
      image_format: ``"pgm"`` or ``"png"``.
      reference_start: optional (column, row) pixel of a reference start.
      reference_goal: optional (column, row) pixel of a reference goal; give
        both or neither.
      unknown: optional [H, W] bool array of cells to write as unknown.

    Returns:
      The path of the YAML file.

    Raises:
      ValueError: for a bad grid, resolution, origin, format or reference
        pixel, or a yaml_path not ending in .yaml or .yml (the image,
        beside it with the format's extension, would be overwritten).
    """
    yaml_path = file_path(yaml_path, "map")
    if yaml_path.suffix.lower() not in YAML_EXTENSIONS:
        raise ValueError(
            f"{yaml_path}: a ROS map's YAML file must end in .yaml or .yml"
        )
    if isinstance(grid_map_or_occupancy, GridMap):
        gm = grid_map_or_occupancy
        check_single_map(gm, "save_ros_map", "index the batch first")
        occ = np.asarray(gm.occupancy)
        if resolution is None:
            resolution = float(gm.resolution)
        if origin is None:
            origin = tuple(float(v) for v in np.asarray(gm.origin))
    else:
        occ = _as_occupancy(grid_map_or_occupancy, "save_ros_map")
    res = check_resolution(1.0 if resolution is None else resolution)
    org = check_origin((0.0, 0.0) if origin is None else origin)
    if image_format not in ("pgm", "png"):
        raise ValueError(
            f"image_format={image_format!r} must be 'pgm' or 'png'"
        )
    if (reference_start is None) != (reference_goal is None):
        raise ValueError("give both reference_start and reference_goal")
    h, w = occ.shape
    refs = []
    for name, px in (
        ("reference_start", reference_start),
        ("reference_goal", reference_goal),
    ):
        if px is None:
            continue
        px = _parse_pixel(yaml_path, name, list(px))
        _check_pixel_in_bounds(yaml_path, name, px, h, w)
        refs.append((name, px))
    img = np.where(occ, PGM_OCCUPIED, PGM_FREE).astype(np.uint8)
    if unknown is not None:
        unk = _as_occupancy(unknown, "save_ros_map unknown")
        if unk.shape != occ.shape:
            raise ValueError(
                f"unknown shape {unk.shape} != occupancy shape {occ.shape}"
            )
        img[unk] = PGM_UNKNOWN
    image_path = yaml_path.with_suffix("." + image_format)
    Image.fromarray(img, mode="L").save(image_path)
    lines = [
        f"image: {image_path.name}",
        "mode: trinary",
        f"resolution: {res!r}",
        f"origin: [{org[0]!r}, {org[1]!r}, 0.0]",
        "negate: 0",
        f"occupied_thresh: {DEFAULT_OCCUPIED_THRESH!r}",
        f"free_thresh: {DEFAULT_FREE_THRESH!r}",
    ]
    for name, (col, row) in refs:
        lines.append(f"{name}: [{_fmt_number(col)}, {_fmt_number(row)}]")
    yaml_path.write_text("\n".join(lines) + "\n")
    return yaml_path


def save_movingai_map(occupancy, path) -> Path:
    """Writes an occupancy grid as a MovingAI ``.map`` file.

    Args:
      occupancy: [H, W] bool (or 0/1) array or a single `GridMap`, True for
        obstacles (written ``@``; free cells ``.``); row 0 is the top row.
      path: where to write the file.

    Returns:
      The path written.

    Raises:
      ValueError: for a grid that is not 2-D, empty or not boolean.
    """
    if isinstance(occupancy, GridMap):
        occupancy = np.asarray(occupancy.occupancy)
    occ = _as_occupancy(occupancy, "save_movingai_map")
    h, w = occ.shape
    chars = np.where(occ, ord("@"), ord("."))
    rows = ["".join(map(chr, r)) for r in chars]
    path = Path(path)
    path.write_text(
        f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n"
    )
    return path


# --------------------------------------------------------------------------
# Validation helpers.


def file_path(path, what: str) -> Path:
    """`path` as a Path; ValueError naming `what` for a non-path."""
    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes):
        raise ValueError(
            f"{what} path must be a str or os.PathLike, got "
            f"{type(path).__name__}"
        )
    return Path(os.fspath(path))


def _existing_file(path) -> Path:
    path = file_path(path, "map")
    if not path.exists():
        raise FileNotFoundError(f"{path}: map file not found")
    if not path.is_file():
        raise ValueError(f"{path}: not a regular file")
    return path


def _unknown_extension(ext: str) -> str:
    known = YAML_EXTENSIONS + IMAGE_EXTENSIONS
    known += MOVINGAI_EXTENSIONS + NPY_EXTENSIONS
    return f"unknown map file extension {ext!r} (known: {', '.join(known)})"


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _finite(x) -> bool:
    """math.isfinite, False (not OverflowError) for ints beyond float."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _fmt_number(x) -> str:
    return repr(int(x)) if float(x).is_integer() else repr(float(x))


def _resolution_arg(path: Path, resolution) -> float | None:
    if resolution is None:
        return None
    try:
        return check_resolution(resolution)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _origin_arg(path: Path, origin) -> tuple[float, float] | None:
    if origin is None:
        return None
    try:
        return check_origin(origin)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _check_size(path: Path, h: int, w: int) -> None:
    if h < 1 or w < 1:
        raise ValueError(f"{path}: map has zero size ({h} x {w} cells)")
    if h * w > MAX_PIXELS:
        raise ValueError(
            f"{path}: map of {w} x {h} = {w * h} pixels exceeds the limit of "
            f"{MAX_PIXELS} pixels (possible decompression bomb)"
        )
    if max(h, w) > MAX_MAP_SIDE:
        raise ValueError(
            f"{path}: map of {w} x {h} cells exceeds {MAX_MAP_SIDE} cells a "
            "side"
        )


def _parse_pixel(path: Path, name: str, value) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(_is_number(v) for v in value)
        or not all(_finite(v) for v in value)
    ):
        raise ValueError(
            f"{path}: {name} must be [column, row], two finite numbers, got "
            f"{value!r}"
        )
    return float(value[0]), float(value[1])


def _check_pixel_in_bounds(path: Path, name: str, px, h: int, w: int) -> None:
    if px is None:
        return
    col, row = px
    if not (0 <= col <= w - 1 and 0 <= row <= h - 1):
        raise ValueError(
            f"{path}: {name}={list(px)!r} lies outside the {w} x {h} image "
            "(column, row from the top-left)"
        )


def _as_occupancy(occupancy, what: str) -> np.ndarray:
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.size == 0:
        raise ValueError(
            f"{what}: occupancy must be a non-empty 2-D [H, W] grid, got "
            f"shape {occ.shape}"
        )
    if occ.dtype != bool:
        if not np.issubdtype(occ.dtype, np.integer) or not np.all(
            (occ == 0) | (occ == 1)
        ):
            raise ValueError(
                f"{what}: occupancy must be bool or 0/1 integers, got "
                f"{occ.dtype}"
            )
        occ = occ.astype(bool)
    return occ


# --------------------------------------------------------------------------
# ROS map_server YAML.


class NumberYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader that also reads exponent floats without a dot.

    PyYAML follows YAML 1.1, where `5e-2` and `1e3` are strings; ROS's
    map_server (yaml-cpp, YAML 1.2) reads them as numbers, and so do we,
    in map, sweep and option YAML alike.
    """


NumberYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def yaml_error_text(err: yaml.YAMLError) -> str:
    """One line for a YAML error: "line L, column C: problem (context)",
    1-based, without PyYAML's quoted excerpt of the text."""
    problem = getattr(err, "problem", None)
    if problem is None:
        return " ".join(str(err).split()) or type(err).__name__
    mark = getattr(err, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
    context = getattr(err, "context", None)
    return f"{where}{problem}" + (f" ({context})" if context else "")


def read_yaml_file(path: Path, loader=NumberYamlLoader):
    """Parses a YAML file.

    Raises:
      ValueError: naming the file for text that is not UTF-8 or not YAML
        (with the line and column of the problem).
    """
    try:
        return yaml.load(path.read_bytes().decode("utf-8"), Loader=loader)
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a UTF-8 text YAML file ({e})") from None
    except yaml.YAMLError as e:
        raise ValueError(
            f"{path}: malformed YAML: {yaml_error_text(e)}"
        ) from None


def _read_ros_yaml(path: Path) -> _RosMeta:
    doc = read_yaml_file(path)
    if not isinstance(doc, dict):
        raise ValueError(
            f"{path}: map YAML must be a mapping of keys, got "
            f"{type(doc).__name__}"
        )
    for key in ("image", "resolution"):
        if key not in doc:
            raise ValueError(f"{path}: missing required key {key!r}")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise ValueError(
            f"{path}: image must be a non-empty file name, got {image!r}"
        )
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path

    resolution = doc["resolution"]
    if not _is_number(resolution):
        raise ValueError(
            f"{path}: resolution must be a number, got {resolution!r}"
        )
    if not _finite(resolution) or resolution <= 0:
        raise ValueError(
            f"{path}: resolution={resolution!r} must be finite and > 0"
        )

    origin = doc.get("origin", [0.0, 0.0, 0.0])
    if (
        not isinstance(origin, list)
        or len(origin) not in (2, 3)
        or not all(_is_number(v) for v in origin)
        or not all(_finite(v) for v in origin)
    ):
        raise ValueError(
            f"{path}: origin must be [x, y, yaw], finite numbers, got "
            f"{origin!r}"
        )

    negate = doc.get("negate", 0)
    if isinstance(negate, bool):
        negate = int(negate)
    if not isinstance(negate, int) or negate not in (0, 1):
        raise ValueError(f"{path}: negate must be 0 or 1, got {negate!r}")

    thresholds = {}
    for key, default in (
        ("occupied_thresh", DEFAULT_OCCUPIED_THRESH),
        ("free_thresh", DEFAULT_FREE_THRESH),
    ):
        value = doc.get(key, default)
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            raise ValueError(
                f"{path}: {key} must be a number in [0, 1], got {value!r}"
            )
        thresholds[key] = float(value)
    if thresholds["free_thresh"] > thresholds["occupied_thresh"]:
        raise ValueError(
            f"{path}: free_thresh={thresholds['free_thresh']!r} exceeds "
            f"occupied_thresh={thresholds['occupied_thresh']!r}"
        )

    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise ValueError(f"{path}: mode must be one of {MODES}, got {mode!r}")

    refs = {}
    for key in ("reference_start", "reference_goal"):
        refs[key] = _parse_pixel(path, key, doc[key]) if key in doc else None
    if (refs["reference_start"] is None) != (refs["reference_goal"] is None):
        raise ValueError(
            f"{path}: give both reference_start and reference_goal or neither"
        )
    return _RosMeta(
        image=image_path,
        resolution=float(resolution),
        origin=(float(origin[0]), float(origin[1])),
        negate=bool(negate),
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
        mode=mode,
        reference_start=refs["reference_start"],
        reference_goal=refs["reference_goal"],
    )


# --------------------------------------------------------------------------
# Images.


def _open_image(path: Path, f) -> Image.Image:
    """Opens an image lazily (header only), keeping PIL's warnings quiet."""
    try:
        # PIL warns above its own pixel limit (and raises above twice it);
        # MAX_PIXELS is checked explicitly from the header instead.
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            return Image.open(f)
    except Image.DecompressionBombError as e:
        raise ValueError(
            f"{path}: image exceeds the pixel limit (possible decompression "
            f"bomb): {e}"
        ) from None
    except Image.UnidentifiedImageError:
        raise ValueError(
            f"{path}: cannot open image: not an image of a known format, or "
            "its header is corrupted"
        ) from None
    except (OSError, SyntaxError, ValueError, EOFError) as e:
        raise ValueError(f"{path}: cannot open image: {e}") from None


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image from its header, validated."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: map image not found")
    with open(path, "rb") as f, _open_image(path, f) as im:
        w, h = im.size
    _check_size(path, h, w)
    return w, h


def _read_image(path: Path) -> tuple[np.ndarray, bool]:
    """Decodes an image after checking its size from the header.

    Returns:
      (pixels, has_alpha): [H, W] or [H, W, C] float64 in 0..255, the last
      channel being alpha when `has_alpha`.
    """
    if not path.is_file():
        raise FileNotFoundError(f"{path}: map image not found")
    with open(path, "rb") as f, _open_image(path, f) as im:
        w, h = im.size
        _check_size(path, h, w)
        try:
            im.load()
            return _image_array(im)
        except (OSError, SyntaxError, ValueError, EOFError) as e:
            raise ValueError(
                f"{path}: cannot decode or convert image: {e}"
            ) from None


def grey_values(
    pixels: np.ndarray, has_alpha: bool = False, mode: str = "trinary"
) -> tuple[np.ndarray, np.ndarray | None]:
    """Per-pixel grey value and alpha, as map_server computes them.

    map_server averages all channels in trinary mode (alpha included) and the
    colour channels only in scale and raw modes.

    Args:
      pixels: [H, W] or [H, W, C] array of 0..255 values; with `has_alpha`
        the last channel is alpha.
      has_alpha: whether the last channel is alpha.
      mode: ``"trinary"``, ``"scale"`` or ``"raw"``.

    Returns:
      (values, alpha): [H, W] float64 grey values and [H, W] float64 alpha
      (None without an alpha channel).
    """
    arr = np.asarray(pixels, np.float64)
    if arr.ndim == 2:
        return arr, None
    if not has_alpha:
        return arr.mean(axis=-1), None
    alpha = arr[..., -1]
    if mode == "trinary":
        return arr.mean(axis=-1), alpha
    return arr[..., :-1].mean(axis=-1), alpha


def _image_array(im: Image.Image) -> tuple[np.ndarray, bool]:
    """Pixel array ([H, W] or [H, W, C], 0..255) and whether it has alpha."""
    mode = im.mode
    if mode == "1":
        im = im.convert("L")
    elif mode in ("I;16", "I;16L", "I;16B", "I;16N", "I"):
        # 16-bit greyscale, scaled to 0..255.
        arr = np.asarray(im).astype(np.float64) / 257.0
        return np.clip(arr, 0.0, 255.0), False
    elif mode == "F":
        raise ValueError("floating-point images are not supported")
    elif mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
    elif mode in ("PA", "RGBa", "RGBA"):
        im = im.convert("RGBA")
    elif mode in ("La", "LA"):
        im = im.convert("LA")
    elif mode != "L" and mode != "RGB":
        im = im.convert("RGB")
    arr = np.asarray(im).astype(np.float64)
    return arr, im.mode in ("LA", "RGBA")


# --------------------------------------------------------------------------
# MovingAI .map and .npy.


def _read_movingai(path: Path) -> np.ndarray:
    """Occupancy of a MovingAI benchmark map (True = blocked)."""
    try:
        text = path.read_bytes().decode("ascii")
    except UnicodeDecodeError as e:
        raise ValueError(
            f"{path}: MovingAI map is not ASCII text ({e})"
        ) from None
    lines = text.splitlines()
    if len(lines) < 4:
        raise ValueError(
            f"{path}: malformed MovingAI header: expected 'type', 'height', "
            f"'width' and 'map' lines, got {len(lines)} lines"
        )
    header: dict[str, str] = {}
    for i, line in enumerate(lines[:3]):
        parts = line.split()
        if len(parts) != 2 or parts[0] not in ("type", "height", "width"):
            raise ValueError(
                f"{path}: malformed MovingAI header line {i + 1}: {line!r} "
                "(expected 'type <name>', 'height <H>' or 'width <W>')"
            )
        if parts[0] in header:
            raise ValueError(
                f"{path}: malformed MovingAI header: repeated {parts[0]!r}"
            )
        header[parts[0]] = parts[1]
    if lines[0].split()[0] != "type":
        raise ValueError(
            f"{path}: malformed MovingAI header: line 1 must be 'type ...', "
            f"got {lines[0]!r}"
        )
    if lines[3].strip() != "map":
        raise ValueError(
            f"{path}: malformed MovingAI header line 4: expected 'map', got "
            f"{lines[3]!r}"
        )
    dims = {}
    for key in ("height", "width"):
        value = header[key]
        if not value.isdigit():
            raise ValueError(
                f"{path}: malformed MovingAI header: {key} must be a "
                f"non-negative integer, got {value!r}"
            )
        dims[key] = int(value)
    h, w = dims["height"], dims["width"]
    _check_size(path, h, w)
    rows = lines[4:]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != h:
        raise ValueError(
            f"{path}: MovingAI map has {len(rows)} rows, header says height {h}"
        )
    for i, row in enumerate(rows):
        if len(row) != w:
            raise ValueError(
                f"{path}: MovingAI row {i} has {len(row)} characters, header "
                f"says width {w}"
            )
    grid = np.frombuffer("".join(rows).encode("ascii"), np.uint8)
    grid = grid.reshape(h, w)
    # 0 = passable, 1 = blocked, 2 = not a MovingAI terrain character.
    table = np.full(256, 2, np.uint8)
    table[np.frombuffer(MOVINGAI_PASSABLE.encode(), np.uint8)] = 0
    table[np.frombuffer(MOVINGAI_BLOCKED.encode(), np.uint8)] = 1
    codes = table[grid]
    bad = np.argwhere(codes == 2)
    if bad.size:
        r, c = bad[0]
        raise ValueError(
            f"{path}: unknown MovingAI terrain character {chr(grid[r, c])!r} "
            f"at row {r}, column {c} (passable: {MOVINGAI_PASSABLE!r}, "
            f"blocked: {MOVINGAI_BLOCKED!r})"
        )
    return codes == 1


def _read_npy(path: Path) -> np.ndarray:
    """Occupancy from a 2-D bool or 0/1 integer .npy array."""
    # Read the header first, so that a huge or object array is never loaded.
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    except (ValueError, OSError, SyntaxError, EOFError) as e:
        raise ValueError(f"{path}: not a valid .npy file: {e}") from None
    if len(shape) != 2:
        raise ValueError(
            f"{path}: .npy map must be a 2-D [H, W] array, got shape {shape}"
        )
    if dtype != np.bool_ and not np.issubdtype(dtype, np.integer):
        raise ValueError(
            f"{path}: .npy map must be bool or 0/1 integers, got dtype {dtype}"
        )
    _check_size(path, shape[0], shape[1])
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ValueError(f"{path}: cannot read .npy array: {e}") from None
    if arr.dtype != np.bool_:
        if not np.all((arr == 0) | (arr == 1)):
            raise ValueError(
                f"{path}: integer .npy map must hold only 0 and 1, got values "
                f"in [{arr.min()}, {arr.max()}]"
            )
        arr = arr != 0
    return np.ascontiguousarray(arr)
