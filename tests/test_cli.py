"""The command line: outputs of `plan` and `render`, one-line errors."""

import json

import numpy as np
import pytest

from jaxprm import FAST_COMPILE, save_ros_map
from jaxprm.cli import main
from jaxprm.planner import plan_function


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    occ = np.zeros((30, 40), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:18, 20] = True
    path = tmp_path_factory.mktemp("map") / "room.yaml"
    save_ros_map(occ, path, resolution=0.5, origin=(0.0, 0.0))
    return path


def test_plan_writes_json_and_png(small_map, tmp_path, capsys):
    out = tmp_path / "out"
    compiled = plan_function(FAST_COMPILE)._cache_size()
    rc = main(
        [
            "plan",
            str(small_map),
            "--start",
            "2",
            "2",
            "--goal",
            "17",
            "12",
            "--nodes",
            "256",
            "--k",
            "8",
            "--radius",
            "0.3",
            "--method",
            "prm",
            "--fast-compile",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["inputs"]["nodes"] == 256
    assert record["inputs"]["fast_compile"] is True
    assert plan_function(FAST_COMPILE)._cache_size() == compiled + 1
    assert record["metrics"]["success"] is True
    pts = np.asarray(record["waypoints"])
    np.testing.assert_allclose(pts[0], [2, 2], atol=1e-6)
    np.testing.assert_allclose(pts[-1], [17, 12], atol=1e-6)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    np.testing.assert_allclose(seg, record["metrics"]["length"], rtol=1e-4)
    assert (out / "plan.png").stat().st_size > 1000
    assert "success=True" in capsys.readouterr().out


def test_render_writes_png(small_map, tmp_path):
    assert main(["render", str(small_map), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "map.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args, message",
    [
        (["--start", "-5", "-5", "--goal", "17", "12"], "start=.*off the map"),
        (
            ["--start", "10.25", "12", "--goal", "17", "12"],
            "inside an obstacle",
        ),
        (["--start", "2", "2", "--goal", "2", "2"], "start equals goal"),
        (["--start", "2", "2", "--goal", "17", "12", "--k", "0"], "k_max=0"),
        (
            ["--start", "2", "2", "--goal", "17", "12", "--radius", "-1"],
            "radius=-1.0 must be >= 0",
        ),
        (
            ["--start", "2", "2", "--goal", "17", "12", "--method", "rrt"],
            "method='rrt'",
        ),
        (["--start", "2", "2"], "--goal is required"),
    ],
)
def test_bad_input_prints_one_line_and_exits_2(
    small_map, tmp_path, capsys, args, message
):
    rc = main(["plan", str(small_map), *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("jaxprm: error: ")
    assert __import__("re").search(message, err[0])


def test_missing_map_file(tmp_path, capsys):
    rc = main(["plan", str(tmp_path / "nope.yaml"), "--out", str(tmp_path)])
    assert rc == 2
    assert "nope.yaml" in capsys.readouterr().err
