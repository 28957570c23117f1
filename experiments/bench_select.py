"""XLA's TopK against `roadmap.smallest_k` at the planner's row widths.

Times `jax.lax.top_k(-x, k)`, `roadmap.smallest_k(x, k)` (rounds of a
row minimum up to 256 entries, TopK above) and `roadmap.smallest_k_packed`
(one minimum per round over keys that carry the index, called with k - 1:
the same k rounds, as the blocked k-NN calls it; exact where `distinct`)
on [rows, width] float32 arrays, jitted, minimum of 10 calls after
compilation, and checks that all give the same indices (the packed
selection on its distinct rows, whose share is printed). The planner's
cases: the blocked k-NN (72 candidates, k = 21), the Eq. 1 selection (20
candidates, k = 10), the grid hash (288 candidates, k = 20) and a dense
fallback chunk (1000 candidates, k = 20).

    python experiments/bench_select.py [--rows 64000]
"""

from __future__ import annotations

import argparse
import platform

import jax
import jax.numpy as jnp
import numpy as np
from bench_smoothing import timed_calls  # experiments/ is on the path
from script_support import positive_int  # experiments/ is on the path

from jaxprm import roadmap

CALLS = 10
CASES = [(72, 21), (20, 10), (128, 21), (256, 21), (288, 20), (1000, 20)]


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rows", type=positive_int, default=64000)
    args = parser.parse_args()
    print(
        f"{platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].platform}, jax {jax.__version__}, "
        f"{args.rows} rows"
    )
    print(
        "| width | k | TopK (ms) | smallest_k (ms) | TopK / smallest_k "
        "| packed (ms) | packed distinct |"
    )
    print("|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for width, k in CASES:
        x = jnp.asarray(rng.uniform(0, 100, (args.rows, width)), jnp.float32)
        _, top_s, (_, top_idx) = timed_calls(
            lambda x, k=k: jax.lax.top_k(-x, k), (x,), CALLS
        )
        _, ours_s, (_, idx) = timed_calls(
            lambda x, k=k: roadmap.smallest_k(x, k), (x,), CALLS
        )
        _, packed_s, (_, packed_idx, distinct) = timed_calls(
            lambda x, k=k: roadmap.smallest_k_packed(x, k - 1), (x,), CALLS
        )
        top_ms, ours_ms = min(top_s) * 1e3, min(ours_s) * 1e3
        packed_ms = min(packed_s) * 1e3
        assert np.array_equal(np.asarray(top_idx), np.asarray(idx))
        distinct = np.asarray(distinct)
        assert np.array_equal(
            np.asarray(packed_idx)[distinct],
            np.asarray(idx)[distinct][:, : k - 1],
        )
        print(
            f"| {width} | {k} | {top_ms:.1f} | {ours_ms:.1f} | "
            f"{top_ms / ours_ms:.2f} | {packed_ms:.1f} | "
            f"{distinct.mean():.4f} |"
        )


if __name__ == "__main__":
    main()
