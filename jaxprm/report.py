"""Summary tables and figures of sweep results (the paper's protocol).

The paper (IV.A1) repeats each experiment 12 times and reports "the average
result ... after removing the maximum and minimum values". `trimmed_stats`
does exactly that: with n >= 3 values it drops one maximum and one minimum,
then returns the mean and the *sample* standard deviation (ddof=1) of the
rest; with fewer it keeps them all. `summary_table` applies it per group of
rows (method, N, k, plus any other input that varies), and `make_figures`
draws the paper's Fig. 3 grid and the trends against N and k. Path lengths,
smoothness and length ratios are averaged over successful plans only (a
failed plan has no path); running time and explored nodes over all plans.
`time_per_plan_s` is a batched call's wall time divided by its plans, so
all rows of one chunk share it.

    rows = merge_results(["shard0/results.csv", "shard1/results.csv"])
    print(summary_table(rows))
    make_figures(["shard0/results.csv", "shard1/results.csv"], "figs")

This module reads files and draws with matplotlib (imported only by
`make_figures`); it never prints.
"""

from __future__ import annotations

import collections
import hashlib
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from . import sweep

# Inputs that split a summary row when they take several values.
_SPLIT_COLUMNS = (
    "map",
    "heuristic",
    "options",
    "k_max",
    "radius",
    "eta",
    "mu",
    "corridor_fraction",
    "corridor_width",
    "score_weight",
)
_LABELS = {
    "map": "map",
    "method": "method",
    "heuristic": "heuristic",
    "options": "options",
    "k_max": "k_max",
    "radius": "radius (m)",
    "eta": "eta",
    "mu": "mu",
    "corridor_fraction": "corridor",
    "corridor_width": "width (m)",
    "score_weight": "score w",
}
PROTOCOL_NOTE = (
    "Mean ± sample standard deviation (ddof=1) after dropping one maximum "
    "and one minimum when there are at least 3 values (the paper's "
    "protocol). Lengths, smoothness and length ratios over successful plans "
    "only; time per plan (a batched call's wall time divided by its plans, "
    "compile excluded) and explored nodes over all plans."
)


def trimmed_stats(values) -> tuple[float, float]:
    """Mean and sample std after dropping one max and one min (n >= 3).

    NaN propagates: a NaN value has no rank, so which values to drop is
    undefined, and the result is (NaN, NaN). (Failed plans never reach
    here as NaN: `summary_table` averages path metrics over successful
    plans only, and a failed plan's length is inf, not NaN.) Infinities
    sort as the largest and smallest values.

    Args:
      values: [n] numbers, a 1-D sequence or array.

    Returns:
      (mean, std) of the kept values; std uses ddof=1 and is NaN when
      fewer than two values are kept; both are NaN for no values and for
      any NaN value.

    Raises:
      ValueError: for values that are not 1-D (a scalar, None, a table).

    Examples:
      >>> trimmed_stats([1.0, 2.0, 4.0, 100.0])
      (3.0, 1.4142135623730951)
      >>> trimmed_stats([5.0, 7.0])
      (6.0, 1.4142135623730951)
      >>> trimmed_stats([1.0, 2.0, float("nan")])
      (nan, nan)
    """
    v = np.asarray(values, np.float64)
    if v.ndim != 1:
        raise ValueError(
            f"values={values!r:.60} must be 1-D (a sequence of numbers), "
            f"got shape {v.shape}"
        )
    if v.size == 0 or np.isnan(v).any():
        return math.nan, math.nan
    v = np.sort(v)
    if v.size >= 3:
        v = v[1:-1]
    mean = float(np.mean(v))
    std = float(np.std(v, ddof=1)) if v.size >= 2 else math.nan
    return mean, std


def _num(text) -> float:
    if text is None or text == "":
        return math.nan
    return float(text)


# Columns `summary_table` reads from every row; the metrics among them hold
# numbers ("" for none), the counts integers.
_TABLE_COLUMNS = (
    "method",
    "n_nodes",
    "k",
    "success",
    "length",
    "raw_length",
    "time_per_plan_s",
    "smoothness",
    "explored_nodes",
)
_METRIC_COLUMNS = _TABLE_COLUMNS[4:]
_COUNT_COLUMNS = ("n_nodes", "k", "k_max")


def _success_text(value, where: str) -> str:
    """A success value (a number, a bool or text) as the text 1 or 0."""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    number = None
    if isinstance(value, str):
        text = value.strip().lower()
        if text in ("true", "false"):
            return "1" if text == "true" else "0"
        try:
            number = float(text)
        except ValueError:
            pass
    elif isinstance(value, int | float | np.number):
        number = value
    if number is None or number not in (0, 1):
        raise ValueError(
            f"{where}: success={value!r} must be 1 or 0 (or true or false)"
        )
    return "1" if number == 1 else "0"


def _count_text(value, where: str, column: str) -> str:
    """Canonical text of an integer column ("128" for 128, 128.0, "128.0")."""
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        return str(int(value))
    number = None
    if isinstance(value, str | float | np.floating):
        try:
            number = float(value)
        except ValueError:
            pass
    if number is None or not number.is_integer():
        raise ValueError(f"{where}: {column}={value!r} must be an integer")
    return str(int(number))


def _table_rows(rows) -> list[dict[str, str]]:
    """Rows as text, checked and normalised for `summary_table`."""
    rows = list(rows)
    out = []
    optional = [*_SPLIT_COLUMNS, "length_ratio"]
    present = [c for c in optional if any(c in r for r in rows)]
    for i, r in enumerate(rows):
        where = f"rows[{i}]"
        missing = [c for c in _TABLE_COLUMNS if c not in r]
        if missing:
            raise ValueError(
                f"{where} has no column(s) {missing}; summary_table needs "
                f"{list(_TABLE_COLUMNS)}"
            )
        text = {k: ("" if v is None else str(v)) for k, v in r.items()}
        for c in present:  # a split column some rows lack: "" there
            text.setdefault(c, "")
        text["success"] = _success_text(r["success"], where)
        for c in _COUNT_COLUMNS:
            if c in r and r[c] is not None and r[c] != "":
                text[c] = _count_text(r[c], where, c)
        for c in [*_METRIC_COLUMNS, "length_ratio"]:
            if text.get(c):
                try:
                    float(text[c])
                except ValueError:
                    raise ValueError(
                        f"{where}: {c}={r[c]!r} must be a number"
                    ) from None
        out.append(text)
    return out


def _sort_key(value: str):
    try:
        return (0, float(value), "")
    except ValueError:
        return (1, 0.0, value)


def _varying(rows, columns) -> list[str]:
    return [
        c for c in columns if c in rows[0] and len({r[c] for r in rows}) > 1
    ]


def _fmt_stat(values, digits: int, scale: float = 1.0) -> str:
    if not values:
        return "—"
    mean, std = trimmed_stats(values)
    if math.isnan(mean):
        return "nan"  # a NaN value, not a missing one
    if math.isnan(std):
        return f"{mean * scale:.{digits}f}"
    return f"{mean * scale:.{digits}f} ± {std * scale:.{digits}f}"


def _group(rows, columns):
    """Rows grouped by `columns`, groups in first-appearance order."""
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple(r[c] for c in columns), []).append(r)
    return groups


def summary_table(rows: Sequence[Mapping]) -> str:
    """A Markdown table of results, one line per method, N and k.

    Rows are also split by every other input in `_SPLIT_COLUMNS` (map,
    heuristic, radius, ...) that takes more than one value, which then gets
    a column (k_max only where it differs from k). Seeds and problems are
    pooled. Maps and methods keep their first-appearance order, numbers
    sort numerically. Cells are "mean ± std" from
    `trimmed_stats`.

    Args:
      rows: result rows (dicts of column -> text or number, as
        `sweep.read_results` or `merge_results` return). Each needs the
        columns method, n_nodes, k, success, length, raw_length,
        time_per_plan_s, smoothness and explored_nodes. `success` is 1 or 0
        as a number, a bool or text ("1", "0", "1.0", "true", "False",
        ...); n_nodes, k and k_max are integers, also as integral floats
        (128.0). A split column (radius, ...) that some rows lack is empty
        there. A NaN metric shows as "nan" (see `trimmed_stats`); "—" is
        a cell without values.

    Returns:
      The table, one line per row, ending in a newline ("" for no rows).

    Raises:
      ValueError: naming the row (``rows[i]``) and the column for a missing
        column, a success value that is not 1 or 0, a non-integer N or k,
        or a metric that is not a number.
    """
    rows = _table_rows(rows)
    if not rows:
        return ""
    extra = _varying(rows, _SPLIT_COLUMNS)
    if "k_max" in extra and all(r["k_max"] == r["k"] for r in rows):
        extra.remove("k_max")  # k_max = k: the k column says it all
    lead = [c for c in extra if c == "map"] + ["method"]
    extra = [c for c in extra if c != "map"]
    columns = [*lead, *extra, "n_nodes", "k"]
    first_seen: dict[str, dict[str, int]] = {"map": {}, "method": {}}
    for r in rows:
        for c in first_seen:
            if c in r:
                first_seen[c].setdefault(r[c], len(first_seen[c]))
    groups = _group(rows, columns)

    def sort(key):
        named = dict(zip(columns, key, strict=True))
        return (
            tuple(first_seen[c][named[c]] for c in lead),
            tuple(_sort_key(named[c]) for c in extra),
            int(named["n_nodes"]),
            int(named["k"]),
        )

    has_ratio = "length_ratio" in rows[0] and any(
        r["length_ratio"] for r in rows
    )
    head = [_LABELS.get(c, c) for c in lead + extra] + [
        "N",
        "k",
        "plans",
        "success",
        "length (m)",
        "raw length (m)",
        "time/plan (ms)",
        "smoothness (deg/m)",
        "explored nodes",
    ]
    if has_ratio:
        head.append("length / optimal")
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---" for _ in head) + "|",
    ]
    for key in sorted(groups, key=sort):
        g = groups[key]
        ok = [r for r in g if r["success"] == "1"]
        n_ok = len(ok)
        cells = list(key) + [
            str(len(g)),
            f"{n_ok}/{len(g)} ({100.0 * n_ok / len(g):.0f}%)",
            _fmt_stat([_num(r["length"]) for r in ok], 1),
            _fmt_stat([_num(r["raw_length"]) for r in ok], 1),
            _fmt_stat([_num(r["time_per_plan_s"]) for r in g], 2, 1e3),
            _fmt_stat([_num(r["smoothness"]) for r in ok], 3),
            _fmt_stat([_num(r["explored_nodes"]) for r in g], 0),
        ]
        if has_ratio:
            ratios = [_num(r["length_ratio"]) for r in ok if r["length_ratio"]]
            cells.append(_fmt_stat(ratios, 3))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def merge_results(paths, out=None) -> list[dict[str, str]]:
    """Merges results files (e.g. shards of one sweep), de-duplicated.

    Rows are identified by `row_id`; a row in several files is kept once
    if its non-run columns (inputs and metrics; timings and the like are
    ignored) agree everywhere.

    Args:
      paths: results CSV files; all must have the same header.
      out: optional CSV to write the merged rows to (atomically); the
        stored paths (`paths/<row_id>.npy`) are copied beside it.

    Returns:
      The merged rows, in first-appearance order.

    Raises:
      FileNotFoundError: for a missing file.
      ValueError: for a corrupted file, files with different headers or a
        row whose metrics differ between files (naming both files).
    """
    paths = [
        Path(p) for p in ([paths] if isinstance(paths, str | Path) else paths)
    ]
    if not paths:
        raise ValueError("merge_results needs at least one results file")
    header = None
    merged: dict[str, dict[str, str]] = {}
    source: dict[str, Path] = {}
    for p in paths:
        h, rows = sweep.read_results(p)
        if header is None:
            header = h
        elif h != header:
            raise ValueError(
                f"{p}: its columns differ from those of {paths[0]}; results "
                "of different planner versions cannot be merged"
            )
        compare = [c for c in header if c not in sweep.RUN_COLUMNS]
        for r in rows:
            rid = r[sweep.KEY_COLUMN]
            if rid not in merged:
                merged[rid] = r
                source[rid] = p
                continue
            diff = [c for c in compare if merged[rid][c] != r[c]]
            if diff:
                raise ValueError(
                    f"row {rid} ({r['method']} N={r['n_nodes']} k={r['k']} "
                    f"seed={r['seed']}) differs between {source[rid]} and "
                    f"{p} in {diff}"
                )
    rows = list(merged.values())
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        dest = out.parent / sweep.PATHS_DIR
        for rid, src in source.items():
            f = sweep.path_file(src, rid)
            target = dest / f.name
            if f.is_file() and f.resolve() != target.resolve():
                dest.mkdir(exist_ok=True)
                shutil.copyfile(f, target)
        sweep.write_results(out, header, rows)
    return rows


def _stem(path: str) -> str:
    return Path(path).stem or "map"


def _file_stems(map_paths) -> dict[str, str]:
    """A figure-file stem per map: its file stem, or, where two maps share
    one (a/room.yaml, b/room.npy), that stem and 8 hex digits of the path."""
    stems = {p: _stem(p) for p in map_paths}
    counts = collections.Counter(stems.values())
    out = {}
    for p, s in stems.items():
        digest = hashlib.sha1(p.encode()).hexdigest()[:8]
        out[p] = s if counts[s] == 1 else f"{s}-{digest}"
    return out


def _load_rows(results_csv):
    paths = (
        [results_csv]
        if isinstance(results_csv, str | os.PathLike)
        else list(results_csv)
    )
    return merge_results(paths), [Path(p) for p in paths]


def _find_path(sources, rid: str):
    for src in sources:
        f = sweep.path_file(src, rid)
        if f.is_file():
            return np.load(f)
    return None


def _find_map(map_path: str, sources) -> Path:
    """A sweep's ``map`` value as a file: from the current folder, or else
    from the nearest folder above one of the results files `sources`."""
    path = Path(map_path)
    if path.is_absolute() or path.exists():
        return path
    for src in sources:
        for folder in Path(src).resolve().parents:
            if (folder / path).is_file():
                return folder / path
    raise FileNotFoundError(
        f"{map_path}: map file not found, neither from the current folder "
        "nor from a folder above the results; run the report from the folder "
        "the sweep ran from"
    )


def make_figures(results_csv, out_dir, maps=None) -> list[Path]:
    """Draws the paper's figures from results, one set per map.

    * ``fig3_<map>_<series>.png``: the Fig. 3 grid, final paths on the map
      for each N (rows) and k (columns), for the lowest seed of the first
      problem (needs the stored paths, ``paths/<row_id>.npy``).
    * ``length_vs_nodes_<map>.png``, ``time_vs_nodes_<map>.png``: trimmed
      mean ± std against N, one panel per k, one line per series.
    * ``smoothness_vs_k_<map>.png``, ``explored_vs_k_<map>.png``: against
      k, one panel per N.

    A series is a method, plus the heuristic and any other split input
    (radius, eta, ...) that varies; each series and figure uses all rows of
    its map.

    Args:
      results_csv: a results file or a list of them (merged).
      out_dir: folder for the PNG files (created).
      maps: optional mapping from a row's ``map`` value to a map file or
        `GridMap`. Default: the ``map`` value as a path (as the sweep was
        given it), from the current folder or else from the nearest folder
        above a results file where it exists (the folder the sweep ran
        from, when its output folder lay below it).

    Returns:
      The files written.

    Raises:
      FileNotFoundError, ValueError: for unreadable results or maps.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .map_files import load_map
    from .maps import GridMap

    rows, sources = _load_rows(results_csv)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    maps = dict(maps or {})
    written = []
    series_cols = (
        _varying(rows, [c for c in _SPLIT_COLUMNS if c not in ("map", "k_max")])
        if rows
        else []
    )

    def save(fig, name):
        FigureCanvasAgg(fig)
        path = out_dir / name
        fig.savefig(os.fspath(path), dpi=100)
        written.append(path)

    groups = _group(rows, ["map"])
    file_stems = _file_stems([map_path for (map_path,) in groups])
    for (map_path,), map_rows in groups.items():
        stem = _stem(map_path)
        file_stem = file_stems[map_path]
        gm = maps.get(map_path)
        if gm is None:
            gm = _find_map(map_path, sources)
        if not isinstance(gm, GridMap):
            gm = load_map(gm)
        ns = sorted({int(r["n_nodes"]) for r in map_rows})
        ks = sorted({int(r["k"]) for r in map_rows})
        series: dict[str, list] = {}
        for r in map_rows:
            name = " ".join(
                [r["method"]]
                + [
                    r[c] if c == "heuristic" else f"{c}={r[c]}"
                    for c in series_cols
                ]
            )
            series.setdefault(name, []).append(r)
        first_problem = map_rows[0]["problem"]
        for name, srows in series.items():
            fig = _fig3(
                gm, f"{stem}: {name}", srows, ns, ks, first_problem, sources
            )
            safe = "".join(
                ch if ch.isalnum() or ch in "-_." else "_" for ch in name
            )
            save(fig, f"fig3_{file_stem}_{safe}.png")
        for trend in _TRENDS:
            xs, panels = (ns, ks) if trend[1] == "n_nodes" else (ks, ns)
            fig = _trend(series, stem, trend, xs, panels)
            save(fig, f"{trend[4]}_{file_stem}.png")
    return written


# (metric, x column, panel column, y label, file stem, successes only,
# scale)
_TRENDS = (
    ("length", "n_nodes", "k", "path length (m)", "length_vs_nodes", True, 1.0),
    (
        "time_per_plan_s",
        "n_nodes",
        "k",
        "time per plan (ms, batched)",
        "time_vs_nodes",
        False,
        1e3,
    ),
    (
        "smoothness",
        "k",
        "n_nodes",
        "smoothness (deg/m)",
        "smoothness_vs_k",
        True,
        1.0,
    ),
    (
        "explored_nodes",
        "k",
        "n_nodes",
        "explored nodes",
        "explored_vs_k",
        False,
        1.0,
    ),
)


def _fig3(gm, title, rows, ns, ks, problem, sources):
    """The Fig. 3 grid: final path of the lowest seed per (N, k)."""
    from matplotlib.figure import Figure

    from .plot import plot_map, plot_path, plot_start_goal

    h, w = gm.shape
    panel_w = 4.0
    panel_h = max(1.5, panel_w * h / max(w, 1))
    fig = Figure(
        figsize=(panel_w * len(ks), panel_h * len(ns) + 0.6),
        layout="constrained",
    )
    axes = fig.subplots(len(ns), len(ks), squeeze=False)
    for i, n in enumerate(ns):
        for j, k in enumerate(ks):
            ax = axes[i][j]
            cell = [
                r
                for r in rows
                if int(r["n_nodes"]) == n
                and int(r["k"]) == k
                and r["problem"] == problem
            ]
            plot_map(ax, gm)
            ax.set_xlabel("")
            ax.set_ylabel("")
            text = f"N={n}, k={k}"
            if cell:
                r = min(cell, key=lambda r: int(r["seed"]))
                pts = _find_path(sources, r[sweep.KEY_COLUMN])
                if r["success"] == "1" and pts is not None:
                    plot_path(ax, pts, linewidth=1.5)
                    text += f": {_num(r['length']):.1f} m"
                elif r["success"] != "1":
                    text += ": failed"
                else:
                    text += ": path not stored"
                plot_start_goal(
                    ax,
                    (_num(r["start_x"]), _num(r["start_y"])),
                    (_num(r["goal_x"]), _num(r["goal_y"])),
                )
                text += f" (seed {r['seed']})"
            else:
                text += ": not run"
            ax.set_title(text, fontsize=9)
    fig.suptitle(f"{title}, final paths")
    return fig


def _trend(series, stem, trend, xs, panels):
    """Trimmed mean ± std of a metric against N or k, a panel per k or N."""
    from matplotlib.figure import Figure

    metric, x_col, panel_col, ylabel, _, success_only, scale = trend
    fig = Figure(figsize=(4.2 * len(panels), 3.4), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, pv in zip(axes, panels, strict=True):
        for name, rows in series.items():
            mx, my, me = [], [], []
            for x in xs:
                vals = [
                    _num(r[metric]) * scale
                    for r in rows
                    if int(r[x_col]) == x
                    and int(r[panel_col]) == pv
                    and (r["success"] == "1" or not success_only)
                ]
                mean, std = trimmed_stats(vals)
                if not math.isnan(mean):
                    mx.append(x)
                    my.append(mean)
                    me.append(0.0 if math.isnan(std) else std)
            if mx:
                ax.errorbar(mx, my, yerr=me, marker="o", capsize=3, label=name)
        ax.set_title(f"{'N' if panel_col == 'n_nodes' else 'k'}={pv}")
        ax.set_xlabel("N (nodes)" if x_col == "n_nodes" else "k")
        ax.set_ylabel(ylabel)
        if x_col == "n_nodes" and len(xs) > 1 and xs[-1] >= 4 * xs[0]:
            ax.set_xscale("log")
        ax.set_xticks(xs, [str(x) for x in xs])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(f"{stem}: trimmed mean ± std")
    return fig


def expand_results(results) -> list[Path]:
    """Results files from files and sweep folders.

    A folder stands for its ``results.csv`` and those of its per-process
    shards (``process-*-of-*/results.csv``, see `sweep.process_folder`).

    Raises:
      FileNotFoundError: for a path that does not exist, or a folder
        without results.
    """
    items = [results] if isinstance(results, str | os.PathLike) else results
    paths: list[Path] = []
    for item in map(Path, items):
        if not item.is_dir():
            if not item.exists():
                raise FileNotFoundError(f"{item}: no such results file")
            paths.append(item)
            continue
        found = (
            [item / sweep.RESULTS_NAME]
            if (item / sweep.RESULTS_NAME).is_file()
            else []
        )
        found += sorted(
            item.glob(f"process-*-of-*/{sweep.RESULTS_NAME}"),
            key=lambda p: p.parent.name.split("-")[1].zfill(8),
        )
        if not found:
            raise FileNotFoundError(
                f"{item}: no {sweep.RESULTS_NAME} and no process-*-of-* "
                "shards in this folder"
            )
        paths.extend(found)
    return paths


def write_report(results, out_dir=None, maps=None) -> list[Path]:
    """Writes ``table.md`` and the figures for one or more results files.

    Args:
      results: a results CSV, a sweep folder (its results and per-process
        shards, see `expand_results`) or a list of them; merged and
        de-duplicated. With more than one file the merged rows are also
        written to ``merged.csv``.
      out_dir: output folder (default: the folder given, or the folder
        that holds all the files).
      maps: as in `make_figures`.

    Returns:
      The files written, ``table.md`` first.
    """
    items = [results] if isinstance(results, str | os.PathLike) else results
    paths = expand_results(items)
    if not paths:
        raise ValueError("no results files given")
    if out_dir is None:
        if len(items) == 1 and Path(items[0]).is_dir():
            out_dir = Path(items[0])
        else:
            out_dir = Path(
                os.path.commonpath([p.resolve().parent for p in paths])
            )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    merged = out_dir / "merged.csv" if len(paths) > 1 else None
    rows = merge_results(paths, out=merged)
    sources = ", ".join(f"`{p}`" for p in paths)
    text = (
        f"# Sweep summary\n\nResults: {sources} ({len(rows)} plans).\n\n"
        + summary_table(rows)
        + "\n"
        + PROTOCOL_NOTE
        + "\n"
    )
    table = out_dir / "table.md"
    sweep._atomic_write(table, text.encode("utf-8"))
    extra = [merged] if merged is not None else []
    return [table, *extra, *make_figures(paths, out_dir, maps)]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m jaxprm.report RESULTS.csv ... [--out DIR]``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m jaxprm.report",
        description="Summary table and figures of sweep results.",
    )
    sweep.add_report_args(parser)
    return sweep._report_handler(parser.parse_args(argv))


if __name__ == "__main__":
    import sys

    sys.exit(main())
