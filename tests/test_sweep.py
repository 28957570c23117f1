"""Tests for sweeps, scenarios and reports: kill -9 and resume, the paper's
trimmed statistics, .scen parsing, corrupted files and sweep YAML files.

The sweeps run in subprocesses sharing one persistent compilation cache, so
the planner (one tiny configuration, with `FAST_COMPILE`) is compiled once
for the whole file.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from jaxprm import FAST_COMPILE, report, sweep
from jaxprm.map_files import save_movingai_map, save_ros_map
from jaxprm.maps import GridMap
from jaxprm.scenarios import load_scenarios, scenario_problem

SEEDS = 6
CHUNK = 3
N_ROWS = SEEDS * 2  # two radii


def _occupancy():
    occ = np.zeros((24, 32), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:16, 15] = True  # a wall with a gap at the bottom
    return occ


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    save_ros_map(
        _occupancy(),
        root / "room.yaml",
        resolution=0.5,
        reference_start=(3, 20),
        reference_goal=(28, 3),
    )
    return root


def _args(work: Path, out: Path) -> list[str]:
    return [
        "--map",
        str(work / "room.yaml"),
        "--methods",
        "prm",
        "--nodes",
        "64",
        "--k",
        "6",
        "--seeds",
        str(SEEDS),
        "--radius",
        "0.3",
        "0.5",
        "--chunk-size",
        str(CHUNK),
        "--compile-cache",
        str(work / "jax-cache"),
        "--fast-compile",
        "--no-progress",
        "--out",
        str(out),
    ]


def _env():
    env = dict(os.environ)
    env.setdefault("JAX_PLATFORMS", "cpu")
    return env


def _sweep(args, script=None, **kw):
    cmd = [sys.executable]
    cmd += [str(script)] if script else ["-m", "jaxprm", "sweep"]
    return subprocess.run(
        cmd + args, env=_env(), capture_output=True, text=True, **kw
    )


@pytest.fixture(scope="module")
def full_run(work):
    """An uninterrupted sweep (it also fills the compilation cache)."""
    out = work / "full"
    proc = _sweep(_args(work, out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out / sweep.RESULTS_NAME


def _compared(row):
    return {k: v for k, v in row.items() if k not in sweep.RUN_COLUMNS}


def test_kill_and_resume_equals_uninterrupted(work, full_run, tmp_path):
    _, full = sweep.read_results(full_run)
    assert len(full) == N_ROWS
    assert all(r["compile_s"] for r in full)
    fast = '{"compiler_options":{"xla_cpu_use_fusion_emitters":false}}'
    assert {r["options"] for r in full} == {fast}

    # A sweep slowed down after every batched call, killed with SIGKILL as
    # soon as its first chunk is on disk.
    slow = tmp_path / "slow_sweep.py"
    slow.write_text(
        textwrap.dedent(
            """
            import sys, time
            import jaxprm.sweep as sw
            _plan = sw.plan_batch
            def slow(*args, **kwargs):
                result = _plan(*args, **kwargs)
                time.sleep(0.5)
                return result
            sw.plan_batch = slow
            sys.exit(sw.main(sys.argv[1:]))
            """
        )
    )
    out = tmp_path / "resumed"
    csv_path = out / sweep.RESULTS_NAME
    cmd = [sys.executable, str(slow), *_args(work, out)]
    proc = subprocess.Popen(
        cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if csv_path.exists() and len(sweep.read_results(csv_path)[1]):
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()[1].decode()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate()
    _, partial = sweep.read_results(csv_path)  # whole rows, no tears
    assert 0 < len(partial) < N_ROWS
    assert len(partial) % CHUNK == 0

    resumed = _sweep(_args(work, out), timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    _, rows = sweep.read_results(csv_path)
    ids = [r["row_id"] for r in rows]
    assert len(ids) == len(set(ids)) == N_ROWS
    # Finished rows were kept, not recomputed.
    by_id = {r["row_id"]: r for r in rows}
    for r in partial:
        assert by_id[r["row_id"]] == r
    # Everything but the run columns equals the uninterrupted sweep.
    full_by_id = {r["row_id"]: _compared(r) for r in full}
    assert {i: _compared(r) for i, r in by_id.items()} == full_by_id
    for i in ids:
        assert (out / sweep.PATHS_DIR / f"{i}.npy").is_file()
    assert sum(r["success"] == "1" for r in rows) >= N_ROWS // 2

    # A third run has nothing left to do (and so compiles nothing).
    assert sweep.main(_args(work, out)) == 0
    assert sweep.read_results(csv_path)[1] == rows


def test_merge_and_report(full_run, tmp_path):
    _, rows = sweep.read_results(full_run)
    copy = tmp_path / "shard" / "results.csv"
    copy.parent.mkdir()
    shutil.copyfile(full_run, copy)
    merged = report.merge_results(
        [full_run, copy], out=tmp_path / "m" / "results.csv"
    )
    assert [r["row_id"] for r in merged] == [r["row_id"] for r in rows]
    assert len(list((tmp_path / "m" / "paths").glob("*.npy"))) == N_ROWS

    text = copy.read_text().splitlines()
    header = text[0].split(",")
    fields = text[1].split(",")
    fields[header.index("length")] = "1.5"
    copy.write_text("\n".join([text[0], ",".join(fields), *text[2:]]) + "\n")
    with pytest.raises(ValueError, match="differs between.*length"):
        report.merge_results([full_run, copy])

    written = report.write_report(full_run, tmp_path / "report")
    names = {p.name for p in written}
    # One Fig. 3 grid per series (here: method and radius).
    assert {
        "table.md",
        "fig3_room_prm_radius_0.3.png",
        "fig3_room_prm_radius_0.5.png",
        "length_vs_nodes_room.png",
        "time_vs_nodes_room.png",
        "smoothness_vs_k_room.png",
        "explored_vs_k_room.png",
    } == names
    table = (tmp_path / "report" / "table.md").read_text()
    assert "| method | radius (m) | N | k |" in table
    assert all(p.stat().st_size > 0 for p in written)


def test_report_finds_relative_maps_and_mixed_paths(
    work, full_run, tmp_path, monkeypatch
):
    # The rows of a sweep run from `work` with the map given as room.yaml.
    header, rows = sweep.read_results(full_run)
    for r in rows:
        r["map"] = "room.yaml"
        r[sweep.KEY_COLUMN] = sweep.row_id(r)
    rel = work / "relative" / "out"
    rel.mkdir(parents=True, exist_ok=True)
    sweep.write_results(rel / sweep.RESULTS_NAME, header, rows)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    written = report.write_report(rel / sweep.RESULTS_NAME, tmp_path / "r")
    assert "length_vs_nodes_room.png" in {p.name for p in written}
    # Results with no folder above them that holds the map.
    lonely = tmp_path / "lonely" / sweep.RESULTS_NAME
    lonely.parent.mkdir()
    shutil.copyfile(rel / sweep.RESULTS_NAME, lonely)
    with pytest.raises(FileNotFoundError, match="room.yaml: map file not"):
        report.write_report(lonely, tmp_path / "r2")
    # One file relative, one absolute: the folder that holds both.
    monkeypatch.chdir(work)
    other = work / "relative" / "copy"
    other.mkdir(exist_ok=True)
    shutil.copyfile(rel / sweep.RESULTS_NAME, other / sweep.RESULTS_NAME)
    written = report.write_report(
        [Path("relative/out/results.csv"), other / sweep.RESULTS_NAME]
    )
    assert written[0] == (work / "relative" / "table.md").resolve()


def test_scenario_sweep_reports_optimal_ratio(work, full_run, tmp_path):
    # Same map shape and configuration as full_run: the cache serves it.
    save_movingai_map(_occupancy(), tmp_path / "room.map")
    (tmp_path / "room.map.scen").write_text(
        "version 1\n"
        "0\troom.map\t32\t24\t3\t20\t28\t3\t31.0416\n"
        "0\troom.map\t32\t24\t28\t3\t3\t20\t31.0416\n"
    )
    out = tmp_path / "scen"
    args = _args(work, out)
    args = args[2:]  # no --map: the scenario file names it
    args += ["--scen", str(tmp_path / "room.map.scen"), "--seeds", "3"]
    args[args.index("--radius") + 1 : args.index("--radius") + 3] = ["0.3"]
    proc = _sweep(args, timeout=300)
    assert proc.returncode == 0, proc.stderr
    _, rows = sweep.read_results(out / sweep.RESULTS_NAME)
    assert len(rows) == 6
    assert {r["problem"] for r in rows} == {
        "scen:room.map.scen:2",
        "scen:room.map.scen:3",
    }
    r = rows[0]
    assert (r["start_x"], r["start_y"]) == ("3.5", "3.5")
    assert (r["goal_x"], r["goal_y"]) == ("28.5", "20.5")
    assert r["optimal_length"] == "31.0416"
    ok = [r for r in rows if r["success"] == "1"]
    assert ok
    for r in ok:
        ratio = float(r["length"]) / float(r["optimal_length"])
        assert float(r["length_ratio"]) == pytest.approx(ratio, rel=1e-6)
    assert "length / optimal" in report.summary_table(rows)


def test_scenario_map_names_with_backslashes_match_the_given_map(tmp_path):
    # MovingAI files written on Windows name their maps `folder\room.map`.
    save_movingai_map(_occupancy(), tmp_path / "room.map")
    scen = tmp_path / "win.scen"
    scen.write_text("version 1\n0\tsub\\room.map\t32\t24\t3\t20\t28\t3\t31\n")
    spec = sweep.SweepSpec(
        maps=[str(tmp_path / "room.map")], scen=str(scen), out=str(tmp_path)
    )
    problems = sweep._problems(spec, {})
    assert [p.label for p in problems[str(tmp_path / "room.map")]] == [
        "scen:win.scen:2"
    ]


def test_trimmed_stats_and_table_by_hand():
    assert report.trimmed_stats([3.0, 1.0, 2.0, 10.0]) == (
        2.5,
        math.sqrt(0.5),
    )
    mean, std = report.trimmed_stats([1.0, 2.0, 3.0])
    assert mean == 2.0 and math.isnan(std)
    assert report.trimmed_stats([5.0, 7.0]) == (6.0, math.sqrt(2.0))
    assert all(math.isnan(v) for v in report.trimmed_stats([]))

    def row(method, n, k, ok, length, raw, t, smooth, explored):
        return {
            "method": method,
            "n_nodes": str(n),
            "k": str(k),
            "success": "1" if ok else "0",
            "length": repr(length),
            "raw_length": repr(raw),
            "time_per_plan_s": repr(t),
            "smoothness": repr(smooth),
            "explored_nodes": str(explored),
            "radius": "0.5",
        }

    rows = [
        row("astar-prm", 100, 5, True, 20.0, 25.0, 0.002, 1.0, 50),
        row("prm", 64, 6, True, 10.0, 11.0, 0.001, 0.5, 100),
        row("prm", 64, 6, True, 12.0, 13.0, 0.001, 0.7, 110),
        row("prm", 64, 6, True, 14.0, 15.0, 0.001, 0.9, 120),
        row("prm", 64, 6, True, 40.0, 41.0, 0.001, 3.0, 200),
        row("astar-prm", 100, 5, False, math.inf, math.inf, 0.004, 0.0, 90),
        row("astar-prm", 100, 5, True, 22.0, 27.0, 0.003, 2.0, 70),
    ]
    expected = (
        "| method | N | k | plans | success | length (m) | raw length (m) "
        "| time/plan (ms) | smoothness (deg/m) | explored nodes |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
        # Three values each: min and max dropped, one left (no std).
        "| astar-prm | 100 | 5 | 3 | 2/3 (67%) | 21.0 ± 1.4 | 26.0 ± 1.4 "
        "| 3.00 | 1.500 ± 0.707 | 70 |\n"
        # Four values each: the middle two kept.
        "| prm | 64 | 6 | 4 | 4/4 (100%) | 13.0 ± 1.4 | 14.0 ± 1.4 "
        "| 1.00 ± 0.00 | 0.800 ± 0.141 | 115 ± 7 |\n"
    )
    assert report.summary_table(rows) == expected
    # A second radius splits the rows and gets a column.
    rows.append(row("prm", 64, 6, True, 9.0, 9.0, 0.001, 0.1, 10))
    rows[-1]["radius"] = "0.3"
    table = report.summary_table(rows).splitlines()
    assert table[0].startswith("| method | radius (m) | N | k |")
    assert table[2].startswith("| astar-prm | 0.5 | 100 | 5 | 3 |")
    assert table[3].startswith("| prm | 0.3 | 64 | 6 | 1 | 1/1 (100%) |")
    assert table[4].startswith("| prm | 0.5 | 64 | 6 | 4 | 4/4 (100%) |")


def test_trimmed_stats_nan_propagates_and_input_is_1d():
    # NaN has no rank: it is not trimmed as the maximum, it propagates.
    for values in ([1.0, 2.0, 3.0, math.nan], [1.0, math.nan, 3.0]):
        assert all(math.isnan(v) for v in report.trimmed_stats(values))
    assert all(map(math.isnan, report.trimmed_stats(np.array([math.nan]))))
    # Infinities are ordinary extremes: trimmed.
    inf = math.inf
    assert report.trimmed_stats([-inf, 1.0, 3.0, inf]) == (2.0, math.sqrt(2))
    assert report.trimmed_stats(np.array([3.0, 1.0, 2.0, 10.0])) == (
        2.5,
        math.sqrt(0.5),
    )
    for values, shape in (
        ([[1, 9], [2, 3]], "(2, 2)"),
        (None, "()"),
        (3.0, "()"),
    ):
        with pytest.raises(
            ValueError,
            match=re.escape(
                f"values={values!r} must be 1-D (a sequence of numbers), "
                f"got shape {shape}"
            ),
        ):
            report.trimmed_stats(values)


_ROW = {
    "method": "astar_prm",
    "n_nodes": 128,
    "k": 8,
    "length": 10.0,
    "raw_length": 12.0,
    "time_per_plan_s": 0.01,
    "smoothness": 0.5,
    "explored_nodes": 50,
}
_ALL_OK = (
    "| astar_prm | 128 | 8 | 2 | 2/2 (100%) | 10.0 ± 0.0 | 12.0 ± 0.0 "
    "| 10.00 ± 0.00 | 0.500 ± 0.000 | 50 ± 0 |"
)
_NONE_OK = (
    "| astar_prm | 128 | 8 | 2 | 0/2 (0%) | — | — | 10.00 ± 0.00 | — | 50 ± 0 |"
)


@pytest.mark.parametrize(
    "success", [1, 1.0, True, np.True_, np.float32(1), "1", "1.0", "True"]
)
def test_summary_table_success_as_number_bool_or_text(success):
    rows = [dict(_ROW, success=success)] * 2
    assert report.summary_table(rows).splitlines()[2] == _ALL_OK


@pytest.mark.parametrize(
    "success", [0, 0.0, False, np.False_, "0", "0.0", "false", "False"]
)
def test_summary_table_failure_as_number_bool_or_text(success):
    rows = [dict(_ROW, success=success)] * 2
    assert report.summary_table(rows).splitlines()[2] == _NONE_OK


def test_summary_table_integral_float_counts_are_integers():
    rows = [dict(_ROW, success=1, n_nodes=128.0, k="8.0")] + [
        dict(_ROW, success="1", n_nodes="128", k=np.int64(8))
    ]
    # One group, shown as integers.
    assert report.summary_table(rows).splitlines()[2:] == [_ALL_OK]


def test_summary_table_nan_metric_is_shown_not_hidden():
    rows = [dict(_ROW, success=1), dict(_ROW, success=1, smoothness="nan")]
    assert report.summary_table(rows).splitlines()[2] == (
        "| astar_prm | 128 | 8 | 2 | 2/2 (100%) | 10.0 ± 0.0 | 12.0 ± 0.0 "
        "| 10.00 ± 0.00 | nan | 50 ± 0 |"
    )


def test_summary_table_split_column_missing_from_some_rows():
    rows = [dict(_ROW, success=1), dict(_ROW, success=1, radius=0.3)]
    table = report.summary_table(rows).splitlines()
    assert table[2].startswith("| astar_prm | 0.3 | 128 | 8 | 1 |")
    assert table[3].startswith("| astar_prm |  | 128 | 8 | 1 |")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"success": "yes"}, "rows[1]: success='yes' must be 1 or 0"),
        ({"success": 2}, "rows[1]: success=2 must be 1 or 0"),
        ({"success": None}, "rows[1]: success=None must be 1 or 0"),
        ({"success": math.nan}, "rows[1]: success=nan must be 1 or 0"),
        ({"n_nodes": 128.5}, "rows[1]: n_nodes=128.5 must be an integer"),
        ({"n_nodes": "x"}, "rows[1]: n_nodes='x' must be an integer"),
        ({"k": True}, "rows[1]: k=True must be an integer"),
        ({"length": "abc"}, "rows[1]: length='abc' must be a number"),
    ],
)
def test_summary_table_bad_values_name_row_and_column(change, message):
    rows = [dict(_ROW, success=1), {**_ROW, "success": 1, **change}]
    with pytest.raises(ValueError, match=re.escape(message)):
        report.summary_table(rows)


def test_summary_table_missing_column_is_named():
    rows = [dict(_ROW, success=1), dict(_ROW, success=1)]
    del rows[1]["length"]
    with pytest.raises(
        ValueError,
        match=re.escape("rows[1] has no column(s) ['length']; summary_table"),
    ):
        report.summary_table(rows)


SCEN = (
    "version 1\n"
    "0\tmaps/room.map\t32\t24\t3\t20\t28\t3\t31.04163055\n"
    "\n"
    "3 room.map 32 24 28 3 3 20 31.04163055\n"
)


def test_scenarios_parse_and_convert(tmp_path):
    path = tmp_path / "room.map.scen"
    path.write_text(SCEN)
    scs = load_scenarios(path)
    assert len(scs) == 2
    a, b = scs
    assert (a.bucket, a.map_name, a.width, a.height) == (
        0,
        "maps/room.map",
        32,
        24,
    )
    assert a.start_px == (3, 20) and a.goal_px == (28, 3)
    assert a.optimal_length == pytest.approx(31.04163055)
    assert (b.bucket, b.map_name, b.start_px, b.line) == (
        3,
        "room.map",
        (28, 3),
        4,
    )
    gm = GridMap.from_occupancy(_occupancy(), 0.5, (1.0, 2.0))
    start, goal, optimal = scenario_problem(a, gm)
    # Cell centres: x = x0 + (col + 0.5) res, y = y0 + (H - row - 0.5) res.
    np.testing.assert_array_equal(start, [1.0 + 3.5 * 0.5, 2.0 + 3.5 * 0.5])
    np.testing.assert_array_equal(goal, [1.0 + 28.5 * 0.5, 2.0 + 20.5 * 0.5])
    assert optimal == pytest.approx(31.04163055 * 0.5)
    small = GridMap.from_occupancy(np.zeros((5, 5), bool))
    with pytest.raises(ValueError, match="32 x 24 map, but the map is 5 x 5"):
        scenario_problem(a, small)

    bad_lines = {
        "0\troom.map\t32\t24\t3\t20\t28\t3\n": "expected 9 fields",
        "0\troom.map\t32\t24\t3\t2x\t28\t3\t1\n": "start y must be",
        "0\troom.map\t32\t24\t32\t20\t28\t3\t1\n": "outside the 32 x 24",
        "0\troom.map\t32\t24\t3\t20\t28\t3\tnan\n": "optimal length",
        "0\troom.map\t32\t24\t\u0663\t20\t28\t3\t1\n": "start x must be",
    }
    for line, problem in bad_lines.items():
        path.write_text(
            "version 1\n0\troom.map\t32\t24\t1\t1\t2\t2\t1\n" + line
        )
        with pytest.raises(
            ValueError, match=re.escape(f"{path}:3") + ".*" + problem
        ):
            load_scenarios(path)
    # A byte-order mark, CRLF, and a form feed inside a line (not a line
    # break: the numbers are the file's lines).
    path.write_bytes(
        "\ufeffversion 1\r\n0\troom.map\t32\t24\t1\t1\t2\t2\t1\r\n"
        "0\troom.map\t32\t24\t1\t1\f2\t2\t1\n".encode()
    )
    with pytest.raises(ValueError, match=re.escape(f"{path}:3") + ".*9 fields"):
        load_scenarios(path)
    path.write_text("0\troom.map\t32\t24\t1\t1\t2\t2\t1\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}:1") + ".*version"):
        load_scenarios(path)
    path.write_text("version 2\n")
    with pytest.raises(ValueError, match="unsupported scenario version"):
        load_scenarios(path)
    with pytest.raises(FileNotFoundError):
        load_scenarios(tmp_path / "missing.scen")


def test_corrupted_results_are_reported(work, full_run, tmp_path, capsys):
    good = full_run.read_text()
    lines = good.splitlines(keepends=True)
    out = tmp_path / "bad"
    out.mkdir()
    target = out / sweep.RESULTS_NAME
    header = lines[0].rstrip("\n").split(",")
    seed_col = header.index("seed")
    edited = lines[1].split(",")
    edited[seed_col] = "99"
    not_a_number = lines[1].split(",")
    not_a_number[header.index("length")] = "abc"
    corruptions = {
        "line 2: length='abc' is not a number": lines[0]
        + ",".join(not_a_number),
        "wrong header": "a,b,c\n1,2,3\n",
        "empty file": "",
        "incomplete": good[:-5],
        "fields, the header": lines[0] + lines[1].rstrip("\n") + ",x\n",
        "repeats the row": lines[0] + lines[1] + lines[1],
        "row_id does not match": lines[0] + ",".join(edited),
        "unparseable CSV": lines[0] + '"unterminated,\n',
    }
    for problem, text in corruptions.items():
        target.write_text(text)
        with pytest.raises(ValueError, match="not a valid results file"):
            sweep.read_results(target)
        with pytest.raises(ValueError, match=problem):
            sweep.read_results(target)
    # The sweep refuses to touch it, before compiling anything.
    spec = sweep.SweepSpec(
        maps=[str(work / "room.yaml")],
        methods=["prm"],
        nodes=[64],
        k=[6],
        seeds=2,
        out=str(out),
    )
    with pytest.raises(ValueError, match="not a valid results file"):
        sweep.run_sweep(spec, progress=False)
    assert target.read_text() == corruptions["unparseable CSV"]
    args = _args(work, out)
    assert sweep.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxprm: error: ") and err.count("\n") == 1
    assert "not a valid results file" in err


def test_output_that_cannot_be_written_is_one_line(work, tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("a file")
    assert sweep.main(_args(work, blocker)) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxprm: error: ") and err.count("\n") == 1
    assert str(blocker) in err
    assert blocker.read_text() == "a file"


def test_yaml_spec_and_errors(work, tmp_path, capsys):
    good = tmp_path / "sweep.yaml"
    good.write_text(
        f"maps: [{work / 'room.yaml'}]\n"
        "methods: prm\n"
        "nodes: 64\n"
        "k: [4, 6]\n"
        "seeds: [3, 5]\n"
        "radius: 0.3\n"
        "corridor_width: [null, 2.0]\n"
        "options: {k_rule: paper}\n"
        f"out: {tmp_path / 'out'}\n"
    )
    spec = sweep.load_sweep_yaml(good)
    assert spec.methods == ("prm",) and spec.nodes == (64,)
    assert spec.seeds == (3, 5) and spec.radius == (0.3,)
    spec.check()
    groups = sweep.build_groups(spec)
    # k_max = k per configuration; default and explicit widths apart.
    assert [(g.config.k_max, g.default_width) for g in groups] == [
        (4, True),
        (4, False),
        (6, True),
        (6, False),
    ]
    rows = [r for g in groups for r in g.rows]
    assert len({r["row_id"] for r in rows}) == len(rows) == 8
    assert {r["options"] for r in rows} == {'{"k_rule":"paper"}'}
    shared = sweep.SweepSpec(**{**spec.to_dict(), "share_k_compile": True})
    assert [g.config.k_max for g in sweep.build_groups(shared)] == [6, 6]

    bad = tmp_path / "bad.yaml"
    bad.write_text("maps: [a.yaml]\nnodez: 5\nfoo: 1\n")
    with pytest.raises(
        ValueError, match=r"unknown key\(s\) \['foo', 'nodez'\]"
    ):
        sweep.load_sweep_yaml(bad)
    bad.write_text("- not\n- a mapping\n")
    with pytest.raises(ValueError, match="must be a mapping"):
        sweep.load_sweep_yaml(bad)
    bad.write_text("nodes: [64, x]\n")
    with pytest.raises(ValueError, match="nodes"):
        sweep.load_sweep_yaml(bad)
    bad.write_text("maps: [a.yaml\n")
    with pytest.raises(
        ValueError, match=r"malformed YAML: line 2, column 1: expected"
    ):
        sweep.load_sweep_yaml(bad)
    bad.write_bytes(b"\xff\xfemaps: []\n")
    with pytest.raises(ValueError, match="not a UTF-8 text YAML file"):
        sweep.load_sweep_yaml(bad)

    wrong = sweep.SweepSpec(**{**spec.to_dict(), "methods": ["rrt"]})
    with pytest.raises(ValueError, match="valid methods: \\['astar-prm'"):
        wrong.check()
    pairs = sweep.SweepSpec(
        **{**spec.to_dict(), "options": {"compiler_options": FAST_COMPILE}}
    )
    assert pairs.options == {
        "compiler_options": {"xla_cpu_use_fusion_emitters": False}
    }
    again = yaml.safe_load(yaml.safe_dump(pairs.to_dict()))
    assert sweep.SweepSpec(**again).options == pairs.options
    with pytest.raises(ValueError, match="must be a mapping or"):
        sweep.SweepSpec(options={"compiler_options": "fast"})
    opt = sweep.SweepSpec(**{**spec.to_dict(), "options": {"n_nodes": 3}})
    with pytest.raises(ValueError, match="reserved options \\['n_nodes'\\]"):
        opt.check()

    assert sweep.main(["--config", str(bad), "--no-progress"]) == 2
    assert sweep.main(["--config", str(good), "--methods", "rrt"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("jaxprm: error: ") for e in err)
    assert "valid methods" in err[1]


@pytest.mark.parametrize(
    ("key", "values", "message"),
    [
        (
            "maps",
            ["a.map", "./a.map"],
            "maps=['a.map', 'a.map'] repeats 'a.map'",
        ),
        (
            "methods",
            ["prm", "lazy-prm", "prm"],
            "methods=['prm', 'lazy-prm', 'prm'] repeats 'prm'",
        ),
        (
            "heuristics",
            ["manhattan"] * 2,
            "heuristics=['manhattan', 'manhattan'] repeats 'manhattan'",
        ),
        ("nodes", [16, 32, 16], "nodes=[16, 32, 16] repeats 16"),
        ("k", [4, 4], "k=[4, 4] repeats 4"),
        ("seeds", [3, 5, 3], "seeds=[3, 5, 3] repeats 3"),
        ("radius", [0.25, 0.25], "radius=[0.25, 0.25] repeats 0.25"),
        ("eta", [1, 1.0], "eta=[1.0, 1.0] repeats 1.0"),
        ("mu", [0.0, -0.0], "mu=[0.0, -0.0] repeats -0.0"),
        (
            "corridor_fraction",
            [0.5, 0.7, 0.5],
            "corridor_fraction=[0.5, 0.7, 0.5] repeats 0.5",
        ),
        (
            "corridor_width",
            [None, 2.0, None],
            "corridor_width=[None, 2.0, None] repeats None",
        ),
        ("score_weight", [0.5, 0.5], "score_weight=[0.5, 0.5] repeats 0.5"),
        (
            "pairs_px",
            [(1, 2, 3, 4), (5, 6, 7, 8), (1, 2, 3, 4.0)],
            "pairs_px=[(1.0, 2.0, 3.0, 4.0), (5.0, 6.0, 7.0, 8.0), (1.0, "
            "2.0, 3.0, 4.0)] repeats (1.0, 2.0, 3.0, 4.0)",
        ),
        (
            "pairs_world",
            [(0.5, 0.5, 2, 2)] * 2,
            "pairs_world=[(0.5, 0.5, 2.0, 2.0), (0.5, 0.5, 2.0, 2.0)] "
            "repeats (0.5, 0.5, 2.0, 2.0)",
        ),
    ],
)
def test_repeated_grid_values_are_refused(key, values, message):
    # A repeated value would plan the same row twice, and the sweep's own
    # results file would then fail validation ("line 3 repeats the row").
    with pytest.raises(ValueError) as info:
        sweep.SweepSpec(**{"maps": ["a.map"], "out": "out", key: values})
    assert str(info.value) == (
        f"{message}; each value of a grid must be given once"
    )


def test_repeated_grid_values_are_refused_in_yaml_and_cli(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text("maps: [a.map]\nnodes: [16, 16]\nout: out\n")
    with pytest.raises(
        ValueError,
        match=re.escape(f"{path}: nodes=[16, 16] repeats 16; each value"),
    ):
        sweep.load_sweep_yaml(path)
    args = ["--map", "a.map", "--radius", "0.25", "0.25", "--out", "o"]
    assert sweep.main([*args, "--no-progress"]) == 2
    assert capsys.readouterr().err == (
        "jaxprm: error: radius=[0.25, 0.25] repeats 0.25; each value of a "
        "grid must be given once\n"
    )


def test_distinct_grid_values_give_distinct_rows(tmp_path):
    # The F8 sweep, without the repeat: every row has its own row_id.
    save_movingai_map(np.zeros((12, 12), bool), tmp_path / "tiny.map")
    spec = sweep.SweepSpec(
        maps=[str(tmp_path / "tiny.map")],
        methods=["astar-prm"],
        nodes=[16, 32],
        k=[4],
        seeds=2,
        radius=[0.25, 0.0, 0.5],
        pairs_world=[[1.5, 1.5, 10.5, 10.5], [10.5, 1.5, 1.5, 10.5]],
        out=str(tmp_path / "out"),
    )
    spec.check()
    rows = [r for g in sweep.build_groups(spec) for r in g.rows]
    assert len(rows) == 2 * 2 * 3 * 2
    assert len({r["row_id"] for r in rows}) == len(rows)


def test_maps_of_one_file_name_get_distinct_figure_names():
    stems = report._file_stems(["a/room.yaml", "b/room.npy", "c/hall.map"])
    assert stems["c/hall.map"] == "hall"
    assert stems["a/room.yaml"] != stems["b/room.npy"]
    assert all(
        stems[p].startswith("room-") for p in ("a/room.yaml", "b/room.npy")
    )


def test_exponents_without_a_dot_are_numbers_in_sweep_yaml(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("maps: [m.yaml]\nradius: [5e-1, 1e-1]\nout: o\n")
    assert sweep.load_sweep_yaml(path).radius == (0.5, 0.1)
    assert sweep.parse_options(["medial_fraction=2e-1"]) == {
        "medial_fraction": 0.2
    }


def test_one_map_named_twice_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    absolute = str(tmp_path / "a.map")
    for twice in (absolute, "sub/../a.map"):
        with pytest.raises(ValueError, match="repeats") as info:
            sweep.SweepSpec(maps=["a.map", twice], out="out")
        assert str(info.value).startswith("maps=['a.map', ")


def test_resume_refuses_a_changed_map_or_a_second_name(work, tmp_path):
    """Rows are kept only for the map they were planned on, under the name
    they were planned with (the folder's maps.json)."""
    folder = tmp_path / "maps"
    folder.mkdir()
    occ = _occupancy()
    save_ros_map(occ, folder / "room.yaml", resolution=0.5)
    absolute = str(folder / "room.yaml")

    def spec(name):
        return sweep.SweepSpec(
            maps=[name],
            methods=["prm"],
            nodes=[64],
            k=[6],
            seeds=2,
            radius=[0.3],
            pairs_px=[(3, 20, 28, 3)],
            options={"compiler_options": FAST_COMPILE},
            compile_cache=str(work / "jax-cache"),
            out=str(tmp_path / "out"),
        )

    csv_path = sweep.run_sweep(spec(absolute), progress=False)
    before = csv_path.read_bytes()
    record = json.loads((csv_path.parent / sweep.MAPS_NAME).read_text())
    assert list(record) == [absolute]
    assert record[absolute]["file"] == absolute
    # The same map again: nothing to do, nothing rewritten.
    sweep.run_sweep(spec(absolute), progress=False)
    assert csv_path.read_bytes() == before
    # The same file by a relative name would plan every row again.
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with pytest.raises(ValueError, match="give it as"):
            sweep.run_sweep(spec("room.yaml"), progress=False)
    finally:
        os.chdir(cwd)
    # The file edited in place: its rows are not this map's.
    occ[:, 15] = False
    save_ros_map(occ, folder / "room.yaml", resolution=0.5)
    with pytest.raises(ValueError, match="not the map the rows"):
        sweep.run_sweep(spec(absolute), progress=False)
    assert csv_path.read_bytes() == before
    # A damaged record is reported, not trusted.
    (csv_path.parent / sweep.MAPS_NAME).write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a map record"):
        sweep.run_sweep(spec(absolute), progress=False)
