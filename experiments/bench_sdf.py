"""Times the signed distance field of the warehouse map after compilation.

Usage::

    python experiments/bench_sdf.py [--map maps/warehouse.yaml] [--runs 5]

Prints the median wall time of `runs` calls of the jitted
`signed_distance_field` (compile excluded, results blocked on), with the
machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
from script_support import existing_file  # experiments/ is on the path

from jaxprm.map_files import read_map_data
from jaxprm.maps import signed_distance_field

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--map",
        type=existing_file,
        default=str(ROOT / "maps" / "warehouse.yaml"),
    )
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()

    occ = jnp.asarray(read_map_data(args.map).occupancy)
    t0 = time.perf_counter()
    signed_distance_field(occ).block_until_ready()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        signed_distance_field(occ).block_until_ready()
        times.append(time.perf_counter() - t0)
    h, w = occ.shape
    print(f"map: {args.map} ({w} x {h} cells)")
    print(
        f"machine: {platform.machine()}, processor "
        f"{platform.processor() or 'unknown'!r}, os.cpu_count()="
        f"{os.cpu_count()}, jax {jax.__version__}, devices {jax.devices()}"
    )
    print(f"first call (compile + run): {compile_s * 1e3:.1f} ms")
    print(
        f"signed_distance_field median of {args.runs}: "
        f"{statistics.median(times) * 1e3:.2f} ms "
        f"(min {min(times) * 1e3:.2f} ms, max {max(times) * 1e3:.2f} ms)"
    )


if __name__ == "__main__":
    main()
