"""XLA compiler options of a planner configuration.

`PlannerConfig.compiler_options` (and `ReplanConfig.compiler_options`)
holds (name, value) pairs that the planner's (the replanner's) compiled
program is built with (`jax.jit`'s `compiler_options`: XLA `DebugOptions`
fields). They are part of the
static configuration: another set of options is another compile, and the
defaults of every other configuration are untouched.

`FAST_COMPILE` is the set measured in README "Performance": on a CPU it
switches off XLA's newer fusion emitters, whose kernel-by-kernel code
generation is most of a plan's compile time. The older emitter compiled
the reference plan in 21-23% less time; its plans ran 1.16x slower with
`smoothing="none"` and level with gradient smoothing. Paths and roadmaps
kept their bits; Eq. 2's cost sums and gradient-smoothed paths may differ
in the last bits. Replans with it ran 2.1x slower and compiled no faster.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import jax
import numpy as np

FAST_COMPILE: tuple[tuple[str, bool], ...] = (
    ("xla_cpu_use_fusion_emitters", False),
)

OptionPairs = tuple[tuple[str, bool | int | float | str], ...]


def as_option_pairs(value) -> OptionPairs:
    """Compiler options as sorted (name, value) pairs.

    Args:
      value: a mapping of option names to values, an iterable of (name,
        value) pairs, or None (no options). Values are bools, ints, finite
        floats or strings (numpy scalars are converted).

    Returns:
      The pairs sorted by name: equal options give equal (hashable) values.

    Raises:
      ValueError: for anything else, a repeated name or an empty name.
    """
    if value is None:
        return ()
    items = value.items() if isinstance(value, Mapping) else value
    if isinstance(items, str | bytes):
        raise ValueError(_malformed(value))
    try:
        pairs = [tuple(item) for item in items]
    except TypeError:
        raise ValueError(_malformed(value)) from None
    options = {}
    for pair in pairs:
        if len(pair) != 2 or not isinstance(pair[0], str) or not pair[0]:
            raise ValueError(_malformed(value))
        name, option = pair
        if isinstance(option, np.generic):
            option = option.item()
        if not isinstance(option, bool | int | float | str) or (
            isinstance(option, float) and not math.isfinite(option)
        ):
            raise ValueError(
                f"compiler_options: {name}={option!r} must be a bool, int, "
                "finite float or str"
            )
        if name in options:
            raise ValueError(f"compiler_options: {name} is given twice")
        options[name] = option
    return tuple(sorted(options.items()))


def _malformed(value) -> str:
    return (
        f"compiler_options={value!r} must be a mapping or (name, value) "
        "pairs of XLA option names and values"
    )


def jit_options(pairs: OptionPairs) -> dict | None:
    """The pairs as `jax.jit`'s compiler_options (None for none)."""
    return dict(pairs) or None


@functools.cache
def jit_with(fn, static_argnames: tuple[str, ...], pairs: OptionPairs):
    """`jax.jit(fn)` built with these XLA options, one per (fn, options)."""
    return jax.jit(
        fn, static_argnames=static_argnames, compiler_options=jit_options(pairs)
    )


# Option sets XLA has accepted in this process.
_ACCEPTED: set[OptionPairs] = set()


def check_accepted(pairs: OptionPairs) -> None:
    """Raises ValueError naming the problem if XLA rejects `pairs`.

    Compiles a one-operation program with the options (milliseconds),
    so an unknown option name or a value of the wrong type is reported
    before the planner is traced. A successful check is remembered.
    """
    if not pairs or pairs in _ACCEPTED:
        return
    probe = jax.jit(lambda x: x + 1, compiler_options=jit_options(pairs))
    try:
        probe.lower(np.float32(0)).compile()
    except jax.errors.JaxRuntimeError as exc:
        raise ValueError(f"compiler_options {dict(pairs)}: {exc}") from None
    _ACCEPTED.add(pairs)
