"""The bad-input catalogue: every invalid input to the public API and CLI.

`CATALOGUE` is the single source of README's bad-input table (one row per
entry, checked by `test_readme_table_is_the_catalogue`); each entry is run
by `test_bad_input` and must raise its exception with its message. Rows
whose answer is a status flag rather than an exception name the test that
checks them. Nothing here compiles the planner: every error is raised on
the host, before tracing.
"""

from __future__ import annotations

import dataclasses
import fcntl
import importlib
import os
import re
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxprm
from jaxprm import PlannerConfig, plot, sweep
from jaxprm.cli import main
from jaxprm.scenarios import load_scenarios

README = Path(__file__).resolve().parent.parent / "README.md"
START, GOAL = (2.0, 2.0), (12.0, 8.0)
IN_BLOCK = (5.75, 6.75)  # inside the block (cells 5..8 x 10..13)
NEAR_BLOCK = (4.8, 6.75)  # 0.2 m from it
CLI = "CLI (exit 2)"


def _truncated_roadmap(w) -> Path:
    """A small saved roadmap, cut in half."""
    n, k = 4, 2
    rm = jaxprm.Roadmap(
        nodes=np.zeros((n, 2), np.float32),
        node_valid=np.ones(n, bool),
        nbr=np.full((n, k), n, np.int32),
        weight=np.full((n, k), np.inf, np.float32),
        k_node=np.full(n, k, np.int32),
    )
    path = jaxprm.save_roadmap(w.dir / "t.npz", rm)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


@dataclasses.dataclass(frozen=True)
class Bad:
    api: str  # what is called
    input: str  # what is wrong, as the README says it
    error: str  # exception type, or "returns" for a status flag
    message: str  # excerpt of the message (or the flag)
    run: Callable | None = None  # run(w) must raise; None: see `test`
    test: str | None = None  # module::function that checks a "returns" row


class Workspace:
    """A small map, its files and a configuration, in a temporary folder."""

    def __init__(self, folder: Path):
        self.dir = folder
        occ = np.zeros((20, 30), bool)
        occ[5:9, 10:14] = True
        self.occ = occ
        self.map = jaxprm.GridMap.from_occupancy(occ, 0.5)
        self.config = PlannerConfig(n_nodes=64, k_max=8)
        self.key = jax.random.key(0)
        self.yaml = jaxprm.save_ros_map(occ, folder / "room.yaml", 0.5)
        (folder / "png").mkdir()
        self.png = jaxprm.save_ros_map(
            occ, folder / "png" / "room.yaml", 0.5, image_format="png"
        ).with_suffix(".png")
        self.pgm = self.yaml.with_suffix(".pgm")
        self.movingai = jaxprm.save_movingai_map(occ, folder / "room.map")

    def plan(self, start=START, goal=GOAL, **kw):
        return jaxprm.plan(self.map, start, goal, self.key, self.config, **kw)

    def batch(self, n=2, starts=None, goals=None, keys=None, maps=None, **kw):
        starts = [START] * n if starts is None else starts
        goals = [GOAL] * n if goals is None else goals
        keys = jax.random.split(self.key, n) if keys is None else keys
        maps = self.map if maps is None else maps
        return jaxprm.plan_batch(maps, starts, goals, keys, self.config, **kw)

    def file(self, name: str, data: bytes | str) -> Path:
        path = self.dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            data = data.encode()
        path.write_bytes(data)
        return path

    def yaml_with(self, name: str, text: str) -> Path:
        return self.file(name, text)

    def cli(self, *args):
        return main([*map(str, args), "--out", str(self.dir / "out")])

    def cli_plan(self, *args):
        return self.cli("plan", self.yaml, *args)

    def sweep_spec(self, out: Path):
        return sweep.SweepSpec(
            maps=[str(self.yaml)],
            methods=["prm"],
            nodes=[64],
            k=[6],
            seeds=2,
            out=str(out),
        )


def _corrupt_results(w: Workspace, text: str):
    out = w.dir / "sweep-bad"
    out.mkdir(exist_ok=True)
    (out / sweep.RESULTS_NAME).write_text(text)
    sweep.run_sweep(w.sweep_spec(out), progress=False)


def _with_field(w: Workspace, column: str, value: str) -> str:
    """A one-row results.csv, valid but for `column`, which holds `value`."""
    header = sweep.results_header(["success", "length"])
    row = dict.fromkeys(header, "")
    row.update(map="m.yaml", method="prm", seed="0", success="1")
    row[sweep.KEY_COLUMN] = sweep.row_id(row)
    row[column] = value
    return ",".join(header) + "\n" + ",".join(row[c] for c in header) + "\n"


def _summary_row(**change) -> dict:
    """One `summary_table` row; a None value drops the column."""
    row = dict(method="prm", n_nodes=64, k=6, success=1, length=10.0,
               raw_length=12.0, time_per_plan_s=0.01, smoothness=0.5,
               explored_nodes=50)  # fmt: skip
    row.update(change)
    return {key: value for key, value in row.items() if value is not None}


def _with_x64(run):
    with jax.enable_x64(True):
        return run()


def _axes():
    from matplotlib.figure import Figure

    return Figure().add_subplot()


def _planned(w: Workspace):
    """A small single plan, made once."""
    if not hasattr(w, "one_plan"):
        config = PlannerConfig(n_nodes=64, k_max=8, smoothing="none")
        w.one_plan = jaxprm.plan(w.map, START, GOAL, w.key, config)
    return w.one_plan


def _locked_sweep(w: Workspace):
    out = w.dir / "sweep-locked"
    out.mkdir(exist_ok=True)
    fd = os.open(out / sweep.LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        sweep.run_sweep(w.sweep_spec(out), progress=False)
    finally:
        os.close(fd)


def _png_bytes(w: Workspace) -> bytes:
    return w.png.read_bytes()


def _pgm_bytes(w: Workspace) -> bytes:
    return w.pgm.read_bytes()


SCEN_LINE = "0\troom.map\t30\t20\t1\t1\t25\t15\t30.0\n"
V = "ValueError"
FNF = "FileNotFoundError"
RES = "ResourceError"

CATALOGUE = [
    # plan: the problem.
    Bad("plan", "start off the map", V, "start=(-1, 2) is off the map",
        lambda w: w.plan(start=(-1.0, 2.0))),
    Bad("plan", "start inside an obstacle", V, "is inside an obstacle",
        lambda w: w.plan(start=IN_BLOCK)),
    Bad("plan", "start within the radius of an obstacle", V,
        "m from an obstacle, within the radius 0.5 m",
        lambda w: w.plan(start=NEAR_BLOCK, radius=0.5)),
    Bad("plan", "start clear, but not by a margin the collision certificate "
        "can prove (a larger `PlannerConfig.window` proves more)", V,
        "certificate proves only",
        lambda w: w.plan(start=(3.9, 6.75), radius=1.0)),
    Bad("plan", "goal off the map, in or near an obstacle", V,
        "goal=(5.75, 6.75) is inside an obstacle",
        lambda w: w.plan(goal=IN_BLOCK)),
    Bad("plan", "goal equal to start", V, "start equals goal",
        lambda w: w.plan(goal=START)),
    Bad("plan", "NaN or inf coordinate", V, "must be finite",
        lambda w: w.plan(start=(np.nan, 2.0))),
    Bad("plan", "start not a pair of numbers", V,
        "start must be (x, y), got shape (3,)",
        lambda w: w.plan(start=(1.0, 2.0, 3.0))),
    Bad("plan", "key not a single PRNG key", V, "key must be a single key",
        lambda w: jaxprm.plan(w.map, START, GOAL,
                              jax.random.split(w.key, 2), w.config)),
    Bad("plan", "key not a key at all", V,
        "key='x' must be a typed PRNG key (jax.random.key) or a uint32 [2]",
        lambda w: jaxprm.plan(w.map, START, GOAL, "x", w.config)),
    Bad("plan, plan_batch, replan, replan_batch", "jax_enable_x64 on", V,
        "the planner computes in float32 and does not run with "
        "jax_enable_x64 on", lambda w: _with_x64(w.plan)),
    Bad("plan", "a batched map", V, "plan needs a single (unbatched) GridMap",
        lambda w: jaxprm.plan(jaxprm.stack_maps([w.map]), START, GOAL,
                              w.key, w.config)),
    Bad("describe", "a batch of statuses, or a value no Status has", V,
        "status=512 is not a Status value",
        lambda w: jaxprm.describe(512)),
    Bad("PlanResult.waypoints, raw_waypoints",
        "an index on a single result, or one out of range or not an int", V,
        "a single (unbatched) result takes no index, got i=0",
        lambda w: _planned(w).waypoints(0)),
    # plan / plan_batch: traced parameters.
    Bad("plan, plan_batch", "k < 1", V, "k=0 must be >= 1",
        lambda w: w.plan(k=0)),
    Bad("plan, plan_batch", "k > k_max", V, "k=9 must be <= 8",
        lambda w: w.plan(k=9)),
    Bad("plan, plan_batch", "k not an integer", V, "k=2.5 must be an integer",
        lambda w: w.plan(k=2.5)),
    Bad("plan, plan_batch", "radius negative", V, "radius=-0.1 must be >= 0",
        lambda w: w.plan(radius=-0.1)),
    Bad("plan, plan_batch", "radius NaN or inf", V,
        "radius=nan must be finite", lambda w: w.plan(radius=np.nan)),
    Bad("plan, plan_batch", "a parameter beyond float32 range", V,
        "radius=1e+39 must be finite in float32",
        lambda w: w.plan(radius=1e39)),
    Bad("plan", "radius far larger than the map (no window of that size is "
        "built)", V, "within the radius 1e+06 m",
        lambda w: w.plan(radius=1e6)),
    Bad("plan, plan_batch", "eta < 1 (or NaN, inf)", V,
        "eta=0.5 must be >= 1", lambda w: w.plan(eta=0.5)),
    Bad("plan, plan_batch", "mu negative (or NaN, inf)", V,
        "mu=-1.0 must be >= 0", lambda w: w.plan(mu=-1.0)),
    Bad("plan, plan_batch", "corridor_fraction outside [0, 1]", V,
        "corridor_fraction=1.5 must be <= 1.0",
        lambda w: w.plan(corridor_fraction=1.5)),
    Bad("plan, plan_batch", "corridor_width or cell_size <= 0", V,
        "corridor_width=0.0 must be > 0.0",
        lambda w: w.plan(corridor_width=0.0)),
    Bad("plan, plan_batch", "score_weight negative", V,
        "score_weight=-1.0 must be >= 0", lambda w: w.plan(score_weight=-1.0)),
    Bad("plan, plan_batch", "smoothing_weights not three numbers >= 0", V,
        "smoothing_weights must be (length, safety, curvature)",
        lambda w: w.plan(smoothing_weights=(1.0, 2.0))),
    Bad("plan, plan_batch", "a parameter of the wrong type", V,
        "radius must be numeric", lambda w: w.plan(radius="big")),
    Bad("plan, plan_batch", "keep_roadmap not True or False", V,
        "keep_roadmap='yes' must be True or False",
        lambda w: w.plan(keep_roadmap="yes")),
    # PlannerConfig.
    Bad("PlannerConfig", "n_nodes too small", V, "n_nodes=1 must be >= 2",
        lambda w: PlannerConfig(n_nodes=1)),
    Bad("PlannerConfig", "k_max >= n_nodes", V, "k_max=8 must be < n_nodes=8",
        lambda w: PlannerConfig(n_nodes=8, k_max=8)),
    Bad("PlannerConfig", "k_max < 1", V, "k_max=0 must be >= 1",
        lambda w: PlannerConfig(k_max=0)),
    Bad("PlannerConfig", "a size that is not an int", V,
        "n_nodes=10.5 must be an int", lambda w: PlannerConfig(n_nodes=10.5)),
    Bad("PlannerConfig", "an unknown method (heuristic, rule, smoother)", V,
        "method='rrt' must be one of", lambda w: PlannerConfig(method="rrt")),
    Bad("PlannerConfig", "edge_buffer outside (0, 1]", V,
        "edge_buffer=0 must be in (0, 1]",
        lambda w: PlannerConfig(edge_buffer=0)),
    Bad("PlannerConfig", "pair_buffer outside (0, 1] or NaN", V,
        "pair_buffer=nan must be in (0, 1]",
        lambda w: PlannerConfig(pair_buffer=float("nan"))),
    Bad("PlannerConfig", "medial_fraction outside [0, 1] or NaN", V,
        "medial_fraction=1.5 must be in [0, 1]",
        lambda w: PlannerConfig(medial_fraction=1.5)),
    Bad("PlannerConfig", "keep_roadmap not a bool", V,
        "keep_roadmap='yes' must be True or False",
        lambda w: PlannerConfig(keep_roadmap="yes")),
    Bad("PlannerConfig", "optimizer not an optax GradientTransformation", V,
        "optimizer='adam' must be None or an optax GradientTransformation",
        lambda w: PlannerConfig(optimizer="adam")),
    Bad("PlannerConfig", "path_capacity < 2", V,
        "path_capacity=1 must be >= 2",
        lambda w: PlannerConfig(path_capacity=1)),
    Bad("PlannerConfig", "smoothing steps or B-spline rounds < 1", V,
        "bspline_rounds=0 is too small or not an int",
        lambda w: PlannerConfig(bspline_rounds=0)),
    Bad("PlannerConfig", "compiler_options not a mapping or pairs", V,
        "compiler_options='fast' must be a mapping or (name, value) pairs",
        lambda w: PlannerConfig(compiler_options="fast")),
    Bad("plan, plan_batch", "a compiler option XLA does not know", V,
        "No such compile option: 'xla_no_such_option'",
        lambda w: jaxprm.plan(w.map, START, GOAL, w.key, PlannerConfig(
            n_nodes=64, k_max=8, compiler_options={"xla_no_such_option": 1}))),
    # plan_batch: shapes.
    Bad("plan_batch", "goals and starts of different lengths", V,
        "goals shape (3, 2) does not match starts shape (2, 2)",
        lambda w: w.batch(goals=[GOAL] * 3)),
    Bad("plan_batch", "starts not [B, 2]", V,
        "starts must have shape [B, 2], got (2, 3)",
        lambda w: w.batch(starts=[(1.0, 2.0, 3.0)] * 2)),
    Bad("plan_batch", "no problems", V, "plan_batch needs at least one problem",
        lambda w: w.batch(starts=np.zeros((0, 2)), goals=np.zeros((0, 2)))),
    Bad("plan_batch", "keys for another batch size", V,
        "keys must have shape [2]",
        lambda w: w.batch(keys=jax.random.split(w.key, 3))),
    Bad("plan_batch", "a parameter array of another length", V,
        "radius must be a scalar or have shape [2], got (3,)",
        lambda w: w.batch(radius=[0.1, 0.2, 0.3])),
    Bad("plan_batch", "a list of maps of another length", V,
        "3 maps given for 2 problems", lambda w: w.batch(maps=[w.map] * 3)),
    Bad("plan_batch", "stacked maps of another batch size", V,
        "stacked maps have batch shape (3,), but there are 2 problems",
        lambda w: w.batch(maps=jaxprm.stack_maps([w.map] * 3))),
    Bad("plan_batch", "grid_maps not maps", V,
        "grid_maps must be a GridMap", lambda w: w.batch(maps=w.occ)),
    Bad("plan_batch", "an invalid start or goal (off the map, in or near an "
        "obstacle, equal, NaN)", "returns", "success False, INVALID_START / "
        "INVALID_GOAL for that problem only",
        test="test_fuzz::test_edge_cases_behave"),
    Bad("plan_batch", "start and goal closer than 1e-3 cell (not equal)",
        "returns", "success False, INVALID_GOAL (they count as equal)",
        test="test_fuzz::test_edge_cases_behave"),
    Bad("plan", "start and goal closer than 1e-3 cell (not equal)", V,
        "are closer than 0.001 cell",
        lambda w: w.plan(goal=(START[0] + 1e-5, START[1]))),
    # Resources.
    Bad("plan, plan_batch", "estimated memory above the available memory",
        RES, "needs an estimated",
        lambda w: jaxprm.plan(w.map, START, GOAL, w.key,
                              PlannerConfig(n_nodes=10**9, k_max=10))),
    Bad("estimate_plan_bytes", "a batch, map size, map or device count < 1",
        V, "map_shape[0]=-100 must be >= 1",
        lambda w: jaxprm.estimate_plan_bytes(w.config, 4, (-100, 100))),
    Bad("estimate_plan_bytes", "a size that is not an integer", V,
        "batch=2.5 must be an integer >= 1",
        lambda w: jaxprm.estimate_plan_bytes(w.config, 2.5, (10, 10))),
    # Maps in memory.
    Bad("GridMap.from_occupancy", "zero size", V, "occupancy has zero size",
        lambda w: jaxprm.GridMap.from_occupancy(np.zeros((0, 5), bool))),
    Bad("GridMap.from_occupancy", "not 2-D", V,
        "occupancy must be a 2-D [H, W] grid",
        lambda w: jaxprm.GridMap.from_occupancy(np.zeros(5, bool))),
    Bad("GridMap.from_occupancy", "wrong dtype (strings, objects)", V,
        "occupancy must be boolean or numeric",
        lambda w: jaxprm.GridMap.from_occupancy(np.full((2, 2), "x"))),
    Bad("GridMap.from_occupancy", "NaN or inf cells", V,
        "occupancy contains NaN or inf",
        lambda w: jaxprm.GridMap.from_occupancy(np.full((2, 2), np.nan))),
    Bad("GridMap.from_occupancy", "more than 30000 cells a side", V,
        "exceeds 30000 cells a side",
        lambda w: jaxprm.GridMap.from_occupancy(
            np.broadcast_to(np.zeros(1, bool), (1, 30_001)))),
    Bad("GridMap.from_occupancy", "resolution <= 0, NaN, inf or huge", V,
        "resolution=0 must be finite and > 0",
        lambda w: jaxprm.GridMap.from_occupancy(w.occ, 0)),
    Bad("GridMap.from_occupancy, load_map",
        "resolution or origin beyond float32 (a map stores float32)", V,
        "resolution=1e-46 is outside float32's normal range",
        lambda w: jaxprm.GridMap.from_occupancy(w.occ, 1e-46)),
    Bad("GridMap.from_occupancy", "origin not two finite numbers", V,
        "origin=(nan, 0) must be finite",
        lambda w: jaxprm.GridMap.from_occupancy(w.occ, 1.0, (np.nan, 0))),
    Bad("GridMap.from_occupancy, load_map",
        "an origin so far from 0 that float32 coordinates are coarser than "
        "a quarter cell (e.g. UTM)", V,
        "float32 world coordinates there are 0.5 m apart",
        lambda w: jaxprm.GridMap.from_occupancy(w.occ, 0.05, (5e5, 5.6e6))),
    Bad("plan", "an all-obstacle map", V, "is inside an obstacle",
        lambda w: jaxprm.plan(
            jaxprm.GridMap.from_occupancy(np.ones((20, 30), bool), 0.5),
            START, GOAL, w.key, w.config)),
    Bad("plan_batch", "an all-obstacle map", "returns",
        "INVALID_START and INVALID_GOAL",
        test="test_fuzz::test_edge_cases_behave"),
    Bad("stack_maps", "no maps", V, "stack_maps needs at least one map",
        lambda w: jaxprm.stack_maps([])),
    # Map files.
    Bad("load_map", "a missing file", FNF, "map file not found",
        lambda w: jaxprm.load_map(w.dir / "nope.yaml")),
    Bad("load_map", "a path that is not a str or os.PathLike", V,
        "map path must be a str or os.PathLike, got int",
        lambda w: jaxprm.load_map(5)),
    Bad("load_map", "a resolution or origin override that is not a number "
        "(a bool included)", V, "resolution must be a number, got True",
        lambda w: jaxprm.load_map(w.pgm, resolution=True)),
    Bad("load_map", "an unknown extension", V,
        "unknown map file extension '.txt'",
        lambda w: jaxprm.load_map(w.file("m.txt", "x"))),
    Bad("load_map", "YAML: malformed or truncated", V, "malformed YAML",
        lambda w: jaxprm.load_map(
            w.yaml_with("t.yaml", "image: room.pgm\norigin: [0.0, 0."))),
    Bad("load_map", "YAML: a required key missing", V,
        "missing required key 'resolution'",
        lambda w: jaxprm.load_map(w.yaml_with("k.yaml", "image: room.pgm\n"))),
    Bad("load_map", "YAML: a value out of range (resolution, origin, "
        "thresholds, mode, negate)", V, "resolution=-1 must be finite and > 0",
        lambda w: jaxprm.load_map(
            w.yaml_with("r.yaml", "image: room.pgm\nresolution: -1\n"))),
    Bad("load_map", "YAML: a number beyond float range (`1e400` too: "
        "exponents without a dot are numbers, as in ROS)", V,
        "must be finite and > 0",
        lambda w: jaxprm.load_map(w.yaml_with(
            "h.yaml", "image: room.pgm\nresolution: " + "9" * 400 + "\n"))),
    Bad("load_map", "YAML: image path missing or pointing nowhere "
        "(relative paths resolve from the YAML's folder, `..` included)",
        FNF, "map image not found",
        lambda w: jaxprm.load_map(w.yaml_with(
            "n.yaml", "image: ../../nowhere/x.pgm\nresolution: 1\n"))),
    Bad("load_map", "YAML: image path empty or not a string", V,
        "image must be a non-empty file name",
        lambda w: jaxprm.load_map(
            w.yaml_with("e.yaml", "image: ''\nresolution: 1\n"))),
    Bad("load_map", "PGM: truncated pixel data", V,
        "cannot decode or convert image: image file is truncated",
        lambda w: jaxprm.load_map(w.file("t.pgm", _pgm_bytes(w)[:-40]))),
    Bad("load_map", "PGM: truncated header", V, "cannot open image",
        lambda w: jaxprm.load_map(w.file("h.pgm", _pgm_bytes(w)[:9]))),
    Bad("load_map", "PNG: corrupted", V, "cannot open image",
        lambda w: jaxprm.load_map(w.file("c.png", b"\x89PNG" + bytes(60)))),
    Bad("load_map", "PNG: truncated image data", V,
        "cannot decode or convert image",
        lambda w: jaxprm.load_map(
            w.file("t.png", _png_bytes(w)[: len(_png_bytes(w)) // 2]))),
    Bad("load_map", "an image beyond 10^8 pixels (decompression bomb, read "
        "from the header)", V, "possible decompression bomb",
        lambda w: jaxprm.load_map(w.file("b.pgm", b"P5\n20000 10000\n255\n"))),
    Bad("load_map", ".map: truncated", V,
        "MovingAI map has 10 rows, header says height 20",
        lambda w: jaxprm.load_map(w.file(
            "t.map", "\n".join(w.movingai.read_text().split("\n")[:14])))),
    Bad("load_map", ".map: bad header", V, "malformed MovingAI header",
        lambda w: jaxprm.load_map(w.file("h.map", "type octile\nheight 2\n"))),
    Bad("load_map", ".map: unknown terrain character", V,
        "unknown MovingAI terrain character 'x'",
        lambda w: jaxprm.load_map(
            w.file("x.map", "type octile\nheight 1\nwidth 2\nmap\n.x\n"))),
    Bad("load_map", ".npy: not an array, wrong dtype or shape", V,
        "not a valid .npy file",
        lambda w: jaxprm.load_map(w.file("g.npy", b"garbage"))),
    Bad("save_ros_map", "a YAML path not ending in .yaml or .yml (its "
        "image would overwrite it)", V,
        "a ROS map's YAML file must end in .yaml or .yml",
        lambda w: jaxprm.save_ros_map(w.occ, w.dir / "room.pgm")),
    # Scenarios.
    Bad("load_scenarios", "a missing file", FNF, "no such scenario file",
        lambda w: load_scenarios(w.dir / "nope.scen")),
    Bad("load_scenarios", "no 'version 1' header", V,
        "expected a 'version 1' header",
        lambda w: load_scenarios(w.file("a.scen", SCEN_LINE))),
    Bad("load_scenarios", "a truncated line", V, "expected 9 fields",
        lambda w: load_scenarios(
            w.file("b.scen", "version 1\n" + SCEN_LINE[:20]))),
    Bad("load_scenarios", "a start or goal outside the stated map", V,
        "lies outside the 30 x 20 map",
        lambda w: load_scenarios(w.file(
            "c.scen", "version 1\n0\troom.map\t30\t20\t30\t1\t2\t2\t3.0\n"))),
    Bad("load_scenarios", "binary data", V, "scenario file is not text",
        lambda w: load_scenarios(w.file("d.scen", b"\xff\xfe\x00"))),
    # Smoothing and timed trajectories (checked where values are concrete).
    Bad("trajectory_cost, smooth_path", "waypoints not [M, 2], or M < 2", V,
        "waypoints must have shape [M, 2], got (4,)",
        lambda w: jaxprm.trajectory_cost([1.0, 2.0, 3.0, 4.0], w.map)),
    Bad("trajectory_cost, smooth_path",
        "a negative or NaN weight or radius", V,
        "weights.safety=-1 must be finite and >= 0",
        lambda w: jaxprm.smooth_path(
            [[1.0, 1.0], [4.0, 4.0]], w.map, weights=(1.0, -1.0, 1.0))),
    Bad("trajectory_cost, smooth_path", "temperature or softness <= 0", V,
        "temperature=0 must be finite and > 0",
        lambda w: jaxprm.trajectory_cost(
            [[1.0, 1.0], [4.0, 4.0]], w.map, temperature=0.0)),
    Bad("time_trajectory", "speed <= 0, NaN or not one number", V,
        "speed=array(0.) must be finite and > 0",
        lambda w: jaxprm.time_trajectory(
            np.zeros((3, 2)), 3, np.array(0.0))),
    Bad("time_trajectory, timed_trajectory_cost, smooth_timed_path",
        "t0 NaN, inf or beyond +-MAX_TIME_S", V, "t0=nan must be one finite "
        "number", lambda w: jaxprm.time_trajectory(
            np.zeros((3, 2)), 3, 1.0, t0=np.nan)),
    Bad("smooth_path, smooth_timed_path", "steps not an int >= 0", V,
        "steps=2.5 must be an int >= 0",
        lambda w: jaxprm.smooth_path(
            [[1.0, 1.0], [4.0, 4.0]], w.map, steps=2.5)),
    Bad("smooth_path, smooth_timed_path",
        "optimizer not an optax GradientTransformation", V,
        "optimizer='adam' must be None or an optax GradientTransformation",
        lambda w: jaxprm.smooth_path(
            [[1.0, 1.0], [4.0, 4.0]], w.map, optimizer="adam")),
    Bad("moving_obstacles", "a disc or box that is not (size, times, "
        "centres)", V, "obstacle 0: a disc must be (radius, times, centres)",
        lambda w: jaxprm.moving_obstacles(discs=[(0.5, [0.0])])),
    Bad("moving_obstacles", "a value beyond float32", V,
        "obstacle 0: values must be finite in float32",
        lambda w: jaxprm.moving_obstacles(discs=[(1e39, [0.0], [[1, 5]])])),
    Bad("timed_map", "NaN or inf in any frame of an occupancy stack", V,
        "frame 1: occupancy contains NaN or inf",
        lambda w: jaxprm.timed_map(
            np.stack([np.zeros((3, 3)), np.full((3, 3), np.nan)]), [0, 1])),
    Bad("timed_trajectory_cost, smooth_timed_path, check_timed",
        "a GridMap where a TimedMap is needed", V,
        "timed must be a TimedMap (jaxprm.timed_map), got GridMap",
        lambda w: jaxprm.timed_trajectory_cost(
            np.zeros((3, 2)), w.map, speed=1.0)),
    Bad("timed_distance, window_map", "a GridMap where a TimedMap is needed",
        V, "timed must be a TimedMap (jaxprm.timed_map), got GridMap",
        lambda w: jaxprm.window_map(w.map, 0.0, 1.0)),
    # Point and segment queries, search (checked where values are concrete;
    # a traced negative radius counts as 0).
    Bad("points_free, certify_segments, check_timed",
        "radius negative or NaN (it would certify points in obstacles)", V,
        "radius=-1 must be finite and >= 0",
        lambda w: jaxprm.points_free(w.map, np.array([IN_BLOCK]), -1.0)),
    Bad("clearance_lower_bound, points_free, certify_segments, path_metrics",
        "window < 1", V, "window=0 must be an int >= 1",
        lambda w: jaxprm.clearance_lower_bound(
            w.map, np.array([START]), window=0)),
    Bad("sdf_at, world_to_pixel, pixel_to_world, the queries above",
        "a batched map", V,
        "sdf_at needs a single (unbatched) GridMap, got batch shape (1,)",
        lambda w: jaxprm.sdf_at(
            jaxprm.stack_maps([w.map]), np.array([START]))),
    Bad("sdf_at, world_to_pixel, pixel_to_world, the queries above",
        "points not [..., 2]", V, "xy must have shape [..., 2], got (1, 3)",
        lambda w: jaxprm.world_to_pixel(w.map, [[1.0, 2.0, 3.0]])),
    Bad("certify_segments", "no segments, or starts and ends not both [E, 2]",
        V, "starts and ends must both be [E, 2], got (2,) and (2,)",
        lambda w: jaxprm.certify_segments(
            w.map, np.array(START), np.array(GOAL), 0.1)),
    Bad("relax, extract_path", "source or target not a node", V,
        "source=4 must be in [0, 4)",
        lambda w: jaxprm.relax(np.array([[1], [2], [3], [4]]),
                               np.ones((4, 1)), 4, 3)),
    Bad("relax", "heuristic, priority or g_init not one value per node", V,
        "g_init must have shape [4] (one per node), got (2,)",
        lambda w: jaxprm.relax(np.array([[1], [2], [3], [4]]),
                               np.ones((4, 1)), 0, 3, g_init=np.zeros(2))),
    Bad("relax", "an edge weight <= 0 or NaN", V,
        "weight=-1 must be > 0 (inf: no edge)",
        lambda w: jaxprm.relax(np.array([[1], [2], [3], [4]]),
                               -np.ones((4, 1)), 0, 3)),
    Bad("relax", "eta < 1 or not finite", V, "eta=0.5 must be finite and >= 1",
        lambda w: jaxprm.relax(np.array([[1], [2], [3], [4]]),
                               np.ones((4, 1)), 0, 3, eta=0.5)),
    Bad("extract_path", "capacity < 1", V, "capacity=0 must be an int >= 1",
        lambda w: jaxprm.extract_path(np.array([4, 0, 1, 2]), 0, 3, 0)),
    Bad("plot_map, plot_roadmap, plot_path, plot_start_goal, map_extent",
        "inputs of the wrong kind or shape", V,
        "waypoints must be [n, 2], got shape (3,)",
        lambda w: plot.plot_path(_axes(), [1.0, 2.0, 3.0])),
    # Saved roadmaps (tests/test_replanning.py flips bytes of real ones).
    Bad("save_roadmap", "not a Roadmap", V,
        "save_roadmap needs a jaxprm.Roadmap",
        lambda w: jaxprm.save_roadmap(w.dir / "r.npz", {"nodes": [0, 0]})),
    Bad("load_roadmap, save_roadmap, load_scenarios",
        "a path that is not a str or os.PathLike", V,
        "roadmap path must be a str or os.PathLike, got int",
        lambda w: jaxprm.load_roadmap(5)),
    Bad("load_roadmap", "a missing file", FNF, "no such roadmap file",
        lambda w: jaxprm.load_roadmap(w.dir / "none.npz")),
    Bad("load_roadmap", "not an .npz archive", V,
        "r.npz: not a jaxprm roadmap file: not an .npz (zip) archive",
        lambda w: jaxprm.load_roadmap(w.file("r.npz", "nodes: []\n"))),
    Bad("load_roadmap", "a truncated file", V,
        "t.npz: not a jaxprm roadmap file: unreadable",
        lambda w: jaxprm.load_roadmap(_truncated_roadmap(w))),
    # Sweeps.
    Bad("load_sweep_yaml", "unknown keys", V, "unknown key(s) ['foo', 'nodez']",
        lambda w: sweep.load_sweep_yaml(
            w.file("s.yaml", "maps: [a.yaml]\nnodez: 5\nfoo: 1\n"))),
    Bad("SweepSpec", "a seed count beyond the 32-bit seeds", V,
        "seeds=100000000000000000000 must be in [1, 2**32]",
        lambda w: sweep.SweepSpec(maps=["m.yaml"], seeds=10**20)),
    Bad("SweepSpec, load_sweep_yaml", "a value repeated in a grid", V,
        "radius=[0.25, 0.25] repeats 0.25; each value of a grid must be "
        "given once",
        lambda w: sweep.SweepSpec(maps=["m.yaml"], radius=[0.25, 0.25])),
    Bad("summary_table", "a success value not 1, 0, true or false", V,
        "rows[0]: success='yes' must be 1 or 0 (or true or false)",
        lambda w: jaxprm.summary_table([_summary_row(success="yes")])),
    Bad("summary_table", "a missing column", V,
        "rows[0] has no column(s) ['length']",
        lambda w: jaxprm.summary_table([_summary_row(length=None)])),
    Bad("trimmed_stats", "values not 1-D", V,
        "must be 1-D (a sequence of numbers), got shape (2, 2)",
        lambda w: jaxprm.trimmed_stats([[1.0, 9.0], [2.0, 3.0]])),
    Bad("run_sweep", "a results.csv field that is not a number", V,
        "line 2: length='abc' is not a number",
        lambda w: _corrupt_results(w, _with_field(w, "length", "abc"))),
    Bad("run_sweep", "a corrupted results.csv", V,
        "not a valid results file: wrong header",
        lambda w: _corrupt_results(w, "a,b,c\n1,2,3\n")),
    Bad("run_sweep", "a truncated results.csv", V,
        "not a valid results file: wrong header",
        lambda w: _corrupt_results(w, "problem,ma")),
    Bad("run_sweep", "another sweep writing the same folder", V,
        "another sweep is writing this folder", _locked_sweep),
    # The command line: one line on stderr, exit status 2.
    Bad(CLI, "any error above (here: start in an obstacle)", "exit 2",
        "jaxprm: error: start=(5.75, 6.75) is inside an obstacle",
        lambda w: w.cli_plan("--start", *IN_BLOCK, "--goal", *GOAL)),
    Bad(CLI, "a corrupted map file", "exit 2",
        "c.png: cannot open image: not an image of a known format",
        lambda w: w.cli("plan", w.file("c.png", b"\x89P"))),
    Bad(CLI, "a multi-line library message (YAML errors)", "exit 2",
        "t.yaml: malformed YAML: line 2, column 17: expected ',' or ']'",
        lambda w: w.cli("plan", w.yaml_with(
            "t.yaml", "image: room.pgm\norigin: [0.0, 0."))),
    Bad(CLI, "an --out that is a file (checked before planning)", "exit 2",
        "exists and is not a folder",
        lambda w: main(["plan", str(w.yaml), "--start", *map(str, START),
                        "--goal", *map(str, GOAL),
                        "--out", str(w.file("o", "x"))])),
    Bad("SweepSpec, CLI sweep", "an out or compile_cache folder that is a "
        "file", V, "cc exists and is not a folder", lambda w: sweep.run_sweep(
            dataclasses.replace(w.sweep_spec(w.dir / "sweep-cc"),
                                compile_cache=str(w.file("cc", "x"))),
            progress=False)),
    Bad(CLI, "an argument of the wrong type", "exit 2",
        "jaxprm: error: argument --nodes: invalid int value: 'many'",
        lambda w: w.cli_plan("--nodes", "many")),
    Bad(CLI, "an unknown command or option", "exit 2",
        "jaxprm: error: unrecognized arguments: --no-such-option",
        lambda w: w.cli_plan("--no-such-option")),
    Bad(CLI, "a required argument missing", "exit 2",
        "jaxprm: error: --goal is required",
        lambda w: w.cli_plan("--start", 2, 2)),
    Bad(CLI, "too much memory", "exit 2", "jaxprm: error: plan of 1 problem",
        lambda w: w.cli_plan("--start", *START, "--goal", *GOAL,
                             "--nodes", 10**9)),
]  # fmt: skip

ERRORS = {
    V: ValueError,
    FNF: FileNotFoundError,
    RES: jaxprm.resources.ResourceError,
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return Workspace(tmp_path_factory.mktemp("bad"))


def _id(bad: Bad) -> str:
    return f"{bad.api}: {bad.input}"


@pytest.mark.parametrize("bad", CATALOGUE, ids=_id)
def test_bad_input(bad, workspace, capsys):
    if bad.run is None:
        module, name = bad.test.split("::")
        assert callable(getattr(importlib.import_module(module), name))
        return
    if bad.error == "exit 2":
        capsys.readouterr()
        try:
            rc = bad.run(workspace)
        except SystemExit as e:  # argparse
            rc = e.code
        err = capsys.readouterr().err
        assert rc == 2
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert bad.message in err, err
        return
    with pytest.raises(ERRORS[bad.error], match=re.escape(bad.message)):
        bad.run(workspace)


def test_resource_error_is_a_memory_error(workspace):
    with pytest.raises(MemoryError):
        CATALOGUE[[b.error for b in CATALOGUE].index(RES)].run(workspace)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def catalogue_table() -> str:
    """README's table, generated from `CATALOGUE`."""
    lines = [
        "| API | invalid input | raises | message (excerpt) |",
        "|---|---|---|---|",
    ]
    for b in CATALOGUE:
        raises = b.error if b.error != "returns" else "returns (no raise)"
        lines.append(
            f"| `{b.api}` | {_cell(b.input)} | {raises} | {_cell(b.message)} |"
        )
    return "\n".join(lines) + "\n"


def test_readme_table_is_the_catalogue():
    text = README.read_text()
    assert catalogue_table() in text, (
        "README's bad-input table differs from tests/test_bad_inputs.py; "
        "paste catalogue_table() into README"
    )


def test_corrupted_files_raise_only_documented_errors(workspace):
    """Every truncation and many byte flips of every format: a map or a
    ValueError naming the file, never another exception."""
    rng = np.random.default_rng(0)
    w = workspace
    sources = {
        "yaml": w.yaml.read_bytes(),
        "pgm": _pgm_bytes(w),
        "png": _png_bytes(w),
        "map": w.movingai.read_bytes(),
        "scen": f"version 1\n{SCEN_LINE}{SCEN_LINE}".encode(),
    }
    for ext, data in sources.items():
        cuts = sorted(set(np.linspace(0, len(data) - 1, 40).astype(int)))
        variants = [data[:c] for c in cuts]
        for _ in range(40):
            b = bytearray(data)
            for i in rng.integers(0, len(b), rng.integers(1, 4)):
                b[i] = rng.integers(256)
            variants.append(bytes(b))
        for i, v in enumerate(variants):
            name = f"fuzz/{ext}{i}.{ext}"
            if ext == "yaml":  # its image stays the good one
                name = f"{ext}{i}.yaml"
            path = w.file(name, v)
            try:
                if ext == "scen":
                    load_scenarios(path)
                else:
                    jaxprm.load_map(path)
            except (ValueError, FileNotFoundError) as e:
                assert str(path.name) in str(e) or "room.pgm" in str(e), e
