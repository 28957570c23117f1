"""Resumable batched parameter sweeps, written to one CSV row per plan.

A sweep is the product of maps x start/goal problems x static
configurations (method, N, k_max, heuristic, extra `PlannerConfig` options)
x traced parameters (k, radius, eta, mu, corridor fraction and width, score
weight) x seeds. Each static configuration on each map is compiled once
and all its rows are planned by batched `plan_batch` calls of `chunk_size`
problems (the last chunk is padded by repeating its last problem, so it
reuses the compile; the padding is dropped). The canonical loop:

    spec = SweepSpec(maps=["maps/warehouse.yaml"], nodes=[500, 1000],
                     k=[5, 10], seeds=12, out="runs/demo")
    csv_path = run_sweep(spec)        # DIR/results.csv
    # killed? run it again: finished rows are skipped, none recomputed.

Row identity and seeds. A row is identified by all its inputs (the
`INPUT_COLUMNS`); `row_id` is a hash of them. Row seed s plans with the key
`jax.random.fold_in(jax.random.key(base_seed), s)`, so a row's result does
not depend on the chunking or its position in a batch (the planner gives the
same result for a key alone or in any batch). Rows that differ only in
their problem or traced parameters share the key of their seed (common
random numbers, as the paper repeats "with identical maps and random
seeds").

k and the compile. By default each k is its own static configuration with
k_max = k: a traced k below k_max would pick from a different candidate
pool (`top_k` over another K) and give other roadmaps than k_max = k. With
`share_k_compile=True` all k of one N share one compile with k_max = the
largest k, and the rows record that k_max (they are different rows).

Durability. The results file is rewritten whole, atomically (a temporary
file in the same folder, fsync, `os.replace`), after every chunk, and each
row's final path is written first, atomically, to `DIR/paths/<row_id>.npy`.
A `kill -9` at any moment leaves either the previous or the next complete
file: no torn rows, no duplicates. On start an existing file is validated
(header, field counts, each `row_id` against its inputs, no duplicates); a
file that fails is reported with a ValueError, never appended to. A lock
(`DIR/.sweep.lock`, `fcntl.flock`, released by the OS when the process
dies) keeps two sweeps from writing one folder.

Maps. Rows name their map by the path given (normalised, so
"./maps/a.yaml" is "maps/a.yaml"). `DIR/maps.json` records, for each map
name, the file it resolved to and a SHA-256 digest of the loaded map
(occupancy, resolution, origin). A resumed run refuses a map whose
digest changed (the file was edited, or the name now finds another
file: its rows would be kept for a different map) and a name that
resolves to a file the folder already knows under another name (its
rows would be planned again under the new name).

Timing columns. `chunk_wall_s` is the wall time of the batched call that
planned the row's chunk (host validation, device run and transfer back, no
compile); `time_per_plan_s` is that divided by the chunk's real (unpadded)
plans, an amortised figure, not a single-plan latency.
`compile_s` is the time to trace and compile the configuration (with a
persistent compilation cache: to trace and load it), paid before the chunk
and recorded on the rows of the first chunk a process ran for it (0 on the
others): the first call of that chunk compiles and runs, a second call is
timed, and `compile_s` is the first call's time minus the second's.

Devices and processes. Each chunk is sharded over the process's devices
(`plan_batch(..., mesh=...)`; default all of them), which changes no
result; `--cpu-devices N` makes N host CPU devices of a CPU's cores.
With several processes (`jaxprm sweep --distributed`, which calls
`jax.distributed.initialize`), process i of n plans the rows at positions
i, i + n, i + 2n, ... of every static configuration and writes them to its
own folder `DIR/process-i-of-n/` (its own results file, lock and paths);
the chunk size is that of a single-process run, so every row is planned by
the same compiled program either way. `jaxprm report DIR` (or the shard
files) merges the shards into `DIR/merged.csv`.

Bitwise reproducibility. A resumed sweep plans its remaining rows in the
same chunks and batch size as an uninterrupted one, so its results are
identical. Another `chunk_size` compiles another batch size, and XLA may
then round a float differently (one float32 ulp of `cost` has been seen).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import datetime
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np
import yaml

from . import planner, sharding, xla_options
from .map_files import (
    NumberYamlLoader,
    load_map,
    read_yaml_file,
    reference_problem,
    yaml_error_text,
)
from .planner import PlannerConfig, Status, plan_batch

RESULTS_NAME = "results.csv"
PATHS_DIR = "paths"
MAPS_NAME = "maps.json"
LOCK_NAME = ".sweep.lock"

# The inputs of a row, in column order; together they are its identity.
INPUT_COLUMNS = (
    "map",
    "problem",
    "bucket",
    "optimal_length",
    "method",
    "heuristic",
    "options",
    "n_nodes",
    "k_max",
    "k",
    "base_seed",
    "seed",
    "start_x",
    "start_y",
    "goal_x",
    "goal_y",
    "radius",
    "eta",
    "mu",
    "corridor_fraction",
    "corridor_width",
    "score_weight",
)
KEY_COLUMN = "row_id"
# Computed from the metrics: Status bit names, length / optimal_length.
DERIVED_COLUMNS = ("status_names", "length_ratio")
# How and when a row ran: excluded when results are compared or merged.
RUN_COLUMNS = (
    "batch_size",
    "chunk_plans",
    "chunk_wall_s",
    "time_per_plan_s",
    "compile_s",
    "device",
    "finished_utc",
)
TIMING_COLUMNS = ("chunk_wall_s", "time_per_plan_s", "compile_s")

# Traced parameter grids of a spec, with their `plan_batch` keyword names.
TRACED = (
    "radius",
    "eta",
    "mu",
    "corridor_fraction",
    "corridor_width",
    "score_weight",
)
# PlannerConfig fields a spec sets itself (not through `options`).
_OWN_CONFIG_FIELDS = ("n_nodes", "k_max", "method", "heuristic")


@dataclasses.dataclass
class SweepSpec:
    """What a sweep runs. Lists are grids: the sweep is their product.

    Each grid (maps, methods, nodes, k, seeds, heuristics, the traced
    parameters and the start/goal pairs) names a value once: a repeated
    one would repeat rows, so it raises ValueError. Paths are relative to
    the working directory. Every field is also a key of a sweep YAML file
    (`load_sweep_yaml`).

    Attributes:
      maps: map files (anything `load_map` reads). May be empty with
        `scen`: the maps it names are then found beside the scenario file.
      methods: planner methods (`jaxprm.planner.METHODS`).
      nodes: N values (static).
      k: neighbour counts (with `share_k_compile` traced, else static).
      seeds: R (seeds 0 .. R-1) or an explicit list of seeds (ints >= 0).
      base_seed: the key every row seed is folded into.
      heuristics: A* heuristics (static; PRM ignores it).
      radius: robot radii, metres (traced).
      eta: heuristic weights >= 1 (traced).
      mu: clearance potential weights >= 0 (traced).
      corridor_fraction: corridor node shares in [0, 1] (traced).
      corridor_width: corridor widths, metres; None means the planner's
        default, a quarter of the start-goal distance (traced).
      score_weight: Eq. 1 weights (traced).
      pairs_px: start/goal problems as (start col, start row, goal col,
        goal row) pixels from the top-left, cell centres; on every map.
      pairs_world: problems as (start x, start y, goal x, goal y) metres;
        on every map.
      scen: a MovingAI ``.scen`` file (`jaxprm.scenarios`); its problems run
        on the maps it names (only those in `maps` when `maps` is given).
      scen_limit: run only the first this many scenarios of each map.
      options: extra static `PlannerConfig` fields for every configuration
        (e.g. ``{"k_rule": "paper", "path_capacity": 256}``).
      share_k_compile: one compile per N with k_max = max k (see module
        docstring); default False (k_max = k).
      chunk_size: problems per batched call (static: one compile per size).
      out: output folder (holds results.csv, paths/, spec-*.yaml).
      save_paths: write each row's final path to paths/<row_id>.npy.
      compile_cache: folder for JAX's persistent compilation cache, or None.

    Without `pairs_px`, `pairs_world` and `scen`, each map's reference
    problem (`jaxprm.map_files.reference_problem`) is used.
    """

    maps: Sequence[str] = ()
    methods: Sequence[str] = ("astar-prm", "prm")
    nodes: Sequence[int] = (1000,)
    k: Sequence[int] = (10,)
    seeds: int | Sequence[int] = 12
    base_seed: int = 0
    heuristics: Sequence[str] = ("euclidean",)
    radius: Sequence[float] = (0.5,)
    eta: Sequence[float] = (1.0,)
    mu: Sequence[float] = (0.0,)
    corridor_fraction: Sequence[float] = (0.7,)
    corridor_width: Sequence[float | None] = (None,)
    score_weight: Sequence[float] = (0.5,)
    pairs_px: Sequence[Sequence[float]] = ()
    pairs_world: Sequence[Sequence[float]] = ()
    scen: str | None = None
    scen_limit: int | None = None
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    share_k_compile: bool = False
    chunk_size: int = 256
    out: str | None = None
    save_paths: bool = True
    compile_cache: str | None = None

    def __post_init__(self):
        for name in ("maps", "methods", "heuristics"):
            setattr(self, name, _str_list(name, getattr(self, name)))
        # One spelling per file, so that a row's identity does not depend
        # on how its map was named ("./maps/a.yaml" is "maps/a.yaml").
        self.maps = tuple(os.path.normpath(m) for m in self.maps)
        for name in ("nodes", "k"):
            setattr(self, name, _int_list(name, getattr(self, name), lo=1))
        if isinstance(self.seeds, int | np.integer) and not isinstance(
            self.seeds, bool
        ):
            if not 1 <= self.seeds <= 2**32:
                raise ValueError(
                    f"seeds={self.seeds} must be in [1, 2**32] (seeds are "
                    "32-bit)"
                )
            self.seeds = tuple(range(int(self.seeds)))
        else:
            self.seeds = _int_list("seeds", self.seeds, lo=0, hi=2**32 - 1)
        self.base_seed = _int("base_seed", self.base_seed, 0, 2**32 - 1)
        for name in TRACED:
            setattr(
                self,
                name,
                _float_list(
                    name,
                    getattr(self, name),
                    allow_none=name == "corridor_width",
                ),
            )
        # A repeated grid value repeats rows: same inputs, same row_id, and a
        # results file that fails its own validation. A repeated problem
        # would be distinct rows (problems are labelled by position), but
        # the same plans twice, counted twice in a report: also refused.
        for name in ("methods", "heuristics", "nodes", "k", "seeds"):
            _no_duplicates(name, getattr(self, name))
        # One file named twice (a.yaml, ./sub/../a.yaml, its absolute path).
        _no_duplicates(
            "maps", [str(Path(m).resolve()) for m in self.maps], self.maps
        )
        for name in TRACED:
            _no_duplicates(name, getattr(self, name))
        self.pairs_px = _pairs("pairs_px", self.pairs_px)
        self.pairs_world = _pairs("pairs_world", self.pairs_world)
        for name in ("pairs_px", "pairs_world"):
            _no_duplicates(name, getattr(self, name))
        if self.scen is not None:
            self.scen = os.path.normpath(os.fspath(self.scen))
        if self.scen_limit is not None:
            self.scen_limit = _int("scen_limit", self.scen_limit, 1)
        if self.options is None:
            self.options = {}
        if not isinstance(self.options, dict):
            raise ValueError(
                f"options must be a mapping of PlannerConfig fields, got "
                f"{self.options!r}"
            )
        self.options = dict(self.options)
        if "compiler_options" in self.options:
            # Plain data for the spec's YAML and the rows' options column.
            given = self.options["compiler_options"]
            pairs = xla_options.as_option_pairs(given)
            self.options["compiler_options"] = dict(pairs)
        self.share_k_compile = _bool("share_k_compile", self.share_k_compile)
        self.save_paths = _bool("save_paths", self.save_paths)
        self.chunk_size = _int("chunk_size", self.chunk_size, 1)
        if self.out is not None:
            self.out = str(self.out)
        if self.compile_cache is not None:
            self.compile_cache = str(self.compile_cache)

    def check(self) -> None:
        """Raises ValueError for anything that would fail during the run."""
        unknown = [m for m in self.methods if m not in planner.METHODS]
        if unknown:
            raise ValueError(
                f"unknown method(s) {unknown}; valid methods: "
                f"{list(planner.METHODS)}"
            )
        bad = [h for h in self.heuristics if h not in planner.HEURISTICS]
        if bad:
            raise ValueError(
                f"unknown heuristic(s) {bad}; valid heuristics: "
                f"{list(planner.HEURISTICS)}"
            )
        fields = {f.name for f in dataclasses.fields(PlannerConfig)}
        wrong = sorted(
            k
            for k in self.options
            if k not in fields or k in _OWN_CONFIG_FIELDS
        )
        if wrong:
            allowed = sorted(fields - set(_OWN_CONFIG_FIELDS))
            raise ValueError(
                f"unknown or reserved options {wrong}; options may set "
                f"{allowed} (methods, nodes, k and heuristics have their own "
                "keys)"
            )
        if not self.maps and self.scen is None:
            raise ValueError("no maps: give maps (--map) or a scenario file")
        if not self.out:
            raise ValueError("no output folder: give out (--out DIR)")
        for name in ("out", "compile_cache"):
            problem = folder_problem(getattr(self, name))
            if problem:
                raise ValueError(f"{name}={getattr(self, name)}: {problem}")
        for name, lo, hi in (
            ("radius", 0.0, None),
            ("eta", 1.0, None),
            ("mu", 0.0, None),
            ("corridor_fraction", 0.0, 1.0),
            ("score_weight", 0.0, None),
        ):
            for v in getattr(self, name):
                if (
                    v is None
                    or not math.isfinite(v)
                    or v < lo
                    or (hi is not None and v > hi)
                ):
                    rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
                    raise ValueError(f"{name}={v!r} must be finite and {rng}")
        for v in self.corridor_width:
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(
                    f"corridor_width={v!r} must be None or finite and > 0"
                )
        self.configs()  # PlannerConfig validates each one.

    def configs(self) -> list[PlannerConfig]:
        """The static configurations, in run order (built and validated)."""
        out = []
        for method, n, heuristic in itertools.product(
            self.methods, self.nodes, self.heuristics
        ):
            for k_max in self.k_max_values(n):
                out.append(
                    PlannerConfig(
                        n_nodes=n,
                        k_max=k_max,
                        method=method,
                        heuristic=heuristic,
                        **self.options,
                    )
                )
        return out

    def k_max_values(self, n: int) -> list[int]:
        """The k_max values compiled for N = n."""
        if self.share_k_compile:
            return [max(self.k)]
        return list(self.k)

    def k_values(self, k_max: int) -> list[int]:
        """The traced k values run under one k_max."""
        if self.share_k_compile:
            return list(self.k)
        return [k_max]

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain YAML-ready data."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                v = [list(x) if isinstance(x, tuple) else x for x in v]
            out[f.name] = v
        return out


def folder_problem(path) -> str | None:
    """Why `path` cannot become a folder ("F exists and is not a folder",
    for it or its nearest existing parent F), or None (also for None)."""
    if path is None:
        return None
    path = Path(path)
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        return f"{existing} exists and is not a folder"
    return None


def _no_duplicates(name, values, given=None) -> None:
    """Raises ValueError naming `name` and the first value given twice.

    given: the values as the user wrote them, for the message (default
    `values`).
    """
    given = values if given is None else given
    seen = set()
    for v, shown in zip(values, given, strict=True):
        # 0.0 == -0.0 and 1 == 1.0: one value, whatever its spelling.
        if v in seen:
            raise ValueError(
                f"{name}={list(given)} repeats {shown!r}; each value of a "
                "grid must be given once"
            )
        seen.add(v)


def _str_list(name, value) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of strings, got {value!r}")
    for v in value:
        if not isinstance(v, str | os.PathLike):
            raise ValueError(f"{name} must be a list of strings, got {v!r}")
    return tuple(os.fspath(v) for v in value)


def _int(name, value, lo=None, hi=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}={value!r} must be an integer")
    value = int(value)
    if lo is not None and value < lo:
        raise ValueError(f"{name}={value} must be >= {lo}")
    if hi is not None and value > hi:
        raise ValueError(f"{name}={value} must be <= {hi}")
    return value


def _bool(name, value) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}={value!r} must be true or false")
    return bool(value)


def _int_list(name, value, lo=None, hi=None) -> tuple[int, ...]:
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        value = [value]
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of integers, got {value!r}")
    if not value:
        raise ValueError(f"{name} must not be empty")
    return tuple(_int(name, v, lo, hi) for v in value)


def _float_list(name, value, allow_none=False) -> tuple:
    if value is None or isinstance(value, int | float | np.number):
        value = [value]
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of numbers, got {value!r}")
    if not value:
        raise ValueError(f"{name} must not be empty")
    out = []
    for v in value:
        if v is None and allow_none:
            out.append(None)
        elif isinstance(v, int | float | np.number) and not isinstance(v, bool):
            try:
                out.append(float(v))
            except OverflowError:
                raise ValueError(
                    f"{name} value {v!r} is out of range"
                ) from None
        else:
            raise ValueError(f"{name} must be a list of numbers, got {v!r}")
    return tuple(out)


def _pairs(name, value) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ValueError(f"{name} must be a list of 4-number lists")
    out = []
    for v in value:
        if isinstance(v, str):
            v = v.replace(",", " ").split()
        try:
            p = tuple(float(x) for x in v)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(
                f"{name} entry {v!r} must be 4 numbers (start then goal)"
            ) from None
        if len(p) != 4 or not all(math.isfinite(x) for x in p):
            raise ValueError(
                f"{name} entry {v!r} must be 4 finite numbers (start then goal)"
            )
        out.append(p)
    return tuple(out)


def load_sweep_yaml(path) -> SweepSpec:
    """Reads a sweep description; its keys are the `SweepSpec` fields.

    Example file::

        maps: [maps/warehouse.yaml]
        methods: [astar-prm, prm]
        nodes: [500, 1000, 3000]
        k: [5, 10, 20]
        seeds: 12
        heuristics: [manhattan]
        out: runs/paper

    A scalar is accepted where a list is expected (``nodes: 1000``).

    Args:
      path: the YAML file.

    Returns:
      The `SweepSpec` (not yet checked against the planner; `run_sweep`
      does that).

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: naming the file for YAML that is not a mapping, unknown
        keys (all named) or bad values.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such sweep file")
    data = read_yaml_file(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a sweep file must be a mapping of keys")
    fields = [f.name for f in dataclasses.fields(SweepSpec)]
    unknown = sorted(str(k) for k in data if k not in fields)
    if unknown:
        raise ValueError(
            f"{path}: unknown key(s) {unknown}; valid keys: {fields}"
        )
    try:
        return SweepSpec(**data)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


# ----------------------------------------------------------------------------
# Rows: formatting, identity, the results file.


def _fmt(value) -> str:
    """Canonical text of an input or metric value (round-trips exactly)."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, np.floating) and value.dtype != np.float64:
        return str(value)  # shortest text that round-trips in its dtype
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def row_key(row) -> tuple[str, ...]:
    """The identity of a row: its input columns' text, in column order."""
    return tuple(str(row[c]) for c in INPUT_COLUMNS)


def row_id(row) -> str:
    """A 20-hex-digit hash of `row_key` (names the row's path file)."""
    text = "\x1f".join(
        f"{c}={v}" for c, v in zip(INPUT_COLUMNS, row_key(row), strict=True)
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def results_header(metric_columns: Sequence[str]) -> list[str]:
    """The full CSV header for a list of planner metric columns."""
    return [
        *INPUT_COLUMNS,
        KEY_COLUMN,
        *metric_columns,
        *DERIVED_COLUMNS,
        *RUN_COLUMNS,
    ]


# Columns that hold a number (or nothing) in every row a sweep writes.
NUMERIC_INPUTS = frozenset(INPUT_COLUMNS) - {
    "map",
    "problem",
    "bucket",
    "method",
    "heuristic",
    "options",
}
NUMERIC_RUN_COLUMNS = frozenset(
    {
        "length_ratio",
        "batch_size",
        "chunk_plans",
        "chunk_wall_s",
        "time_per_plan_s",
        "compile_s",
    }
)


def _is_number_text(text: str) -> bool:
    if text == "":
        return True
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_results(path) -> tuple[list[str], list[dict[str, str]]]:
    """Reads and validates a results file.

    Args:
      path: a results CSV written by `run_sweep`.

    Returns:
      (header, rows): rows are dicts of column -> text, in file order.

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: naming the file for anything a sweep cannot have
        written: undecodable or unparseable text, a wrong header, a row with
        the wrong number of fields, a field of a numeric column that is not
        a number, a row whose `row_id` does not match its inputs, duplicate
        rows or a bad `success` value.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such results file")
    hint = "move it away or choose another output folder"

    def bad(msg):
        return ValueError(f"{path}: not a valid results file: {msg}; {hint}")

    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise bad(f"not UTF-8 text ({e})") from None
    try:
        records = list(csv.reader(io.StringIO(text, newline=""), strict=True))
    except csv.Error as e:
        raise bad(f"unparseable CSV ({e})") from None
    if not records:
        raise bad("empty file (no header)")
    header = records[0]
    n_in = len(INPUT_COLUMNS) + 1
    tail = [*DERIVED_COLUMNS, *RUN_COLUMNS]
    metrics = header[n_in : len(header) - len(tail)]
    if (
        header[:n_in] != [*INPUT_COLUMNS, KEY_COLUMN]
        or header[len(header) - len(tail) :] != tail
        or "success" not in metrics
        or "length" not in metrics
        or len(set(header)) != len(header)
    ):
        shown = ",".join(header)
        if len(shown) > 120:
            shown = shown[:117] + "..."
        raise bad(f"wrong header {shown!r}")
    if not text.endswith("\n"):
        raise bad("the last line is incomplete")
    numeric = [
        *(c for c in INPUT_COLUMNS if c in NUMERIC_INPUTS),
        *metrics,
        *(c for c in tail if c in NUMERIC_RUN_COLUMNS),
    ]
    rows = []
    seen: dict[str, int] = {}
    for line, rec in enumerate(records[1:], start=2):
        if len(rec) != len(header):
            raise bad(
                f"line {line} has {len(rec)} fields, the header {len(header)}"
            )
        row = dict(zip(header, rec, strict=True))
        for column in numeric:
            if not _is_number_text(row[column]):
                raise bad(
                    f"line {line}: {column}={row[column]!r} is not a number"
                )
        rid = row[KEY_COLUMN]
        if rid != row_id(row):
            raise bad(f"line {line}: row_id does not match the row's inputs")
        if rid in seen:
            raise bad(f"line {line} repeats the row of line {seen[rid]}")
        seen[rid] = line
        if row["success"] not in ("0", "1"):
            raise bad(f"line {line}: success={row['success']!r}")
        rows.append(row)
    return header, rows


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _atomic_write(path: Path, data: bytes, *, sync: bool = True) -> None:
    """Writes a file so that readers see the old or the new one, whole."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        if sync:
            os.fsync(f.fileno())
    os.replace(tmp, path)


def write_results(path, header: Sequence[str], rows) -> None:
    """Writes a whole results file atomically (temp file + `os.replace`).

    Args:
      path: the CSV file.
      header: its columns (`results_header`).
      rows: dicts with every header column.
    """
    path = Path(path)
    buf = io.StringIO(newline="")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([row[c] for c in header])
    _atomic_write(path, buf.getvalue().encode("utf-8"))
    _fsync_dir(path.parent)


def _save_path(folder: Path, rid: str, points: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, np.asarray(points, np.float32))
    # Ordered before the CSV's fsync + replace; a file without its row is
    # simply overwritten on the rerun.
    _atomic_write(folder / f"{rid}.npy", buf.getvalue(), sync=False)


def path_file(results_csv, rid: str) -> Path:
    """Where the final path of row `rid` of a results file is stored."""
    return Path(results_csv).parent / PATHS_DIR / f"{rid}.npy"


@contextlib.contextmanager
def _lock(folder: Path):
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(
                f"{folder}: another sweep is writing this folder"
            ) from None
        yield
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------
# Building the rows of a spec.


@dataclasses.dataclass
class _Problem:
    label: str
    start: np.ndarray  # [2] float64 metres
    goal: np.ndarray  # [2] float64 metres
    bucket: int | None = None
    optimal: float | None = None  # metres


@dataclasses.dataclass
class _Group:
    """Rows planned by one compiled function: one map, one config."""

    map_path: str
    config: PlannerConfig
    default_width: bool  # corridor_width None (planner default)
    rows: list[dict[str, str]]


def _px_to_world(grid_map, px) -> np.ndarray:
    h = grid_map.shape[0]
    res = float(np.asarray(grid_map.resolution))
    x0, y0 = (float(v) for v in np.asarray(grid_map.origin))
    col, row = px
    return np.array(
        [x0 + (col + 0.5) * res, y0 + (h - row - 0.5) * res], np.float64
    )


def _problems(spec: SweepSpec, maps: dict) -> dict[str, list[_Problem]]:
    """Start/goal problems of every map, in world metres."""
    from .scenarios import load_scenarios, resolve_map, scenario_problem

    out: dict[str, list[_Problem]] = {m: [] for m in spec.maps}
    if spec.scen is not None:
        scen_name = os.path.basename(spec.scen)
        by_base = {os.path.basename(m): m for m in spec.maps}
        counts: dict[str, int] = {}
        for sc in load_scenarios(spec.scen):
            if spec.maps:
                # MovingAI files written on Windows name maps `a\b.map`.
                base = os.path.basename(sc.map_name.replace("\\", "/"))
                m = by_base.get(base)
                if m is None:
                    continue
            else:
                m = os.fspath(resolve_map(sc, spec.scen))
                out.setdefault(m, [])
            if spec.scen_limit is not None and counts.get(m, 0) >= (
                spec.scen_limit
            ):
                continue
            counts[m] = counts.get(m, 0) + 1
            gm = _get_map(maps, m)
            try:
                s, g, opt = scenario_problem(sc, gm)
            except ValueError as e:
                raise ValueError(f"{spec.scen}: {e} ({m})") from None
            out[m].append(
                _Problem(f"scen:{scen_name}:{sc.line}", s, g, sc.bucket, opt)
            )
        if not counts:
            raise ValueError(
                f"{spec.scen}: no scenario is on the given maps "
                f"{list(spec.maps)}"
            )
    for m in list(out):
        gm = _get_map(maps, m)
        for i, p in enumerate(spec.pairs_px):
            out[m].append(
                _Problem(
                    f"px{i}",
                    _px_to_world(gm, p[:2]),
                    _px_to_world(gm, p[2:]),
                )
            )
        for i, p in enumerate(spec.pairs_world):
            out[m].append(
                _Problem(f"world{i}", np.array(p[:2]), np.array(p[2:]))
            )
        if not out[m] and spec.scen is not None:
            raise ValueError(
                f"{spec.scen}: no scenario is on map {m}; drop the map or "
                "give pairs_px / pairs_world for it"
            )
        if not out[m]:
            ref = reference_problem(m)
            if ref is None:
                raise ValueError(
                    f"{m}: the map defines no reference problem; give "
                    "pairs_px, pairs_world or a scenario file"
                )
            out[m].append(_Problem("reference", ref[0], ref[1]))
    return out


def _get_map(maps: dict, path: str):
    if path not in maps:
        maps[path] = load_map(path)
    return maps[path]


def build_groups(spec: SweepSpec, maps: dict | None = None) -> list[_Group]:
    """Every row of a spec, grouped by what one compile plans.

    Args:
      spec: a checked `SweepSpec`.
      maps: optional cache path -> `GridMap` (filled as maps load).

    Returns:
      The groups in run order; each row holds the `INPUT_COLUMNS` and
      `row_id` as text.
    """
    maps = {} if maps is None else maps
    problems = _problems(spec, maps)
    options = (
        json.dumps(spec.options, sort_keys=True, separators=(",", ":"))
        if spec.options
        else ""
    )
    groups = []
    for m, probs in problems.items():
        for config in spec.configs():
            for default_width in (True, False):
                widths = [
                    w
                    for w in spec.corridor_width
                    if (w is None) == default_width
                ]
                if not widths:
                    continue
                rows = []
                combos = itertools.product(
                    probs,
                    spec.k_values(config.k_max),
                    spec.radius,
                    spec.eta,
                    spec.mu,
                    spec.corridor_fraction,
                    widths,
                    spec.score_weight,
                    spec.seeds,
                )
                for p, k, r, eta, mu, frac, w, sw, seed in combos:
                    row = {
                        "map": m,
                        "problem": p.label,
                        "bucket": _fmt(p.bucket),
                        "optimal_length": _fmt(p.optimal),
                        "method": config.method,
                        "heuristic": config.heuristic,
                        "options": options,
                        "n_nodes": _fmt(config.n_nodes),
                        "k_max": _fmt(config.k_max),
                        "k": _fmt(k),
                        "base_seed": _fmt(spec.base_seed),
                        "seed": _fmt(seed),
                        "start_x": _fmt(float(p.start[0])),
                        "start_y": _fmt(float(p.start[1])),
                        "goal_x": _fmt(float(p.goal[0])),
                        "goal_y": _fmt(float(p.goal[1])),
                        "radius": _fmt(r),
                        "eta": _fmt(eta),
                        "mu": _fmt(mu),
                        "corridor_fraction": _fmt(frac),
                        "corridor_width": _fmt(w),
                        "score_weight": _fmt(sw),
                    }
                    row[KEY_COLUMN] = row_id(row)
                    rows.append(row)
                groups.append(_Group(m, config, default_width, rows))
    return groups


# ----------------------------------------------------------------------------
# Running.


@jax.jit
def _row_keys(base_seeds, seeds):
    """[B] typed keys fold_in(key(base_seed), seed), one per row."""
    return jax.vmap(lambda b, s: jax.random.fold_in(jax.random.key(b), s))(
        base_seeds, seeds
    )


def _batch_inputs(rows, default_width: bool):
    """Host arrays of a chunk: starts, goals, keys and keyword params."""
    col = lambda name, t: np.array([t(r[name]) for r in rows])  # noqa: E731
    starts = np.stack([col("start_x", float), col("start_y", float)], 1)
    goals = np.stack([col("goal_x", float), col("goal_y", float)], 1)
    keys = _row_keys(
        col("base_seed", int).astype(np.uint32),
        col("seed", int).astype(np.uint32),
    )
    params = {
        name: None
        if name == "corridor_width" and default_width
        else col(name, float)
        for name in TRACED
    }
    params["k"] = col("k", int)
    return starts, goals, keys, params


def _metric_columns(result) -> list[str]:
    """Names of the per-plan scalar fields of a batched `PlanResult`."""
    names = []
    for name in result._fields:
        value = getattr(result, name)
        if value is None or not hasattr(value, "ndim"):
            continue
        if np.ndim(value) == 1:
            names.append(name)
    return names


def _status_names(value: int) -> str:
    return "|".join(b.name for b in Status if value & b)


def _device() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '')}".rstrip(":")


# Configurations compiled in this process: (config, map shape, batch size,
# default width). The jit cache is process-wide, so this set is too.
_COMPILED: set = set()


class _Store:
    """The results file of one output folder, kept in memory."""

    def __init__(self, folder: Path):
        self.path = folder / RESULTS_NAME
        self.paths = folder / PATHS_DIR
        self.header: list[str] | None = None
        self.rows: list[dict[str, str]] = []
        if self.path.exists():
            self.header, self.rows = read_results(self.path)
        self.done = {r[KEY_COLUMN] for r in self.rows}

    def check_metrics(self, metrics: list[str]) -> None:
        header = results_header(metrics)
        if self.header is None:
            self.header = header
        elif self.header != header:
            n_in = len(INPUT_COLUMNS) + 1
            tail = len(DERIVED_COLUMNS) + len(RUN_COLUMNS)
            old = self.header[n_in : len(self.header) - tail]
            raise ValueError(
                f"{self.path}: written by another planner version (metric "
                f"columns {old}, now {metrics}); choose another output "
                "folder"
            )

    def add(self, rows: list[dict[str, str]]) -> None:
        self.rows.extend(rows)
        self.done.update(r[KEY_COLUMN] for r in rows)
        write_results(self.path, self.header, self.rows)


def map_digest(grid_map) -> str:
    """SHA-256 (hex) of a single map's occupancy, resolution and origin."""
    h = hashlib.sha256()
    occ = np.asarray(grid_map.occupancy, bool)
    h.update(np.asarray(occ.shape, np.int64).tobytes())
    h.update(np.packbits(occ).tobytes())
    h.update(np.asarray(grid_map.resolution, np.float32).tobytes())
    h.update(np.asarray(grid_map.origin, np.float32).tobytes())
    return h.hexdigest()


def _check_maps(folder: Path, maps: dict) -> None:
    """Checks the loaded `maps` (name -> GridMap) against the folder's
    `MAPS_NAME` record and adds the new names to it.

    Raises:
      ValueError: for a name whose map differs from the recorded one, a
        name that resolves to a file recorded under another name, or a
        record that is not valid JSON of the expected form.
    """
    path = folder / MAPS_NAME
    known: dict = {}
    if path.exists():
        try:
            known = json.loads(path.read_text())
            ok = isinstance(known, dict) and all(
                isinstance(v, dict) and {"file", "digest"} <= set(v)
                for v in known.values()
            )
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            ok = False
        if not ok:
            raise ValueError(
                f"{path}: not a map record of a sweep folder; choose another "
                "output folder"
            )
    by_file = {v["file"]: name for name, v in known.items()}
    added = {}
    for name, grid_map in maps.items():
        entry = {
            "file": str(Path(name).resolve()),
            "digest": map_digest(grid_map),
        }
        old = known.get(name)
        if old is not None and old["digest"] != entry["digest"]:
            raise ValueError(
                f"{name}: not the map the rows in {folder} were planned on "
                f"(it was {old['file']}; the file changed or the name now "
                "finds another one); restore it or choose another output "
                "folder"
            )
        other = by_file.get(entry["file"])
        if old is None and other is not None and other != name:
            raise ValueError(
                f"{name} is the map that the rows in {folder} name "
                f"{other!r}; give it as {other!r} to resume"
            )
        if old is None:
            added[name] = entry
    if added:
        known.update(added)
        text = json.dumps(known, indent=1, sort_keys=True) + "\n"
        _atomic_write(path, text.encode())


def _plan_chunk(
    grid_map, group: _Group, rows, batch: int, compile_key, mesh=None
):
    """Plans one chunk (padded to `batch`); returns output rows."""
    n_real = len(rows)
    padded = rows + [rows[-1]] * (batch - n_real)
    starts, goals, keys, params = _batch_inputs(padded, group.default_width)
    call = lambda: jax.device_get(  # noqa: E731
        plan_batch(
            grid_map, starts, goals, keys, group.config, mesh=mesh, **params
        )
    )
    compile_s = 0.0
    if compile_key not in _COMPILED:
        # The first call compiles (or loads from the persistent cache) and
        # runs; the chunk is then timed by a second call, and the compile is
        # the difference.
        t0 = time.perf_counter()
        call()
        first = time.perf_counter() - t0
        _COMPILED.add(compile_key)
    else:
        first = None
    t0 = time.perf_counter()
    result = call()
    wall = time.perf_counter() - t0
    if first is not None:
        compile_s = max(first - wall, 0.0)
    metrics = _metric_columns(result)
    finished = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    out = []
    for i, row in enumerate(rows):
        new = dict(row)
        for name in metrics:
            new[name] = _fmt(np.asarray(getattr(result, name))[i])
        status = int(np.asarray(result.status)[i])
        new["status_names"] = _status_names(status)
        ratio = ""
        if row["optimal_length"] and new["success"] == "1":
            opt = float(row["optimal_length"])
            if opt > 0:
                ratio = _fmt(float(np.asarray(result.length)[i]) / opt)
        new["length_ratio"] = ratio
        new["batch_size"] = _fmt(batch)
        new["chunk_plans"] = _fmt(n_real)
        new["chunk_wall_s"] = _fmt(wall)
        new["time_per_plan_s"] = _fmt(wall / n_real)
        new["compile_s"] = _fmt(compile_s)
        new["device"] = _device()
        new["finished_utc"] = finished
        out.append(new)
    paths = [result.waypoints(i) for i in range(n_real)]
    return out, metrics, paths


def process_folder(out, process_index: int, process_count: int) -> Path:
    """Where process i of n writes: `out` itself when n is 1."""
    if process_count == 1:
        return Path(out)
    return Path(out) / f"process-{process_index}-of-{process_count}"


def run_sweep(
    spec: SweepSpec,
    *,
    progress: bool = True,
    process_index: int = 0,
    process_count: int = 1,
    mesh=None,
) -> Path:
    """Runs (or resumes) a sweep; returns the path of its results.csv.

    Rows already in the results file are skipped; the others are planned
    chunk by chunk, each chunk written atomically as it finishes.

    Args:
      spec: what to run.
      progress: show a tqdm progress bar with an ETA on stderr.
      process_index, process_count: this process's share of the rows
        (every `process_count`-th row of each configuration, starting at
        `process_index`), written to `process_folder(...)`.
      mesh: devices each chunk is sharded over, as in `plan_batch`
        (default: all of this process's devices).

    Returns:
      `process_folder(spec.out, process_index, process_count) /
      "results.csv"`.

    Raises:
      ValueError: for a bad spec (unknown method or option, bad values), a
        map without a problem to run, an existing results file that is
        corrupted or from another planner version, a map that is not the
        one the folder's rows were planned on (or is recorded there under
        another name; see "Maps" above), or another sweep writing the
        same folder.
      FileNotFoundError: for a missing map or scenario file.
    """
    from tqdm import tqdm

    spec.check()
    if not (
        isinstance(process_count, int)
        and isinstance(process_index, int)
        and process_count >= 1
        and 0 <= process_index < process_count
    ):
        raise ValueError(
            f"process_index={process_index!r} must be in [0, "
            f"process_count={process_count!r}) and process_count >= 1"
        )
    mesh = sharding.as_mesh(mesh)
    folder = process_folder(spec.out, process_index, process_count)
    folder.mkdir(parents=True, exist_ok=True)
    with _lock(folder):
        # Temporary files of a killed run (never read: replaced atomically).
        for stale in [
            *folder.glob(f".{RESULTS_NAME}.*.tmp"),
            *folder.glob(f".{MAPS_NAME}.*.tmp"),
            *(folder / PATHS_DIR).glob(".*.npy.*.tmp"),
        ]:
            stale.unlink(missing_ok=True)
        store = _Store(folder)
        spec_text = yaml.safe_dump(spec.to_dict(), sort_keys=False)
        digest = hashlib.sha256(spec_text.encode()).hexdigest()[:8]
        _atomic_write(folder / f"spec-{digest}.yaml", spec_text.encode())
        maps: dict = {}
        groups = build_groups(spec, maps)
        _check_maps(folder, maps)
        if spec.save_paths:
            store.paths.mkdir(exist_ok=True)
        pending = [
            [
                r
                for r in g.rows[process_index::process_count]
                if r[KEY_COLUMN] not in store.done
            ]
            for g in groups
        ]
        total = sum(len(p) for p in pending)
        if spec.compile_cache and total:
            jax.config.update("jax_compilation_cache_dir", spec.compile_cache)
        bar = tqdm(
            total=total,
            unit="plan",
            desc="sweep",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        )
        with bar:
            for group, todo in zip(groups, pending, strict=True):
                if not todo:
                    continue
                grid_map = _get_map(maps, group.map_path)
                # The batch size depends on the group, not on what is left,
                # so a resumed run compiles and chunks as the first did.
                batch = min(spec.chunk_size, len(group.rows))
                key = (
                    group.config,
                    grid_map.shape,
                    batch,
                    group.default_width,
                )
                c = group.config
                bar.set_postfix_str(
                    f"{c.method} N={c.n_nodes} k_max={c.k_max} "
                    f"{os.path.basename(group.map_path)}"
                )
                for i in range(0, len(todo), batch):
                    rows = todo[i : i + batch]
                    out, metrics, paths = _plan_chunk(
                        grid_map, group, rows, batch, key, mesh
                    )
                    store.check_metrics(metrics)
                    if spec.save_paths:
                        for row, pts in zip(out, paths, strict=True):
                            _save_path(store.paths, row[KEY_COLUMN], pts)
                    store.add(out)
                    bar.update(len(rows))
    return store.path


# ----------------------------------------------------------------------------
# Command line.


def _add_sweep_args(p: argparse.ArgumentParser) -> None:
    a = p.add_argument
    a("--map", dest="maps", nargs="+", metavar="MAP", help="map files")
    a("--methods", nargs="+", metavar="M", help="planner methods")
    a("--nodes", nargs="+", type=int, metavar="N", help="roadmap sizes")
    a("--k", nargs="+", type=int, metavar="K", help="neighbour counts")
    a("--seeds", type=int, metavar="R", help="seeds 0..R-1 (default 12)")
    a("--base-seed", type=int, metavar="S", help="key seeds fold into")
    a(
        "--heuristic",
        dest="heuristics",
        nargs="+",
        metavar="H",
        help="A* heuristics (static)",
    )
    helps = {
        "radius": "robot radii, metres (default 0.5)",
        "eta": "heuristic weights >= 1 (default 1)",
        "mu": "clearance potential weights >= 0 (default 0)",
        "corridor_fraction": "corridor node shares (default 0.7)",
        "corridor_width": "corridor widths, metres (default: planner's)",
        "score_weight": "Eq. 1 weights (default 0.5)",
    }
    for name in TRACED:
        flag = "--" + name.replace("_", "-")
        a(
            flag,
            dest=name,
            nargs="+",
            type=float,
            metavar="X",
            help=helps[name] + "; traced",
        )
    a(
        "--pairs-px",
        nargs="+",
        metavar="SC,SR,GC,GR",
        help="start/goal pixel (column,row) problems",
    )
    a(
        "--pairs-world",
        nargs="+",
        metavar="SX,SY,GX,GY",
        help="start/goal problems in world metres",
    )
    a("--scen", metavar="FILE", help="MovingAI .scen file of problems")
    a("--scen-limit", type=int, metavar="N", help="first N scenarios per map")
    a(
        "--option",
        dest="option_list",
        action="append",
        metavar="NAME=VALUE",
        help="extra PlannerConfig field (repeatable), e.g. k_rule=paper",
    )
    a(
        "--share-k-compile",
        action="store_true",
        default=None,
        help="one compile per N with k_max = max k (different results)",
    )
    a("--chunk-size", type=int, metavar="C", help="problems per batch")
    a("--out", metavar="DIR", help="output folder (results.csv)")
    a("--config", metavar="SWEEP.yaml", help="sweep file; flags override it")
    a("--compile-cache", metavar="DIR", help="persistent compilation cache")
    a(
        "--fast-compile",
        action="store_true",
        help="compile with FAST_COMPILE: shorter compiles, slower plans",
    )
    a(
        "--no-paths",
        dest="save_paths",
        action="store_false",
        default=None,
        help="do not store each row's path",
    )
    a("--no-progress", action="store_true", help="no progress bar")
    a(
        "--cpu-devices",
        type=int,
        metavar="N",
        help="shard each chunk over N host CPU devices, one core each "
        "(default: JAX's, 1 unless XLA_FLAGS sets it); same rows",
    )
    a(
        "--distributed",
        action="store_true",
        help="one of several processes: jax.distributed.initialize(), then "
        "plan this process's share of the rows",
    )
    a(
        "--coordinator",
        metavar="HOST:PORT",
        help="coordinator address (default: $JAX_COORDINATOR_ADDRESS or the "
        "cluster's, e.g. SLURM)",
    )
    a(
        "--num-processes",
        type=int,
        metavar="N",
        help="process count (default: $JAX_NUM_PROCESSES or the cluster's)",
    )
    a(
        "--process-id",
        type=int,
        metavar="I",
        help="this process's index (default: $JAX_PROCESS_ID or the cluster's)",
    )


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    """A `SweepSpec` from parsed `sweep` flags (over `--config` if given).

    Raises:
      ValueError, FileNotFoundError: for a bad sweep file or flag value.
    """
    base = (
        load_sweep_yaml(args.config).to_dict()
        if args.config
        else SweepSpec().to_dict()
    )
    names = [
        "maps",
        "methods",
        "nodes",
        "k",
        "seeds",
        "base_seed",
        "heuristics",
        *TRACED,
        "pairs_px",
        "pairs_world",
        "scen",
        "scen_limit",
        "share_k_compile",
        "chunk_size",
        "out",
        "compile_cache",
        "save_paths",
    ]
    for name in names:
        value = getattr(args, name, None)
        if value is not None:
            base[name] = value
    if args.option_list:
        options = dict(base.get("options") or {})
        options.update(parse_options(args.option_list))
        base["options"] = options
    if args.fast_compile:
        options = dict(base.get("options") or {})
        options["compiler_options"] = dict(xla_options.FAST_COMPILE)
        base["options"] = options
    return SweepSpec(**base)


def parse_options(items: Sequence[str]) -> dict[str, Any]:
    """{name: value} of command-line `--option NAME=VALUE` items, each
    value read as YAML (`smoothing_steps=50` gives the int 50).

    Raises:
      ValueError: for an item without a name and an "=", or whose value
        is not YAML.
    """
    options = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--option {item!r} must be NAME=VALUE")
        try:
            options[name.strip()] = yaml.load(text, Loader=NumberYamlLoader)
        except yaml.YAMLError as err:
            raise ValueError(
                f"--option {item!r}: the value is not YAML "
                f"({yaml_error_text(err)})"
            ) from None
    return options


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text is None or text == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"${name}={text!r} must be an integer") from None


def init_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
) -> tuple[int, int]:
    """`jax.distributed.initialize` with flags, then environment variables.

    Unset values come from $JAX_COORDINATOR_ADDRESS, $JAX_NUM_PROCESSES
    and $JAX_PROCESS_ID, or else from JAX's cluster detection (SLURM,
    Open MPI, ...). Returns (process index, process count).

    Raises:
      ValueError: for bad values or when the cluster cannot be joined.
    """
    coordinator = coordinator or os.environ.get("JAX_COORDINATOR_ADDRESS")
    if num_processes is None:
        num_processes = _env_int("JAX_NUM_PROCESSES")
    if process_id is None:
        process_id = _env_int("JAX_PROCESS_ID")
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"--num-processes={num_processes} must be >= 1")
    if process_id is not None and num_processes is not None:
        if not 0 <= process_id < num_processes:
            raise ValueError(
                f"--process-id={process_id} must be in [0, {num_processes})"
            )
    try:
        jax.distributed.initialize(
            coordinator_address=coordinator,
            num_processes=num_processes,
            process_id=process_id,
        )
    except (RuntimeError, ValueError) as e:
        raise ValueError(
            f"cannot join the distributed run: {_one_line(e)}"
        ) from None
    return jax.process_index(), jax.process_count()


def _sweep_handler(args: argparse.Namespace) -> int:
    try:
        if getattr(args, "cpu_devices", None) is not None:
            sharding.use_cpu_devices(args.cpu_devices)
        spec = spec_from_args(args)
        index, count = 0, 1
        if getattr(args, "distributed", False):
            index, count = init_distributed(
                args.coordinator, args.num_processes, args.process_id
            )
        elif any(
            getattr(args, name, None) is not None
            for name in ("coordinator", "num_processes", "process_id")
        ):
            raise ValueError(
                "--coordinator, --num-processes and --process-id need "
                "--distributed"
            )
        path = run_sweep(
            spec,
            progress=not args.no_progress,
            process_index=index,
            process_count=count,
        )
    except (ValueError, OSError, MemoryError) as e:
        print(f"jaxprm: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "jaxprm: interrupted; run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    print(path)
    return 0


def _report_handler(args: argparse.Namespace) -> int:
    from . import report

    try:
        written = report.write_report(args.results, args.out)
    except (ValueError, OSError, MemoryError) as e:
        print(f"jaxprm: error: {_one_line(e)}", file=sys.stderr)
        return 2
    for p in written:
        print(p)
    return 0


def add_report_args(p: argparse.ArgumentParser) -> None:
    """The `report` subcommand's arguments."""
    p.add_argument(
        "results",
        nargs="+",
        metavar="RESULTS",
        help="results.csv files or sweep folders (with their per-process "
        "shards)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: the sweep folder given, or the "
        "folder that holds all the results files)",
    )


def add_cli(subparsers) -> dict[str, argparse.ArgumentParser]:
    """Registers the `sweep` and `report` subcommands.

    Each parser gets ``func`` (and the same as ``handler``) as its default:
    ``args.func(args)`` runs the command and returns its exit code (0, or 2
    after printing one line ``jaxprm: error: ...`` to stderr for a
    ValueError, an OSError (a missing file, a folder that cannot be
    written) or a MemoryError).

    Args:
      subparsers: the object `argparse.ArgumentParser.add_subparsers`
        returned.

    Returns:
      {"sweep": parser, "report": parser}.
    """
    sweep = subparsers.add_parser(
        "sweep",
        help="run or resume a batched parameter sweep",
        description="Plans every combination of maps, problems, methods, "
        "N, k, parameters and seeds; writes one row per plan to "
        "DIR/results.csv and resumes where an interrupted run stopped.",
    )
    _add_sweep_args(sweep)
    sweep.set_defaults(func=_sweep_handler, handler=_sweep_handler)
    rep = subparsers.add_parser(
        "report",
        help="summary table and figures of sweep results",
        description="Writes DIR/table.md (trimmed means, the paper's "
        "protocol) and PNG figures from one or more results files.",
    )
    add_report_args(rep)
    rep.set_defaults(func=_report_handler, handler=_report_handler)
    return {"sweep": sweep, "report": rep}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m jaxprm.sweep [sweep flags]``; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m jaxprm.sweep",
        description="Run or resume a batched parameter sweep.",
    )
    _add_sweep_args(parser)
    return _sweep_handler(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
