"""Does a denser corridor bring the reference problem's path within 1%?

A*-PRM places `corridor_fraction` of its nodes in a corridor around the
start-goal segment (default 0.7 of them, 0.25 times the straight distance
wide). On the warehouse the optimal path runs diagonally, near that
segment, so a narrower or fuller corridor puts more nodes near it. Both
are traced parameters of `plan_batch`: one compile serves the whole grid.
For each setting, the 12 seeds of `experiments/reference.py` are planned
with the default planner (gradient smoothing) and the final lengths are
reported over the optimum of `experiments/geodesic.py` (mean without the
largest and smallest, the best seed, success).
Writes experiments/results/corridor.md (under a minute on a 2-core CPU,
compile included).

    python experiments/corridor.py [--seeds 12]
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
from reference import (
    load_reference,
    plan_seeds,
    reference_keys,
    reference_optimum,
    seeds_parser,
)

from jaxprm import PlannerConfig
from jaxprm.report import trimmed_stats

RADIUS = 0.5
FRACTIONS = (0.7, 0.9)
# Corridor widths as shares of the straight start-goal distance.
WIDTHS = (0.25, 0.15, 0.10, 0.06, 0.04)


def main():
    args = seeds_parser(__doc__).parse_args()
    grid_map, start, goal = load_reference()
    optimum = reference_optimum(grid_map, start, goal, RADIUS)
    straight = float(np.linalg.norm(np.subtract(goal, start)))
    config = PlannerConfig(n_nodes=1000, k_max=10)
    b = args.seeds
    keys = reference_keys(b)  # the roadmaps of experiments/reference.py
    lines = [
        "# Corridor sampling and the reference problem's final length",
        "",
        f"Warehouse, N = 1000, k = 10, radius {RADIUS} m, default planner "
        f"(gradient smoothing), {b} seeds (the keys of "
        "experiments/reference.py); final lengths over the "
        f"{optimum:.2f} m optimum of experiments/geodesic.py, mean without "
        "the largest and smallest of the successful plans. Command: "
        f"`python experiments/corridor.py --seeds {b}`; "
        f"{platform.machine()}.",
        "",
        "| corridor fraction | corridor width (x straight distance, m) "
        "| success | final / optimum | best | raw / optimum |",
        "|---|---|---|---|---|---|",
    ]
    for fraction in FRACTIONS:
        for width in WIDTHS:
            plans = plan_seeds(
                grid_map, start, goal, keys, config, radius=RADIUS,
                corridor_fraction=fraction, corridor_width=width * straight,
            )  # fmt: skip
            ok = np.asarray(plans.success)
            final = np.asarray(plans.length)[ok] / optimum
            raw = np.asarray(plans.raw_length)[ok] / optimum
            mean, std = trimmed_stats(final) if ok.any() else (np.nan,) * 2
            best = final.min() if ok.any() else np.nan
            lines.append(
                f"| {fraction} | {width} ({width * straight:.0f}) "
                f"| {ok.sum()}/{b} | {mean:.3f} ± {std:.3f} | {best:.3f} "
                f"| {trimmed_stats(raw)[0]:.3f} |"
            )
            print(lines[-1], flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "corridor.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'corridor.md'}")


if __name__ == "__main__":
    main()
