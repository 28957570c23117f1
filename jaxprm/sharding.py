"""Sharding a batch of plans over devices with `jax.sharding`.

The batch axis is split over a 1-D device mesh (axis name "batch") with
`jax.shard_map`: every device runs the same compiled per-problem function
on its slice of the batch, with no communication between devices, and the
map is replicated (or split with the batch when there is one map per
problem). A batch that is not a multiple of the device count is padded by
repeating its last problem; the padding is dropped from the results. Each
problem's result depends only on its own inputs and is bit-identical to
the unsharded run: the smoothing stage and a replan's repair samples, whose
float32 arithmetic XLA would otherwise fuse differently per batch size,
run one problem at a time (`one_problem_at_a_time`). A batch above a chunk
size runs chunk after chunk (`map_in_chunks`), with the same bits.

Several processes (`jax.distributed.initialize`) each shard their own
problems over their local devices; see `jaxprm.sweep` for how a sweep
splits its rows between processes.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.custom_batching
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import xla_options

BATCH_AXIS = "batch"


def batch_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh named "batch" over `devices`.

    Args:
      devices: the devices to use (default: every device this process can
        address, which is all of `jax.devices()` in a single process).

    Raises:
      ValueError: for an empty device list, repeated devices, or a device
        of another process.
    """
    if devices is None:
        devices = jax.local_devices()
    devices = list(devices)
    if not devices:
        raise ValueError("batch_mesh needs at least one device")
    if len(set(devices)) != len(devices):
        raise ValueError(f"batch_mesh got a device twice: {devices}")
    me = jax.process_index()
    foreign = [d for d in devices if d.process_index != me]
    if foreign:
        raise ValueError(
            f"devices {foreign} belong to another process; a plan batch is "
            "sharded over this process's devices (jax.local_devices())"
        )
    return Mesh(np.array(devices), (BATCH_AXIS,))


def as_mesh(mesh) -> Mesh:
    """`mesh` as a 1-D batch mesh: None (all local devices), a `Mesh`
    with one axis, or a sequence of devices.

    Raises:
      ValueError: for a mesh with more than one axis or anything else.
    """
    if mesh is None:
        return batch_mesh()
    if isinstance(mesh, Mesh):
        if len(mesh.axis_names) != 1:
            raise ValueError(
                f"mesh must have one axis (the batch), got axes "
                f"{mesh.axis_names}"
            )
        return batch_mesh(list(mesh.devices.flat))
    if isinstance(mesh, Sequence) and all(
        isinstance(d, jax.Device) for d in mesh
    ):
        return batch_mesh(mesh)
    raise ValueError(
        f"mesh must be None, a jax.sharding.Mesh or a list of devices, "
        f"got {mesh!r}"
    )


def use_cpu_devices(count: int) -> None:
    """Makes JAX's CPU backend offer `count` devices to shard batches over.

    XLA runs one computation mostly on one core, so on a multi-core CPU a
    batch sharded over several host devices (the default mesh of
    `plan_batch` is every device) runs on several cores. The count can only
    be set before JAX starts its backends (before the first JAX operation
    of the process); `jaxprm sweep --cpu-devices N` calls this first.

    Raises:
      ValueError: for a count below 1, or when JAX has already started
        with another number of CPU devices.
    """
    if (
        not isinstance(count, int | np.integer)
        or isinstance(count, bool)
        or count < 1
    ):
        raise ValueError(f"CPU device count {count!r} must be an int >= 1")
    try:
        jax.config.update("jax_num_cpu_devices", int(count))
    except RuntimeError:
        have = len(jax.devices("cpu"))
        if have != count:
            raise ValueError(
                f"cannot use {count} CPU devices: JAX has already started "
                f"with {have}; set the count before the first JAX operation"
            ) from None


def padded_size(batch: int, n_devices: int) -> int:
    """The smallest multiple of `n_devices` that is >= `batch`."""
    return -(-batch // n_devices) * n_devices


def pad_batch(tree, batch: int, size: int):
    """Pads every leaf's leading axis from `batch` to `size` by repeating
    the last entry (a valid problem, so the padding plans normally)."""
    if size == batch:
        return tree
    take = np.minimum(np.arange(size), batch - 1)
    return jax.tree.map(lambda x: x[take], tree)


def unpad_batch(tree, batch: int):
    """The first `batch` entries of every leaf (None leaves stay None)."""
    return jax.tree.map(lambda x: x[:batch], tree)


def chunk_layout(batch: int, chunk: int | None) -> tuple[int, int]:
    """(chunks, problems per chunk) of a batch run `chunk` at a time.

    ceil(batch / chunk) chunks of equal size, at most `chunk` each, so the
    padding is under one problem per chunk; (1, batch) when the batch fits
    in one chunk or `chunk` is None.
    """
    if chunk is None or batch <= chunk:
        return 1, batch
    n_chunks = -(-batch // chunk)
    return n_chunks, -(-batch // n_chunks)


def map_in_chunks(fn, batched, chunk: int | None):
    """`fn(batched)`, computed `chunk` problems at a time.

    `fn` maps a pytree whose leaves share a leading batch axis B to a
    pytree of the same kind. For B above `chunk` the batch is padded by
    repeating its last problem to `chunk_layout`'s chunks, `fn` runs on one
    chunk after another inside a `lax.map`, and the padding is dropped: the
    live arrays are those of one chunk (plus the outputs), and a chunk of
    a few dozen problems stays in the CPU caches where the whole batch
    would not. Each problem's result must depend only on its own inputs
    (true of the planner), so it is the same as in one call of `fn`.
    Unlike `lax.map(..., batch_size=)`, which vmaps the remainder apart (a
    second copy of the program to compile), the chunks are of one size,
    and `fn` does its own vmap (the replanner names its axis).
    """
    batch = jax.tree.leaves(batched)[0].shape[0]
    n_chunks, size = chunk_layout(batch, chunk)
    if n_chunks == 1:
        return fn(batched)
    padded = pad_batch(batched, batch, n_chunks * size)
    stacked = jax.tree.map(
        lambda x: x.reshape((n_chunks, size) + x.shape[1:]), padded
    )
    out = jax.lax.map(fn, stacked)
    flat = jax.tree.map(
        lambda x: x.reshape((n_chunks * size,) + x.shape[2:]), out
    )
    return unpad_batch(flat, batch)


def vmap_in_chunks(fn, args, in_axes, chunk: int | None, axis_name=None):
    """`jax.vmap(fn, in_axes, axis_name=axis_name)(*args)`, `chunk`
    problems at a time (`map_in_chunks`): the arguments with axis 0 are
    split into chunks, those with axis None are shared by every chunk."""
    split = [i for i, axis in enumerate(in_axes) if axis is not None]

    def run(batch):
        full = list(args)
        for i, x in zip(split, batch, strict=True):
            full[i] = x
        return jax.vmap(fn, in_axes=in_axes, axis_name=axis_name)(*full)

    return map_in_chunks(run, tuple(args[i] for i in split), chunk)


@functools.cache
def sharded_batch_function(
    fn, mesh: Mesh, map_axis, static: tuple, compiler_options: tuple = ()
):
    """jit(shard_map(fn)) over the batch axis of `mesh`.

    `fn(keys, grid_map, starts, goals, params, *static)` must be a batched
    function of per-problem leading axes whose outputs all have the batch
    axis first. The map is replicated when `map_axis` is None.
    `compiler_options`: XLA (name, value) pairs the program compiles with.
    """
    batched = PartitionSpec(BATCH_AXIS)
    map_spec = PartitionSpec() if map_axis is None else batched

    def local(keys, grid_map, starts, goals, params):
        return fn(keys, grid_map, starts, goals, params, *static)

    return jax.jit(
        jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(batched, map_spec, batched, batched, batched),
            out_specs=batched,
            check_vma=False,
        ),
        compiler_options=xla_options.jit_options(compiler_options),
    )


def place(tree, mesh: Mesh, split: bool):
    """Puts `tree` on the mesh: split along the batch axis, or replicated."""
    spec = PartitionSpec(BATCH_AXIS) if split else PartitionSpec()
    return jax.device_put(tree, NamedSharding(mesh, spec))


def one_problem_at_a_time(fn):
    """`fn` whose vmap runs it for one problem after another (`lax.map`).

    XLA fuses a vmapped computation differently for different batch sizes,
    and on a CPU a fused multiply-add rounds differently from a multiply
    followed by an add, so a vmapped float32 result can depend on how many
    problems share the call. Under the returned function's vmap rule every
    problem runs the same unbatched program, so its result has the same
    bits in any batch size, batch position or device split. Without vmap it
    is `fn`. Arguments and results are pytrees of arrays; batched outputs
    come back with the batch axis first. Like every `custom_vmap` function
    it has no reverse-mode derivative: differentiate `fn` itself (as
    `experiments/smoothing.py` differentiates `smoothing.smooth_path`).
    """
    wrapped = jax.custom_batching.custom_vmap(fn)

    @wrapped.def_vmap
    def _rule(axis_size, in_batched, *args):
        leaves, tree = jax.tree.flatten(args)
        flags = tree.flatten_up_to(tuple(in_batched))
        pairs = list(zip(leaves, flags, strict=True))

        def one(batched_leaves):
            it = iter(batched_leaves)
            full = [next(it) if b else x for x, b in pairs]
            return wrapped(*jax.tree.unflatten(tree, full))

        out = jax.lax.map(one, [x for x, b in pairs if b])
        return out, jax.tree.map(lambda _: True, out)

    return wrapped
