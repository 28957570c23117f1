"""Resource guards: refuse a plan up front when it cannot fit in memory.

Under `jax.vmap` every array of one plan gains the batch axis, and all of
them are live at once, so the peak memory of `plan_batch` grows with
the problems vmapped together (at most `PlannerConfig.batch_chunk`; a
larger batch runs chunk after chunk) x (the largest per-problem arrays),
plus the returned arrays of the whole batch. `estimate_plan_bytes` adds up
those arrays from the static sizes alone (nothing is traced or allocated):

* neighbour search: the N x N distance matrix (small N), the blocked
  search's N x M slots, or the grid hash's 9 * cell_capacity reads per node
  and level;
* the candidate tables, N x C, and the edge certificate over them
  (per-segment temporaries plus the exact-stage buffer x dense samples);
* the N x K edge tables of the roadmap and the relaxation;
* map-sized fields (occupancy, distance field, collision field), once per
  distinct map;
* smoothing, M x steps per problem;
* the results (paths, metrics, the roadmap if kept) of all B problems.

The sum is doubled for XLA's temporaries and copies, so it errs high: it
is a guard against configurations that cannot run (N = 10^7 nodes in a
batch of 1024 asks for 250,000 GiB), not a precise prediction. On the
reference problem (N = 1000, k = 10, warehouse map) it estimates about
0.56 GiB for any batch from 32 to a few thousand problems (3.9 GiB for a
batch of 256 vmapped at once, `batch_chunk=None`). `check_plan_memory`
compares the estimate with the available memory (the accelerator's free
memory from `Device.memory_stats()`, else the host's MemAvailable from
/proc/meminfo and the cgroup limit) and raises `ResourceError` when it
does not fit; where nothing can be measured it does not check.
`plan_batch` and `plan` call `check_batch_memory` at the end of their
host-side validation, before tracing.

    estimate = estimate_plan_bytes(config, batch=256, map_shape=(550, 897))
    check_plan_memory(config, 256, (550, 897))  # may raise ResourceError
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import numpy as np

from . import sharding

# Safety factor for XLA temporaries, copies and fragmentation.
SAFETY_FACTOR = 2.0
# Fixed cost of a call beyond its arrays (runtime, executable, inputs).
FIXED_BYTES = 64 << 20
# Float32 temporaries per certified segment (ends, direction, tracing,
# probes, flags), a generous count.
_SEGMENT_WORDS = 40
# Bytes per map cell: occupancy, distance field, collision field and one
# temporary of the same size.
_MAP_CELL_BYTES = 17


class ResourceError(ValueError, MemoryError):
    """A configuration whose estimated memory exceeds what is available.

    A `MemoryError` (what it is) and a `ValueError` (so callers and the CLI
    that report bad input also report this one, in one line).
    """


def _count(name: str, value) -> int:
    """`value` as an int >= 1, else ValueError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    if value < 1:
        raise ValueError(f"{name}={value} must be >= 1")
    return int(value)


def _check_sizes(config, batch, map_shape, n_maps, devices):
    """The sizes of `estimate_plan_bytes`, checked: (batch, (h, w), ...)."""
    from .planner import PlannerConfig  # planner imports this module

    if not isinstance(config, PlannerConfig):
        raise ValueError(f"config={config!r:.60} must be a PlannerConfig")
    if not isinstance(map_shape, tuple | list) or len(map_shape) != 2:
        raise ValueError(
            f"map_shape={map_shape!r} must be a pair (H, W) of integers >= 1"
        )
    h, w = (_count(f"map_shape[{i}]", v) for i, v in enumerate(map_shape))
    return (
        _count("batch", batch),
        (h, w),
        _count("n_maps", n_maps),
        _count("devices", devices),
    )


def _gib(n: float) -> str:
    return f"{n / (1 << 30):.3g} GiB"


def estimate_plan_bytes(
    config,
    batch: int,
    map_shape: tuple[int, int],
    n_maps: int = 1,
    devices: int = 1,
) -> int:
    """Estimated peak bytes of one `plan_batch` call (host side, static).

    Args:
      config: a `PlannerConfig`.
      batch: B, the number of problems.
      map_shape: (H, W) of the (padded) maps.
      n_maps: distinct maps held on the device (1 for a shared map, B for
        a stacked batch).
      devices: devices sharing this memory, each running its share of the
        batch at the same time (host CPU devices share the host's).

    Returns:
      A conservative estimate in bytes.

    Raises:
      ValueError: naming the argument for a config that is not a
        `PlannerConfig`, a map_shape that is not (H, W), or a batch,
        n_maps, devices, H or W that is not an integer >= 1.
    """
    batch, map_shape, n_maps, devices = _check_sizes(
        config, batch, map_shape, n_maps, devices
    )
    n, k, c = config.n_nodes, config.k_max, config.candidates
    word = 4
    if config.uses_grid:
        slots = 9 * config.cell_capacity
        search = config.grid_levels * (n * slots * 2 * word)
        search += config.grid_levels * config.table**2 * word
    else:
        block = 8 * math.ceil(3.2 * (c + 1) / 8)
        if n <= 2 * block:
            search = 2 * n * n * (word + 1)  # distances, mask, top_k copy
        else:
            search = 2 * n * block * 2 * word
    candidates = 6 * n * c * word
    if config.method == "lazy-prm":
        segments = config.path_capacity
    elif config.select == "free":
        segments = min(n * c, math.ceil(config.pair_buffer * n * c))
        candidates += n * c * c * (word + 1)  # the pairs' mirror test
    else:
        segments = n * k
    buffer = max(1, math.ceil(config.edge_buffer * segments))
    certify = segments * _SEGMENT_WORDS * word
    certify += buffer * config.dense_samples * 2 * word
    edges = 16 * n * k * word + n * k * k * (word + 1)
    nodes = 16 * n * 2 * word
    p = config.path_capacity
    paths = p * (_SEGMENT_WORDS + 16) * word
    smooth = 0
    if config.smoothing != "none":
        m = config.num_waypoints
        smooth = m * config.smoothing_steps * 2 * word + 64 * m * 2 * word
    per_problem = search + candidates + certify + edges + nodes + paths + smooth
    # The returned arrays of every problem of the batch.
    outputs = (2 * p + 2 * max(p, config.num_waypoints) + 32) * word
    if config.keep_roadmap:
        outputs += (6 * n + 2 * n * k) * word
    share = -(-batch // devices)
    live = devices * sharding.chunk_layout(share, config.batch_chunk)[1]
    h, w = map_shape
    maps = n_maps * h * w * _MAP_CELL_BYTES
    total = (
        SAFETY_FACTOR * (live * per_problem + batch * outputs + maps)
        + FIXED_BYTES
    )
    return int(total)


def _meminfo_available(path: str = "/proc/meminfo") -> int | None:
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_available() -> int | None:
    """Bytes left under a cgroup v2 memory limit, if there is one."""
    root = Path("/sys/fs/cgroup")
    try:
        limit = (root / "memory.max").read_text().strip()
        if limit == "max":
            return None
        used = int((root / "memory.current").read_text().strip())
        return max(int(limit) - used, 0)
    except (OSError, ValueError):
        return None


def available_bytes(device=None) -> int | None:
    """Memory available to a plan, in bytes, or None if unknown.

    Args:
      device: a `jax.Device` (default: the first device). Accelerators
        report their free memory; on CPU the host's MemAvailable (and a
        cgroup v2 limit, if lower) is used.

    Returns:
      Bytes, or None where nothing can be measured.
    """
    if device is None:
        device = jax.devices()[0]
    if device.platform != "cpu":
        try:
            stats = device.memory_stats()
        except Exception:  # backends differ in what they raise
            stats = None
        if stats and "bytes_limit" in stats:
            return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    values = [
        v for v in (_meminfo_available(), _cgroup_available()) if v is not None
    ]
    return min(values) if values else None


def check_plan_memory(
    config,
    batch: int,
    map_shape: tuple[int, int],
    n_maps: int = 1,
    *,
    devices: int = 1,
    available: int | None = None,
) -> int:
    """Raises `ResourceError` if a plan's estimated memory does not fit.

    Args:
      config: a `PlannerConfig`.
      batch: B, the number of problems.
      map_shape: (H, W) of the maps.
      n_maps: distinct maps on the device (1 shared, or B stacked).
      devices: devices sharing the memory (see `estimate_plan_bytes`).
      available: bytes available (default: `available_bytes()`); no check
        when unknown.

    Returns:
      The estimate in bytes.

    Raises:
      ResourceError: with the estimate and the available memory.
      ValueError: for bad sizes, as `estimate_plan_bytes`.
    """
    estimate = estimate_plan_bytes(config, batch, map_shape, n_maps, devices)
    if available is None:
        available = available_bytes()
    if available is not None and estimate > available:
        h, w = map_shape
        raise ResourceError(
            f"plan of {batch} problem(s) with n_nodes={config.n_nodes}, "
            f"k_max={config.k_max} on {n_maps} map(s) of {h} x {w} cells "
            f"needs an estimated {_gib(estimate)}, more than the "
            f"{_gib(available)} available; use fewer nodes or plan in "
            "smaller batches"
        )
    return estimate


def check_batch_memory(config, batch: int, grid_map, mesh=None) -> int:
    """`check_plan_memory` for a batch on a shared or stacked `GridMap`.

    Args:
      config: a `PlannerConfig`.
      batch: B, the number of problems.
      grid_map: one map (shared) or a stacked batch of B maps.
      mesh: where the batch runs, as `plan_batch` takes it (None: every
        device of this process). Host CPU devices share the host's memory,
        so this process's devices of the mesh count together, each with
        its share of the batch; an accelerator holds its own share alone.

    Raises:
      ResourceError: with the estimate and the available memory.
    """
    mesh = sharding.as_mesh(mesh)
    share = -(-batch // mesh.size)
    local = sum(
        d.process_index == jax.process_index() for d in mesh.devices.flat
    )
    devices = local if jax.default_backend() == "cpu" else 1
    held = min(batch, share * devices)
    n_maps = math.prod(grid_map.batch_shape)  # 1 for a shared map
    if n_maps > 1:
        n_maps = min(n_maps, held)  # stacked maps are split with the batch
    return check_plan_memory(
        config, held, grid_map.shape, n_maps, devices=min(devices, held)
    )
