"""The command line: outputs of `plan` and `render`, one-line errors."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

from jaxprm import FAST_COMPILE, PlannerConfig, save_ros_map
from jaxprm.cli import _plan_config, _smoothing_settings, build_parser, main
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
            "--smoothing",
            "none",
            "--fast-compile",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["inputs"]["nodes"] == 256
    assert record["inputs"]["fast_compile"] is True
    # --smoothing none: the shortcut path, unsmoothed.
    assert record["inputs"]["smoothing"] == "none"
    # The settings of the smoothers it does not run are not recorded.
    for name in ("smoothing_steps", "smoothing_rate", "bspline_rounds"):
        assert record["inputs"][name] is None, name
    metrics = record["metrics"]
    assert metrics["smoothed"] is False
    assert metrics["length"] == metrics["shortcut_length"]
    assert plan_function(FAST_COMPILE)._cache_size() == compiled + 1
    assert record["metrics"]["success"] is True
    pts = np.asarray(record["waypoints"])
    np.testing.assert_allclose(pts[0], [2, 2], atol=1e-6)
    np.testing.assert_allclose(pts[-1], [17, 12], atol=1e-6)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    np.testing.assert_allclose(seg, record["metrics"]["length"], rtol=1e-4)
    assert (out / "plan.png").stat().st_size > 1000
    assert "success=True" in capsys.readouterr().out


def test_plan_json_records_the_smoothers_settings():
    assert _smoothing_settings(PlannerConfig(), None) == {
        "smoothing_steps": 200,
        "smoothing_rate": None,
        "smoothing_rate_default": "min(0.1, waypoint spacing / 30)",
        "bspline_rounds": None,
    }
    gradient = PlannerConfig(smoothing_steps=50)
    chosen = _smoothing_settings(gradient, 0.2)
    assert chosen["smoothing_rate"] == 0.2
    assert chosen["smoothing_rate_default"] is None
    bspline = PlannerConfig(smoothing="bspline", bspline_rounds=32)
    assert _smoothing_settings(bspline, None) == {
        "smoothing_steps": None,
        "smoothing_rate": None,
        "smoothing_rate_default": None,
        "bspline_rounds": 32,
    }


def test_plan_smoothing_flags_and_options(small_map):
    """The smoother's flags and --option items reach the PlannerConfig."""
    base = ["plan", str(small_map), "--nodes", "128", "--k", "8"]
    args = ["--smoothing-steps", "7", "--smoothing-rate", "0.05"]
    args += ["--option", "k_rule=paper", "--option", "num_waypoints=16"]
    parsed = build_parser().parse_args([*base, *args])
    config, options = _plan_config(parsed)
    assert options == {"k_rule": "paper", "num_waypoints": 16}
    assert (config.smoothing_steps, config.k_rule) == (7, "paper")
    assert config.num_waypoints == 16 and config.keep_roadmap
    # The optimiser is Adam with the given step: its first update of a
    # gradient g is -0.05 * sign(g).
    grad = jnp.array([1.0, -2.0])
    step, _ = config.optimizer.update(grad, config.optimizer.init(grad))
    np.testing.assert_allclose(step, [-0.05, 0.05], rtol=1e-5)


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
        (["--option", "bogus=1"], "PlannerConfig has no field 'bogus'"),
        (["--option", "n_nodes=5"], "--option n_nodes: use --nodes"),
        (["--option", "k_rule"], "must be NAME=VALUE"),
        (["--option", "k_rule=[paper"], "k_rule=\\[paper'.*not YAML"),
        (["--option", "k_rule=5"], "k_rule=5 must be one of"),
        (["--smoothing-rate", "0"], "--smoothing-rate=0 must be > 0"),
        (["--smoothing-steps", "0"], "smoothing_steps=0 is too small"),
        (["--seed", str(10**20)], r"--seed 10{20} must be in \[0, 2\*\*32\)"),
        (
            ["--start", "2", "2", "--goal", "17", "12", "--radius", "1e39"],
            "radius=1e\\+39 must be finite in float32",
        ),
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


@pytest.mark.parametrize("command", ["plan", "render"])
def test_out_that_cannot_be_a_folder_fails_before_planning(
    small_map, tmp_path, capsys, monkeypatch, command
):
    def no_planning(*args, **kwargs):
        raise AssertionError("planned before checking --out")

    monkeypatch.setattr("jaxprm.planner.plan", no_planning)
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a folder")
    for out in (blocker, blocker / "sub"):
        args = [command, str(small_map), "--out", str(out)]
        if command == "plan":
            args[2:2] = ["--start", "2", "2", "--goal", "17", "12"]
        rc = main(args)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1
        assert f"{blocker} exists and is not a folder" in err[0]
    assert blocker.read_text() == "a file, not a folder"
