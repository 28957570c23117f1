"""The memory guard: estimates, the refusal and where it is wired in."""

import re

import jax
import numpy as np
import pytest

import jaxprm
from jaxprm import PlannerConfig, resources
from jaxprm.cli import main
from jaxprm.planner import _plan_jit

GIB = 1 << 30
WAREHOUSE = (550, 897)


def test_reference_problem_fits_a_24_gib_machine():
    config = PlannerConfig(n_nodes=1000, k_max=10, batch_chunk=None)
    estimate = resources.estimate_plan_bytes(config, 256, WAREHOUSE)
    # Measured peak RSS, batch 128 vmapped at once, this configuration:
    # 1.2 GB; estimate 1.9 GiB. Conservative, but well inside 24 GiB.
    assert 1 * GIB < estimate < 8 * GIB
    assert (
        resources.check_plan_memory(config, 256, WAREHOUSE, available=24 * GIB)
        == estimate
    )


def test_ten_million_nodes_in_a_batch_of_1024_is_refused():
    config = PlannerConfig(n_nodes=10**7, k_max=10)
    with pytest.raises(resources.ResourceError) as info:
        resources.check_plan_memory(config, 1024, WAREHOUSE, available=24 * GIB)
    message = str(info.value)
    assert "needs an estimated" in message and "more than the 24 GiB" in message
    assert "n_nodes=10000000" in message
    # Both a MemoryError and a ValueError (so the CLI reports it in a line).
    assert isinstance(info.value, MemoryError)
    assert isinstance(info.value, ValueError)


def test_estimate_grows_with_every_size():
    base = dict(n_nodes=1000, k_max=10)
    est = resources.estimate_plan_bytes
    ref = est(PlannerConfig(**base), 16, (100, 100))
    assert est(PlannerConfig(**base), 32, (100, 100)) > ref
    assert est(PlannerConfig(**base), 16, (100, 100), n_maps=16) > ref
    assert est(PlannerConfig(**base), 16, (1000, 1000)) > ref
    for change in (
        dict(n_nodes=4000),
        dict(k_max=20),
        dict(dense_samples=64),
        dict(edge_buffer=1.0),
        dict(smoothing_steps=2000),
        dict(n_nodes=20_000, neighbor_search="grid"),
    ):
        assert est(PlannerConfig(**{**base, **change}), 16, (100, 100)) > ref


def test_a_chunked_batch_holds_one_chunk():
    est = resources.estimate_plan_bytes
    whole = PlannerConfig(n_nodes=1000, k_max=10, batch_chunk=None)
    chunked = PlannerConfig(n_nodes=1000, k_max=10, batch_chunk=32)
    # Up to one chunk nothing changes; beyond it only the results grow.
    assert est(chunked, 32, WAREHOUSE) == est(whole, 32, WAREHOUSE)
    assert est(whole, 33, WAREHOUSE) > est(chunked, 33, WAREHOUSE)
    # 64 and 96 problems both run in chunks of 32.
    grown = est(chunked, 96, WAREHOUSE) - est(chunked, 64, WAREHOUSE)
    per_result = grown / 32
    assert 0 < per_result < 64 << 10
    assert est(whole, 100_000, WAREHOUSE) > 1000 * GIB
    assert est(chunked, 100_000, WAREHOUSE) < 2 * GIB
    kept = PlannerConfig(n_nodes=1000, k_max=10, keep_roadmap=True)
    assert est(kept, 100_000, WAREHOUSE) > est(chunked, 100_000, WAREHOUSE)
    # Four devices sharing the memory each hold a chunk at once.
    four = est(chunked, 256, WAREHOUSE, devices=4)
    assert four == est(whole, 128, WAREHOUSE) + (
        est(chunked, 256, WAREHOUSE) - est(chunked, 128, WAREHOUSE)
    )
    assert est(chunked, 8, WAREHOUSE, devices=4) == est(whole, 8, WAREHOUSE)


@pytest.mark.parametrize(
    ("args", "kwargs", "message"),
    [
        ((4, (-100000, 100000)), {}, "map_shape[0]=-100000 must be >= 1"),
        ((4, (32, 0)), {}, "map_shape[1]=0 must be >= 1"),
        ((4, (32.0, 32)), {}, "map_shape[0]=32.0 must be an integer >= 1"),
        ((4, 32), {}, "map_shape=32 must be a pair (H, W) of integers >= 1"),
        ((4, (32, 32, 1)), {}, "map_shape=(32, 32, 1) must be a pair (H, W)"),
        ((-5, (32, 32)), {}, "batch=-5 must be >= 1"),
        ((0, (32, 32)), {}, "batch=0 must be >= 1"),
        ((2.5, (32, 32)), {}, "batch=2.5 must be an integer >= 1"),
        ((True, (32, 32)), {}, "batch=True must be an integer >= 1"),
        ((4, (32, 32)), {"n_maps": -3}, "n_maps=-3 must be >= 1"),
        ((4, (32, 32)), {"n_maps": 0}, "n_maps=0 must be >= 1"),
        ((4, (32, 32)), {"devices": 0}, "devices=0 must be >= 1"),
        ((4, (32, 32)), {"devices": 1.0}, "devices=1.0 must be an integer"),
    ],
)
def test_estimate_refuses_bad_sizes(args, kwargs, message):
    config = PlannerConfig(n_nodes=128, k_max=8)
    for fn in (resources.estimate_plan_bytes, resources.check_plan_memory):
        with pytest.raises(ValueError, match=re.escape(message)):
            fn(config, *args, **kwargs)


def test_estimate_refuses_a_config_that_is_not_a_planner_config():
    for config in (None, {"n_nodes": 128, "k_max": 8}):
        with pytest.raises(
            ValueError,
            match=re.escape(f"config={config!r} must be a PlannerConfig"),
        ):
            resources.estimate_plan_bytes(config, 4, (32, 32))


def test_estimate_takes_numpy_integers_and_a_list_shape():
    config = PlannerConfig(n_nodes=128, k_max=8)
    est = resources.estimate_plan_bytes
    ref = est(config, 4, (32, 32), 2, 2)
    assert ref > 0
    assert est(config, np.int64(4), [np.int32(32), 32], np.int8(2), 2) == ref


def test_plan_batch_refuses_before_tracing():
    grid_map = jaxprm.GridMap.from_occupancy(np.zeros((10, 10), bool))
    config = PlannerConfig(n_nodes=10**7, k_max=10)
    keys = jax.random.split(jax.random.key(0), 1024)
    before = _plan_jit._cache_size()
    with pytest.raises(MemoryError, match="needs an estimated"):
        jaxprm.plan_batch(
            grid_map, [(2.0, 2.0)] * 1024, [(8.0, 8.0)] * 1024, keys, config
        )
    assert _plan_jit._cache_size() == before


def test_no_check_when_memory_is_unknown(monkeypatch):
    monkeypatch.setattr(resources, "available_bytes", lambda device=None: None)
    config = PlannerConfig(n_nodes=10**7, k_max=10)
    assert resources.check_plan_memory(config, 1024, WAREHOUSE) > 10**12


def test_available_memory_sources(tmp_path, monkeypatch):
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal: 100 kB\nMemAvailable:    2048 kB\n")
    assert resources._meminfo_available(str(meminfo)) == 2048 * 1024
    assert resources._meminfo_available(str(tmp_path / "none")) is None
    meminfo.write_text("MemAvailable: lots\n")
    assert resources._meminfo_available(str(meminfo)) is None
    available = resources.available_bytes()
    assert available is None or available > 0


def test_cli_reports_the_estimate_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(
        resources, "available_bytes", lambda device=None: 16 * GIB
    )
    occ = np.zeros((20, 20), bool)
    path = jaxprm.save_movingai_map(occ, tmp_path / "m.map")
    rc = main(
        [
            "plan",
            str(path),
            "--start",
            "2",
            "2",
            "--goal",
            "15",
            "15",
            "--nodes",
            "10000000",
            "--out",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("jaxprm: error: plan of 1 problem(s)")
    assert "GiB, more than the 16 GiB available" in err[0]
