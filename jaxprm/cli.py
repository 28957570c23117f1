"""The `jaxprm` command line.

    jaxprm plan [MAP] [--start X Y] [--goal X Y] [--pixels] [--nodes N]
                [--k K] [--method astar-prm|prm]
                [--heuristic euclidean|manhattan] [--seed S] [--radius R]
                [--smoothing gradient|bspline|none] [--smoothing-steps S]
                [--smoothing-rate M] [--option NAME=VALUE ...]
                [--fast-compile] [--out DIR]
    jaxprm render [MAP] [--out DIR]
    jaxprm sweep ... and jaxprm report ... (see `jaxprm sweep --help`)

With no map, `plan` solves the paper's reference problem on the shipped
warehouse map and writes DIR/plan.json (inputs, metrics, waypoints) and
DIR/plan.png (map, roadmap edges, raw and final path). Errors print one
line naming the problem and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_MAP = Path(__file__).resolve().parent.parent / "maps" / "warehouse.yaml"


class CliError(ValueError):
    """A problem with the command line, reported in one line."""


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line (no usage block), status 2."""

    def error(self, message):
        self.exit(2, f"jaxprm: error: {message} (see: {self.prog} --help)\n")


def _default_map() -> Path:
    if DEFAULT_MAP.exists():
        return DEFAULT_MAP
    raise CliError(f"no map given and the shipped map {DEFAULT_MAP} is missing")


def _endpoints(args, grid_map, map_path):
    from . import map_files
    from .maps import pixel_to_world

    ref = map_files.reference_problem(map_path)
    points = []
    for name, given in (("start", args.start), ("goal", args.goal)):
        if given is None:
            if ref is None:
                raise CliError(
                    f"--{name} is required: {map_path} has no reference problem"
                )
            points.append(np.asarray(ref[0 if name == "start" else 1]))
        elif args.pixels:
            points.append(np.asarray(pixel_to_world(grid_map, given)))
        else:
            points.append(np.asarray(given, np.float64))
    return points


def _output_folder(path) -> Path:
    """`path` as a Path, raising at once (before any planning) where it
    cannot become a folder: it, or its nearest existing parent, is a file."""
    from .sweep import folder_problem

    out = Path(path)
    problem = folder_problem(out)
    if problem:
        raise CliError(f"--out {out}: {problem}")
    return out


def _to_jsonable(x):
    arr = np.asarray(x)
    if arr.dtype == bool:
        return arr.tolist()
    if np.issubdtype(arr.dtype, np.integer):
        return arr.tolist()
    out = arr.astype(float)
    if out.ndim == 0:
        v = float(out)
        return v if np.isfinite(v) else None
    return [v if np.isfinite(v) else None for v in out.reshape(-1).tolist()]


# PlannerConfig fields that `plan` sets from its own flags.
_PLAN_FLAG_FIELDS = {
    "n_nodes": "--nodes",
    "k_max": "--k",
    "method": "--method",
    "heuristic": "--heuristic",
    "smoothing": "--smoothing",
    "smoothing_steps": "--smoothing-steps",
    "optimizer": "--smoothing-rate",
    "compiler_options": "--fast-compile",
    "keep_roadmap": None,
}


def _smoothing_settings(config, rate) -> dict:
    """The smoother's settings for `jaxprm plan`'s JSON: the gradient
    smoother's steps and Adam step (metres; `rate`, the --smoothing-rate
    flag, or the default optimizer's rule, which scales the step with the
    path), the B-spline's rounds; None where the chosen smoother does not
    use the setting."""
    from .smoothing import DEFAULT_LEARNING_RATE, DEFAULT_STEP_PER_SPACING

    gradient = config.smoothing == "gradient"
    rule = (
        f"min({DEFAULT_LEARNING_RATE:g}, waypoint spacing / "
        f"{1 / DEFAULT_STEP_PER_SPACING:g})"
    )
    return {
        "smoothing_steps": config.smoothing_steps if gradient else None,
        "smoothing_rate": rate if gradient else None,
        "smoothing_rate_default": rule if gradient and rate is None else None,
        "bspline_rounds": (
            config.bspline_rounds if config.smoothing == "bspline" else None
        ),
    }


def _plan_config(args):
    """(`PlannerConfig` of `plan`'s flags and `--option` items, the
    items as {name: value})."""
    import dataclasses

    from .planner import PlannerConfig
    from .sweep import parse_options
    from .xla_options import FAST_COMPILE

    options = parse_options(args.option_list or [])
    fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    for name in options:
        if name not in fields:
            raise CliError(
                f"--option {name}: PlannerConfig has no field {name!r}"
            )
        if name in _PLAN_FLAG_FIELDS:
            flag = _PLAN_FLAG_FIELDS[name]
            raise CliError(
                f"--option {name}: "
                + (f"use {flag}" if flag else "set by `jaxprm plan` itself")
            )
    extra = {}
    if args.smoothing is not None:
        extra["smoothing"] = args.smoothing
    if args.smoothing_steps is not None:
        extra["smoothing_steps"] = args.smoothing_steps
    if args.smoothing_rate is not None:
        rate = args.smoothing_rate
        if not (np.isfinite(rate) and rate > 0):
            raise CliError(f"--smoothing-rate={rate:g} must be > 0 (metres)")
        import optax

        extra["optimizer"] = optax.adam(rate)
    config = PlannerConfig(
        n_nodes=args.nodes,
        k_max=args.k,
        method=args.method,
        heuristic=args.heuristic,
        keep_roadmap=True,
        compiler_options=FAST_COMPILE if args.fast_compile else (),
        **extra,
        **options,
    )
    return config, options


def cmd_plan(args) -> int:
    import jax

    from . import map_files, plot
    from .planner import describe, plan

    if not 0 <= args.seed < 2**32:
        raise ValueError(f"--seed {args.seed} must be in [0, 2**32)")
    map_path = Path(args.map) if args.map else _default_map()
    config, options = _plan_config(args)
    grid_map = map_files.load_map(map_path)
    start, goal = _endpoints(args, grid_map, map_path)
    out = _output_folder(args.out)
    key = jax.random.key(args.seed)
    t0 = time.perf_counter()
    result = plan(grid_map, start, goal, key, config, radius=args.radius)
    jax.block_until_ready(result)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = plan(grid_map, start, goal, key, config, radius=args.radius)
    jax.block_until_ready(result)
    run_s = time.perf_counter() - t0

    out.mkdir(parents=True, exist_ok=True)
    waypoints = result.waypoints()
    metrics = {
        name: _to_jsonable(getattr(result, name))
        for name in result._fields
        if name not in ("roadmap", "raw_path", "path", "raw_count")
        and np.ndim(getattr(result, name)) == 0
    }
    record = {
        "inputs": {
            "map": str(map_path),
            "start": [float(v) for v in start],
            "goal": [float(v) for v in goal],
            "nodes": args.nodes,
            "k": args.k,
            "method": args.method,
            "heuristic": args.heuristic,
            "seed": args.seed,
            "radius": args.radius,
            "smoothing": config.smoothing,
            **_smoothing_settings(config, args.smoothing_rate),
            "options": options,
            "fast_compile": args.fast_compile,
        },
        "metrics": metrics,
        "status": describe(result.status),
        "time_s": {"first_call_with_compile": first_s, "run": run_s},
        "waypoints": np.asarray(waypoints, float).tolist(),
        "raw_waypoints": np.asarray(result.raw_waypoints(), float).tolist(),
    }
    tmp = out / "plan.json.tmp"
    tmp.write_text(json.dumps(record, indent=2, default=str))
    os.replace(tmp, out / "plan.json")
    plot.render_plan_png(
        grid_map,
        result,
        start,
        goal,
        out / "plan.png",
        title=f"{args.method}, N={args.nodes}, k={args.k}, seed {args.seed}",
    )
    ok = bool(result.success)
    summary = (
        f"success={ok} length={float(result.length):.2f} m "
        f"raw_length={float(result.raw_length):.2f} m "
        f"time={run_s * 1e3:.1f} ms (first call {first_s:.1f} s) "
        f"-> {out / 'plan.json'}, {out / 'plan.png'}"
    )
    print(summary)
    for line in describe(result.status):
        print(f"  status: {line}")
    return 0


def cmd_render(args) -> int:
    from . import map_files, plot

    map_path = Path(args.map) if args.map else _default_map()
    grid_map = map_files.load_map(map_path)
    out = _output_folder(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot.render_map_png(grid_map, out / "map.png", title=map_path.name)
    print(f"wrote {out / 'map.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="jaxprm",
        description="JAX-vectorised batch A*-PRM path planner",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan one problem, write JSON and PNG")
    p.add_argument("map", nargs="?", help="map file (default: warehouse)")
    p.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"))
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"))
    p.add_argument(
        "--pixels",
        action="store_true",
        help="--start/--goal are (column, row) pixels from the top-left",
    )
    p.add_argument("--nodes", type=int, default=1000)
    p.add_argument("--k", type=int, default=10)
    p.add_argument("--method", default="astar-prm")
    p.add_argument("--heuristic", default="euclidean")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--radius", type=float, default=0.5, help="metres")
    p.add_argument(
        "--smoothing",
        choices=("gradient", "bspline", "none"),
        help="path smoother (default gradient: Eq. 2 by Adam; bspline: "
        "certified corner cutting, --option bspline_rounds=N)",
    )
    p.add_argument(
        "--smoothing-steps",
        type=int,
        metavar="S",
        help="Adam steps of the gradient smoother (default 200)",
    )
    p.add_argument(
        "--smoothing-rate",
        type=float,
        metavar="M",
        help="Adam step size of the gradient smoother, metres (default: "
        "0.1, or a thirtieth of the waypoint spacing where that is smaller)",
    )
    p.add_argument(
        "--option",
        dest="option_list",
        action="append",
        metavar="NAME=VALUE",
        help="another PlannerConfig field (repeatable), e.g. k_rule=paper",
    )
    p.add_argument(
        "--fast-compile",
        action="store_true",
        help="compile with jaxprm.FAST_COMPILE: shorter compile, slower plan",
    )
    p.add_argument("--out", default="out")
    p.set_defaults(handler=cmd_plan)

    r = sub.add_parser("render", help="draw a map and its distance field")
    r.add_argument("map", nargs="?", help="map file (default: warehouse)")
    r.add_argument("--out", default="out")
    r.set_defaults(handler=cmd_render)

    try:
        from .sweep import add_cli
    except ImportError:
        add_cli = None
    if add_cli is not None:
        add_cli(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the `jaxprm` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except (ValueError, FileNotFoundError, OSError, MemoryError) as err:
        text = " ".join(str(err).split()) or type(err).__name__
        print(f"jaxprm: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jaxprm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
