"""How much smoothing a path needs: gradient steps, B-spline rounds.

Plans the reference problem (warehouse, N = 1000, k = 10, r = 0.5 m) for
64 seeds at batch 64 with `smoothing="none"`, with the certified B-spline
smoother at several numbers of rounds, and with gradient smoothing of
every (steps, step size) of a grid, and writes
experiments/results/smoothing_steps.md: the final length over the
optimum (954.24 m, experiments/geodesic.py; trimmed mean of the first 12
seeds as the paper's protocol, and the mean of all 64), how many paths
were smoothed (not fallen back to the shortcut path) and meet both paper
constraints, the smallest clearance, and the time per plan (median of
the calls, the configurations' calls interleaved so that all see the
same load; compile apart).

    python experiments/smoothing_steps.py [--rounds 4 8 16 32 64]
        [--steps 25 50 100 200] [--rates 0.1 0.2 0.3] [--calls 5]
        [--out experiments/results]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import jax
import numpy as np
import optax
from bench import cpu_model
from reference import GEODESIC, load_reference
from script_support import positive_int  # experiments/ is on the path

from jaxprm import PlannerConfig, plan_batch
from jaxprm.report import trimmed_stats

ROOT = Path(__file__).resolve().parent.parent
BATCH = 64


def configs(steps, rates, rounds) -> dict:
    """{label: PlannerConfig}: the shortcut paths, the certified B-spline
    at each number of rounds, then the gradient smoother's grid."""
    out = {"none (shortcut path)": PlannerConfig(smoothing="none")}
    for n in rounds:
        label = f"bspline, {n} rounds"
        if n == PlannerConfig().bspline_rounds:
            label += " (default)"
        out[label] = PlannerConfig(smoothing="bspline", bspline_rounds=n)
    for n in steps:
        for rate in rates:
            label = f"{n} steps of {rate:g} m"
            if (n, rate) == (200, 0.1):
                label += " (default)"
            out[label] = PlannerConfig(
                smoothing="gradient",
                smoothing_steps=n,
                optimizer=optax.adam(rate),
            )
    return out


def quality(result) -> dict:
    """Length over the optimum and the smoothing figures of one batch."""
    ok = np.asarray(result.success)
    ratio = np.where(ok, np.asarray(result.length) / GEODESIC, np.nan)
    mean12, std12 = trimmed_stats(ratio[:12])
    both = np.asarray(result.clearance_ok) & np.asarray(result.curvature_ok)
    return dict(
        success=f"{int(ok.sum())}/{ok.size}",
        ratio12=f"{mean12:.4f} ± {std12:.4f}",
        ratio64=f"{np.nanmean(ratio):.4f}",
        smoothed=f"{int(np.asarray(result.smoothed).sum())}/{ok.size}",
        constraints=f"{int((both & ok).sum())}/{ok.size}",
        clearance=f"{np.min(np.asarray(result.min_clearance)[ok]):.2f}",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps", type=positive_int, nargs="+", default=[25, 50, 100, 200]
    )
    parser.add_argument(
        "--rates", type=float, nargs="+", default=[0.1, 0.2, 0.3]
    )
    parser.add_argument(
        "--rounds", type=positive_int, nargs="+", default=[4, 8, 16, 32, 64]
    )
    parser.add_argument("--calls", type=positive_int, default=5)
    parser.add_argument(
        "--out", type=Path, default=ROOT / "experiments/results"
    )
    args = parser.parse_args()
    grid_map, start, goal = load_reference()
    starts = np.tile(start, (BATCH, 1))
    goals = np.tile(goal, (BATCH, 1))
    keys = jax.random.split(jax.random.key(0), BATCH)

    def run(config):
        out = plan_batch(grid_map, starts, goals, keys, config, radius=0.5)
        return jax.block_until_ready(out)

    # One dict: a fresh optax.adam is a new static configuration.
    grid = configs(args.steps, args.rates, args.rounds)
    results = {}
    times = {label: [] for label in grid}
    began = time.strftime("%Y-%m-%d %H:%M")
    for label, config in grid.items():
        t0 = time.perf_counter()
        results[label] = run(config)
        print(
            f"{label}: first call {time.perf_counter() - t0:.1f} s", flush=True
        )
    for _ in range(args.calls):
        for label, config in grid.items():
            t0 = time.perf_counter()
            run(config)
            times[label].append((time.perf_counter() - t0) / BATCH * 1e3)
    ended = time.strftime("%H:%M")
    lines = [
        "# Smoothing: B-spline rounds, gradient steps and step size",
        "",
        f"`python experiments/smoothing_steps.py` ({cpu_model()}, "
        f"{os.cpu_count()} cores shared with other jobs, {began}-{ended}, "
        f"load {os.getloadavg()[0]:.1f} at the end; jax {jax.__version__}). "
        f"Reference problem, {BATCH} seeds at batch {BATCH} (keys "
        "`split(key(0), 64)`), default planner otherwise. Final length over "
        f"the {GEODESIC} m optimum: trimmed mean ± std of the first 12 "
        "seeds, mean of all 64. Smoothed: paths that passed the certificate "
        "(the others are the shortcut path). Both constraints: clearance "
        ">= 0.5 m and curvature < 0.3 1/m. Least clearance: the smallest "
        "certified clearance bound over the paths, metres. ms per plan: "
        "median of "
        f"{args.calls} calls, all configurations' calls interleaved.",
        "",
        "| smoothing | success | final / optimum (12) | final / optimum (64) "
        "| smoothed | both constraints | least clearance (m) | ms per plan |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label in grid:
        q = quality(results[label])
        ms = statistics.median(times[label])
        lines.append(
            f"| {label} | {q['success']} | {q['ratio12']} | {q['ratio64']} "
            f"| {q['smoothed']} | {q['constraints']} | {q['clearance']} "
            f"| {ms:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "smoothing_steps.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
