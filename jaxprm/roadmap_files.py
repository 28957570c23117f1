"""Saving and loading kept roadmaps, for replanning in another process.

A roadmap (`PlanResult.roadmap` of a plan with `keep_roadmap=True`, one
problem's or a batch's) is written as an uncompressed NumPy `.npz` archive
of its arrays plus a format tag and a SHA-256 digest of every array's name,
dtype, shape and bytes. `load_roadmap` accepts only a file whose digest
matches, so an edge table changed on disk can never carry old collision
verdicts into `replan` (which keeps the verdicts of edges far from a
change, see `replanning`).
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .map_files import file_path
from .roadmap import Roadmap

FORMAT = "jaxprm-roadmap-1"

# Field -> (dtype, shape after the batch dimensions; "n" and "k" the
# roadmap's N and K).
_FIELDS = {
    "nodes": (np.float32, ("n", 2)),
    "node_valid": (np.bool_, ("n",)),
    "nbr": (np.int32, ("n", "k")),
    "weight": (np.float32, ("n", "k")),
    "k_node": (np.int32, ("n",)),
    "cost": (np.float32, ("n",)),
    "parent": (np.int32, ("n",)),
    "source": (np.int32, ()),
    "radius": (np.float32, ()),
    "mu": (np.float32, ()),
    "map_key": (np.uint32, (2,)),
}
_TOGETHER = (("cost", "parent", "source"), ("radius", "mu", "map_key"))


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(FORMAT.encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _check_arrays(arrays: dict[str, np.ndarray]) -> str | None:
    """What is wrong with a roadmap's arrays, or None."""
    for name in ("nodes", "node_valid", "nbr", "weight", "k_node"):
        if name not in arrays:
            return f"no {name!r} array"
    for name, a in arrays.items():
        if name not in _FIELDS:
            return f"unknown array {name!r}"
        if a.dtype != _FIELDS[name][0]:
            return f"{name} has dtype {a.dtype}, expected {_FIELDS[name][0]}"
    nbr = arrays["nbr"].shape
    if len(nbr) < 2 or 0 in nbr[-2:]:
        return f"nbr has shape {nbr}, expected [..., N, K]"
    lead, (n, k) = nbr[:-2], nbr[-2:]
    for name, a in arrays.items():
        dims = {"n": n, "k": k}
        want = lead + tuple(dims.get(d, d) for d in _FIELDS[name][1])
        if a.shape != want:
            return f"{name} has shape {a.shape}, expected {want}"
    for group in _TOGETHER:
        if len({name in arrays for name in group}) > 1:
            return f"{', '.join(group)} go together"
    if not np.isfinite(arrays["nodes"]).all():
        return "nodes has NaN or inf coordinates"
    if ((arrays["nbr"] < 0) | (arrays["nbr"] > n)).any():
        return f"nbr has indices outside [0, {n}]"
    return None


def _arrays_of(roadmap: Roadmap) -> dict[str, np.ndarray]:
    arrays = {}
    for name in Roadmap._fields:
        value = getattr(roadmap, name)
        if value is not None:
            arrays[name] = np.asarray(value)
    return arrays


def save_roadmap(path, roadmap: Roadmap) -> Path:
    """Writes a roadmap to `path` (an `.npz` file), atomically.

    Args:
      path: the file to write; its folder must exist.
      roadmap: a `Roadmap` (`PlanResult.roadmap` of `plan` or `plan_batch`
        with `keep_roadmap=True`), with or without batch dimensions.

    Returns:
      The path written.

    Raises:
      ValueError: if `roadmap` is not a Roadmap or its arrays do not have
        the dtypes and shapes of one.
    """
    if not isinstance(roadmap, Roadmap):
        raise ValueError(
            "save_roadmap needs a jaxprm.Roadmap (PlanResult.roadmap of a "
            f"plan with keep_roadmap=True), got {type(roadmap).__name__}"
        )
    arrays = _arrays_of(roadmap)
    problem = _check_arrays(arrays)
    if problem is not None:
        raise ValueError(f"not a roadmap: {problem}")
    path = file_path(path, "roadmap")
    buf = io.BytesIO()
    np.savez(
        buf,
        format=np.array(FORMAT),
        digest=np.array(_digest(arrays)),
        **arrays,
    )
    from .sweep import _atomic_write

    try:
        _atomic_write(path, buf.getvalue())
    finally:  # a write that failed leaves no temporary file behind
        path.with_name(f".{path.name}.{os.getpid()}.tmp").unlink(
            missing_ok=True
        )
    return path


def load_roadmap(path) -> Roadmap:
    """Reads a roadmap written by `save_roadmap`.

    Args:
      path: the `.npz` file.

    Returns:
      The `Roadmap`, its arrays on the default device, bit for bit the
      saved ones (None where the saved roadmap had None).

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: naming the file if it is not a roadmap file of this
        format (unreadable, truncated, another format or version, changed
        since it was written, or arrays of the wrong dtype or shape).
    """
    path = file_path(path, "roadmap")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such roadmap file")

    def bad(msg):
        return ValueError(f"{path}: not a jaxprm roadmap file: {msg}")

    if not path.is_file():
        raise bad("not a regular file")

    with open(path, "rb") as f:
        if f.read(4) != b"PK\x03\x04":
            raise bad("not an .npz (zip) archive")
        f.seek(0)
        try:
            with np.load(f, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        # zipfile reports damage in many ways (a flipped byte can make a
        # member look encrypted or of an unknown method or version).
        except (
            OSError,
            ValueError,
            EOFError,
            KeyError,
            RuntimeError,
            zipfile.BadZipFile,
        ) as e:
            why = " ".join(str(e).split()) or type(e).__name__
            raise bad(f"unreadable ({why})") from None
    tag = arrays.pop("format", None)
    digest = arrays.pop("digest", None)
    if tag is None or tag.shape != () or tag.dtype.kind != "U":
        raise bad("no format tag")
    if str(tag) != FORMAT:
        raise bad(f"format {str(tag)!r}, this version reads {FORMAT!r}")
    problem = _check_arrays(arrays)
    if problem is not None:
        raise bad(problem)
    if digest is None or digest.shape != () or str(digest) != _digest(arrays):
        raise bad("its digest does not match its arrays (changed on disk)")
    return Roadmap(
        **{
            name: (jnp.asarray(arrays[name]) if name in arrays else None)
            for name in Roadmap._fields
        }
    )
