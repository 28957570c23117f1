"""Sharding over devices and processes: results equal the unsharded run."""

import csv
import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxprm import GridMap, sharding, smoothing
from jaxprm.sweep import KEY_COLUMN, RUN_COLUMNS

ROOT = Path(__file__).resolve().parents[1]

# Runs in a fresh interpreter with 4 emulated CPU devices and prints one
# verdict per check as JSON. "sharded": plans 7 problems (not a multiple of
# 4) sharded over four devices (2 problems each, one chunk), with one
# replicated map, with a list of maps split with the batch and with that
# list at 0.3 m cells and clearance-weighted edges (mu > 0), and compares
# every result field (the kept roadmap too) bit for bit with the plans on
# one device in 4 chunks of 2 (one padding problem). "chunked": those
# one-device chunked plans of the map lists against one vmap of all 7 on
# one device. The
# one-device plans of the replicated map take it as a list of 7 copies, so
# both one-device chunked runs share a compile: 4 compiles in all. Every
# run compiles with FAST_COMPILE (less compile time), and the script checks
# that the options reach the sharded program's jax.jit. "memory": the
# memory guard's estimate for meshes of 4, 2 and 1 devices.
SHARDED_SCRIPT = textwrap.dedent(
    """
    import dataclasses, json
    import jax, numpy as np
    from helpers import seven_problems
    from jaxprm import (
        FAST_COMPILE, PlannerConfig, plan_batch, resources, stack_maps,
        xla_options,
    )

    assert len(jax.devices()) == 4, jax.devices()
    jit_options, options_seen = xla_options.jit_options, []

    def recorded(pairs):
        options_seen.append(pairs)
        return jit_options(pairs)

    xla_options.jit_options = recorded
    (one_map, other), starts, goals, keys, radius = seven_problems()
    b = len(starts)
    one_device = jax.devices()[:1]

    def same(a, b):
        fields = []
        for name in a._fields:
            x, y = getattr(a, name), getattr(b, name)
            if x is None:
                assert y is None, name
                continue
            for u, v in zip(jax.tree.leaves(x), jax.tree.leaves(y)):
                u, v = np.asarray(u), np.asarray(v)
                assert u.shape == v.shape, (name, u.shape, v.shape)
                if not np.array_equal(u, v, equal_nan=True):
                    fields.append(name)
        assert not fields, fields

    cfg = PlannerConfig(
        n_nodes=64, k_max=6, method="prm", batch_chunk=2, keep_roadmap=True,
        compiler_options=FAST_COMPILE,
    )
    verdicts = {}

    def check(name, fn):
        try:
            fn()
            verdicts[name] = "identical"
        except AssertionError as e:
            verdicts[name] = f"differs: {e!r}"

    mixed = [one_map, other] * 3 + [other]
    # The same problems at 0.3 m cells with clearance-weighted edges (mu):
    # the weights read the distance field at a resolution that is not a
    # power of 2.
    def scaled(m):
        return type(m).from_occupancy(np.asarray(m.occupancy), 0.3)

    small = [scaled(m) for m in mixed]
    plain = dict(starts=starts, goals=goals, radius=radius)
    weighted = dict(starts=0.3 * starts, goals=0.3 * goals,
                    radius=0.3 * radius, mu=np.linspace(0.2, 1.0, b))
    cases = ((one_map, [one_map] * b, plain), (mixed, mixed, plain),
             (small, small, weighted))

    def planned(maps, kw, **more):
        kw = dict(kw)
        return plan_batch(maps, kw.pop("starts"), kw.pop("goals"), keys,
                          more.pop("config", cfg), **kw, **more)

    singles = [
        jax.device_get(planned(listed, kw, mesh=one_device))
        for _, listed, kw in cases
    ]

    def sharded():
        for i, ((maps, _, kw), single) in enumerate(zip(cases, singles)):
            options_seen.clear()
            out = planned(maps, kw)
            assert len(out.success.sharding.device_set) == 4
            # The last case reuses the second's program (same shapes).
            assert options_seen == [FAST_COMPILE] or i == 2, options_seen
            out = jax.device_get(out)
            assert out.success.shape == (b,)
            assert single.success.sum() >= 4, single.success
            same(single, out)

    def one_vmap():
        for (_, listed, kw), single in zip(cases[1:], singles[1:]):
            whole = planned(
                listed, kw, config=dataclasses.replace(cfg, batch_chunk=None),
                mesh=one_device,
            )
            whole = jax.device_get(whole)
            assert whole.success.sum() >= 4, whole.success
            same(whole, single)

    def memory():
        # 8 problems in chunks of 2: on 4 host devices 8 live at once, on
        # 2 devices 4, on one 2; a stacked map is split with the batch.
        stacked = stack_maps([one_map] * 8)
        for mesh, devices in ((None, 4), (jax.devices()[:2], 2),
                              (one_device, 1)):
            for maps, n_maps in ((one_map, 1), (stacked, 8)):
                got = resources.check_batch_memory(cfg, 8, maps, mesh)
                want = resources.estimate_plan_bytes(
                    cfg, 8, one_map.shape, n_maps, devices)
                assert got == want, (mesh, n_maps, got, want)
        on_all = resources.check_batch_memory(cfg, 8, one_map)
        on_one = resources.check_batch_memory(cfg, 8, one_map, one_device)
        assert on_all > on_one, (on_all, on_one)

    check("sharded", sharded)
    check("chunked", one_vmap)
    check("memory", memory)
    print(json.dumps(verdicts))
    """
)


def _env(**extra):
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    env.update(extra)
    paths = [str(ROOT), str(ROOT / "tests"), env.get("PYTHONPATH", "")]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


def _run_script(script: str, xla_flags: str) -> str:
    """stdout of `script` in a fresh interpreter (which must succeed)."""
    out = subprocess.run(
        [sys.executable, "-c", script],
        env=_env(XLA_FLAGS=xla_flags),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.fixture(scope="module")
def sharded_verdicts() -> dict[str, str]:
    flags = "--xla_force_host_platform_device_count=4"
    return json.loads(_run_script(SHARDED_SCRIPT, flags).splitlines()[-1])


def test_sharded_batch_equals_single_device(sharded_verdicts):
    assert sharded_verdicts["sharded"] == "identical"


def test_chunked_batch_equals_one_vmap(sharded_verdicts):
    # 7 problems, one map each, 2 at a time: 4 chunks of 2 (one padding
    # problem), every result field (the kept roadmap too) bit for bit.
    assert sharded_verdicts["chunked"] == "identical"


def test_memory_guard_counts_the_mesh_devices(sharded_verdicts):
    # The guard counts the devices of the mesh the batch runs on, each
    # with its share: a one-device mesh is not charged for four.
    assert sharded_verdicts["memory"] == "identical"


def test_padding_repeats_the_last_problem_and_is_dropped():
    tree = (np.arange(5), np.arange(10).reshape(5, 2))
    padded = sharding.pad_batch(tree, 5, 8)
    np.testing.assert_array_equal(padded[0], [0, 1, 2, 3, 4, 4, 4, 4])
    np.testing.assert_array_equal(padded[1][5:], [[8, 9]] * 3)
    back = sharding.unpad_batch(padded, 5)
    np.testing.assert_array_equal(back[1], tree[1])
    assert sharding.padded_size(5, 4) == 8
    assert sharding.padded_size(8, 4) == 8
    assert sharding.padded_size(1, 3) == 3


def test_chunk_layout_and_map_in_chunks():
    assert sharding.chunk_layout(5, None) == (1, 5)
    assert sharding.chunk_layout(32, 32) == (1, 32)
    assert sharding.chunk_layout(64, 32) == (2, 32)
    assert sharding.chunk_layout(33, 32) == (2, 17)  # one padding problem
    assert sharding.chunk_layout(100, 1) == (100, 1)
    x = np.arange(33 * 3, dtype=np.float32).reshape(33, 3)
    seen = []

    def fn(tree):
        a, b = tree
        seen.append(a.shape[0])
        return {"sum": a.sum(axis=1) + b, "double": 2 * a}

    out = jax.jit(lambda t: sharding.map_in_chunks(fn, t, 32))((x, x[:, 0]))
    assert seen == [17]
    np.testing.assert_array_equal(out["sum"], x.sum(axis=1) + x[:, 0])
    np.testing.assert_array_equal(out["double"], 2 * x)


def test_use_cpu_devices(capsys):
    # In a fresh interpreter the count is set before JAX starts.
    script = (
        "import jax, jaxprm; jaxprm.sharding.use_cpu_devices(3); "
        "print(len(jax.devices()))"
    )
    assert _run_script(script, "").split() == ["3"]
    # Here JAX has started: its own count is accepted, another is refused.
    have = len(jax.devices("cpu"))
    sharding.use_cpu_devices(have)
    with pytest.raises(ValueError, match="already started with"):
        sharding.use_cpu_devices(have + 1)
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(ValueError, match="must be an int >= 1"):
            sharding.use_cpu_devices(bad)
    from jaxprm.cli import main

    rc = main(["sweep", "--cpu-devices", "0", "--out", "unused"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "CPU device count 0" in err[0]


def test_mesh_arguments():
    mesh = sharding.as_mesh(None)
    assert mesh.axis_names == (sharding.BATCH_AXIS,)
    assert mesh.size == len(jax.local_devices())
    assert sharding.as_mesh(jax.devices()[:1]).size == 1
    with pytest.raises(ValueError, match="twice"):
        sharding.batch_mesh([jax.devices()[0]] * 2)
    with pytest.raises(ValueError, match="at least one device"):
        sharding.batch_mesh([])
    two_axes = jax.sharding.Mesh(
        np.array(jax.devices()[:1]).reshape(1, 1), ("a", "b")
    )
    with pytest.raises(ValueError, match="one axis"):
        sharding.as_mesh(two_axes)
    with pytest.raises(ValueError, match="mesh must be"):
        sharding.as_mesh("gpu")


def test_one_problem_at_a_time_has_the_same_bits_in_any_batch():
    # The Eq. 2 cost and its gradient: float32 chains whose vmapped
    # fusion (and so rounding) depends on the batch shape.
    occ = np.zeros((40, 60), bool)
    occ[10:30, 28:32] = True
    grid_map = GridMap.from_occupancy(occ, 0.5)
    rng = np.random.default_rng(0)
    b, m = 64, 128
    t = np.linspace(0.0, 1.0, m)[None, :, None]
    a = rng.uniform([2, 2], [28, 18], (b, 2))[:, None]
    z = rng.uniform([2, 2], [28, 18], (b, 2))[:, None]
    paths = a * (1 - t) + z * t + rng.normal(0, 0.3, (b, m, 2)) * t * (1 - t)
    paths = jnp.asarray(paths, jnp.float32)
    radius = jnp.asarray(rng.uniform(0.1, 0.3, b), jnp.float32)

    def cost_and_grad(q, r, gm):
        cost = lambda q: smoothing.trajectory_cost(q, gm, radius=r)  # noqa
        return {"cost": cost(q), "grad": jax.grad(cost)(q)}

    one = sharding.one_problem_at_a_time(cost_and_grad)
    batched = jax.jit(jax.vmap(one, in_axes=(0, 0, None)))
    ref = jax.device_get(batched(paths, radius, grid_map))
    alone = jax.jit(one)
    for i in (0, 5, 63):
        got = jax.device_get(alone(paths[i], radius[i], grid_map))
        for name in ("cost", "grad"):
            assert np.array_equal(got[name], ref[name][i]), (i, name)
    for size in (1, 5, 16):
        part = jax.device_get(batched(paths[:size], radius[:size], grid_map))
        for name in ("cost", "grad"):
            assert np.array_equal(part[name], ref[name][:size]), size
    # A second vmap level, the radius shared by the inner one.
    nested = jax.jit(
        jax.vmap(jax.vmap(one, in_axes=(0, None, None)), in_axes=(0, 0, None))
    )
    grid = jax.device_get(
        nested(paths.reshape(8, 8, m, 2), radius[::8], grid_map)
    )
    for i, j in ((0, 0), (3, 5), (7, 7)):
        got = jax.device_get(alone(paths[8 * i + j], radius[8 * i], grid_map))
        assert np.array_equal(got["cost"], grid["cost"][i, j])
        assert np.array_equal(got["grad"], grid["grad"][i, j])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len({r[KEY_COLUMN] for r in rows}) == len(rows)
    return {
        r[KEY_COLUMN]: {k: v for k, v in r.items() if k not in RUN_COLUMNS}
        for r in rows
    }


def test_two_process_sweep_merges_to_the_single_process_rows(tmp_path):
    """Two processes on loopback (jax.distributed), then `jaxprm report`."""
    sweep_args = [
        "--map", str(ROOT / "maps/narrow_passage.yaml"),
        "--methods", "prm",
        "--nodes", "64",
        "--k", "6",
        "--seeds", "5",
        "--chunk-size", "4",
        "--option", "smoothing=none",
        "--no-progress",
    ]  # fmt: skip
    cache = str(tmp_path / "cache")
    port = _free_port()
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "jaxprm",
                "sweep",
                *sweep_args,
                "--out",
                str(tmp_path / "dist"),
                "--compile-cache",
                cache,
                "--distributed",
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
            ],  # fmt: skip
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    single = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxprm",
            "sweep",
            *sweep_args,
            "--out",
            str(tmp_path / "single"),
            "--compile-cache",
            cache,
        ],  # fmt: skip
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert single.returncode == 0, single.stderr[-3000:]
    shards = [
        _rows(tmp_path / f"dist/process-{i}-of-2/results.csv") for i in range(2)
    ]
    assert shards[0] and shards[1]
    assert not set(shards[0]) & set(shards[1])

    report = subprocess.run(
        [sys.executable, "-m", "jaxprm", "report", str(tmp_path / "dist")],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert report.returncode == 0, report.stderr[-3000:]
    merged = _rows(tmp_path / "dist/merged.csv")
    expected = _rows(tmp_path / "single/results.csv")
    assert len(expected) == 5
    assert merged == expected
