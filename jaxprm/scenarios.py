"""MovingAI benchmark scenarios (``.scen`` files, version 1).

A scenario file of the MovingAI grid benchmarks (Sturtevant, "Benchmarks for
Grid-Based Pathfinding", IEEE TCIAIG 4(2), 2012;
https://movingai.com/benchmarks/formats.html) lists start/goal problems on a
``.map`` file, one per line after a ``version 1`` header::

    version 1
    0	arena.map	49	49	1	11	1	12	1

The nine fields are: bucket, map file, map width, map height, start x, start
y, goal x, goal y and the optimal length. x is the column and y the row,
counted from the top-left cell; the optimal length is that of an
eight-connected grid path without corner cutting (diagonal moves cost
sqrt(2)), in cells. Fields are separated by tabs (by whitespace if a line has
no tab, so map names with spaces need tabs).

`load_scenarios` parses and validates a file; `scenario_problem` turns one
scenario into world coordinates on its loaded map (cell centres, metres):

    scenarios = load_scenarios("arena.map.scen")
    start_xy, goal_xy, optimal_m = scenario_problem(scenarios[0], grid_map)

Our planner returns any-angle paths, so its length can be shorter than the
grid optimum: a ratio below 1 is possible and not an error.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .map_files import file_path
from .maps import GridMap


class Scenario(NamedTuple):
    """One problem of a MovingAI scenario file.

    Attributes:
      bucket: the file's difficulty bucket (int, >= 0).
      map_name: the map file named by the line, as written.
      width: map width in cells, as the line states it.
      height: map height in cells, as the line states it.
      start_px: (column, row) start cell from the top-left.
      goal_px: (column, row) goal cell from the top-left.
      optimal_length: eight-connected grid optimum, cells (float).
      line: 1-based line number in the file.
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start_px: tuple[int, int]
    goal_px: tuple[int, int]
    optimal_length: float
    line: int


def load_scenarios(path) -> list[Scenario]:
    """Parses a version-1 MovingAI ``.scen`` file.

    Args:
      path: the scenario file.

    Returns:
      The scenarios in file order (blank lines skipped).

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: naming the file and line for a missing or unsupported
        version header, a line without nine fields, a non-integer bucket,
        size or coordinate, a coordinate outside the stated map size, or an
        optimal length that is not a finite number >= 0.

    Examples:
      >>> import pathlib, tempfile
      >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.scen"
      >>> _ = p.write_text("version 1\\n0 a.map 4 3 0 0 3 2 3.8284\\n")
      >>> load_scenarios(p)[0].goal_px
      (3, 2)
    """
    path = file_path(path, "scenario")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such scenario file")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a BOM is dropped
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: scenario file is not text ({e})") from None
    # Lines end at \n (or \r\n) only, so line numbers are the file's.
    lines = text.split("\n")
    lines = [s[:-1] if s.endswith("\r") else s for s in lines]
    first = next((i for i, s in enumerate(lines) if s.strip()), None)
    if first is None:
        raise ValueError(f"{path}: empty scenario file")
    header = lines[first].split()
    if len(header) != 2 or header[0].lower() != "version":
        raise ValueError(
            f"{path}:{first + 1}: expected a 'version 1' header, got "
            f"{lines[first]!r}"
        )
    try:
        version = float(header[1])
    except ValueError:
        version = math.nan
    if version != 1.0:
        raise ValueError(
            f"{path}:{first + 1}: unsupported scenario version "
            f"{header[1]!r} (only version 1 is read)"
        )
    out = []
    for i in range(first + 1, len(lines)):
        if lines[i].strip():
            out.append(_parse_line(path, i + 1, lines[i]))
    return out


def _parse_line(path: Path, number: int, text: str) -> Scenario:
    where = f"{path}:{number}"
    if "\t" in text:
        fields = [f.strip() for f in text.strip("\r\n").split("\t")]
        while fields and not fields[-1]:
            fields.pop()
    else:
        fields = text.split()
    if len(fields) != 9:
        raise ValueError(
            f"{where}: expected 9 fields (bucket, map, width, height, start "
            f"x, start y, goal x, goal y, optimal length), got {len(fields)}: "
            f"{text!r}"
        )
    names = (
        "bucket",
        None,
        "width",
        "height",
        "start x",
        "start y",
        "goal x",
        "goal y",
    )
    ints = {}
    for name, value in zip(names, fields[:8], strict=True):
        if name is None:
            continue
        if not (value.isascii() and value.isdigit()):
            raise ValueError(
                f"{where}: {name} must be a non-negative integer, got {value!r}"
            )
        ints[name] = int(value)
    map_name = fields[1]
    if not map_name:
        raise ValueError(f"{where}: empty map name")
    w, h = ints["width"], ints["height"]
    if w < 1 or h < 1:
        raise ValueError(f"{where}: map size {w} x {h} must be positive")
    for end in ("start", "goal"):
        x, y = ints[f"{end} x"], ints[f"{end} y"]
        if x >= w or y >= h:
            raise ValueError(
                f"{where}: {end} ({x}, {y}) lies outside the {w} x {h} map"
            )
    try:
        optimal = float(fields[8])
    except ValueError:
        optimal = math.nan
    if not (math.isfinite(optimal) and optimal >= 0.0):
        raise ValueError(
            f"{where}: optimal length must be a finite number >= 0, got "
            f"{fields[8]!r}"
        )
    return Scenario(
        bucket=ints["bucket"],
        map_name=map_name,
        width=w,
        height=h,
        start_px=(ints["start x"], ints["start y"]),
        goal_px=(ints["goal x"], ints["goal y"]),
        optimal_length=optimal,
        line=number,
    )


def resolve_map(scenario: Scenario, scen_path) -> Path:
    """Finds the map file a scenario names, relative to its ``.scen`` file.

    Tries the name as written, relative to the scenario file's folder, then
    its base name in that folder.

    Args:
      scenario: a parsed scenario.
      scen_path: the scenario file it came from.

    Returns:
      The map file's path.

    Raises:
      FileNotFoundError: if neither candidate exists.
    """
    folder = Path(scen_path).parent
    name = scenario.map_name.replace("\\", "/")
    candidates = [folder / name, folder / os.path.basename(name)]
    for c in candidates:
        if c.is_file():
            return c
    tried = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"{scen_path}:{scenario.line}: map {scenario.map_name!r} not found "
        f"(tried {tried}); pass the map explicitly"
    )


def scenario_problem(
    scenario: Scenario, grid_map: GridMap
) -> tuple[np.ndarray, np.ndarray, float]:
    """A scenario's start, goal and optimal length in world metres.

    Args:
      scenario: a parsed scenario.
      grid_map: its (single) map, loaded with the wanted resolution.

    Returns:
      (start_xy [2] float64, goal_xy [2] float64, optimal length in metres):
      the cell centres x = x0 + (col + 0.5) res, y = y0 + (H - row - 0.5)
      res, and the optimal length times the resolution.

    Raises:
      ValueError: if the map's size is not the one the scenario states.
    """
    h, w = grid_map.shape
    if (w, h) != (scenario.width, scenario.height):
        raise ValueError(
            f"scenario line {scenario.line} ({scenario.map_name}) states a "
            f"{scenario.width} x {scenario.height} map, but the map is "
            f"{w} x {h}"
        )
    res = float(np.asarray(grid_map.resolution))
    x0, y0 = (float(v) for v in np.asarray(grid_map.origin))

    def to_world(px):
        col, row = px
        return np.array(
            [x0 + (col + 0.5) * res, y0 + (h - row - 0.5) * res], np.float64
        )

    return (
        to_world(scenario.start_px),
        to_world(scenario.goal_px),
        scenario.optimal_length * res,
    )
