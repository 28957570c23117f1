"""Where a plan's (or replan's) compile time goes, function by function.

Most of a plan's XLA compile is code generation, one LLVM module per
kernel. This script compiles `plan_batch` (or, with `--replan`,
`replan_batch` after the local change of `experiments/dynamic.py`) on the
warehouse reference problem once, with XLA's per-module timers on
(`TF_CPP_VMODULE=ir_compiler=1`) and the optimised program dumped. Each
module's time is charged to the jaxprm function its kernel was traced
from (the innermost jaxprm frame of the instruction's stack, as in
`experiments/profile_kernels.py`); "?" holds the kernels without one
(copies and other instructions XLA adds).

    python experiments/profile_compile.py [--replan] [--batch 64]
        [--smoothing none] [--top 30] [--fast-compile]

The module times are summed over XLA's compile threads, so their total
exceeds the wall time of the compile; read the shares. They move with the
load like every timing on a shared machine: compare two versions with
`experiments/ab_compare.py BASE --compile R` (alternating, in one process).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import profile_kernels

_MODULE = re.compile(r"Compiled LLVM module: (\S+) time: .*?\((\d+) us\)")


def instruction_of(module: str) -> str:
    """The HLO instruction an LLVM module was generated for."""
    name = re.sub(r"^__compute_module_", "", module)
    name = re.sub(r"_kernel_module$", "", name)
    return re.sub(r"^__compute_module_wrapped_", "wrapped_", name)


def module_times(log_text: str) -> list[tuple[str, float]]:
    """(instruction, milliseconds) of every LLVM module in XLA's log."""
    return [
        (instruction_of(m.group(1)), int(m.group(2)) / 1e3)
        for m in _MODULE.finditer(log_text)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    profile_kernels.add_problem_options(parser)
    parser.add_argument("--top", type=int, default=30)
    args = parser.parse_args()
    module = "replan_vmapped" if args.replan else "plan_vmapped"
    with tempfile.TemporaryDirectory() as tmp:
        dump, log = Path(tmp, "dump"), Path(tmp, "xla.log")
        profile_kernels.dump_optimised_program(dump, module)
        os.environ["TF_CPP_MIN_LOG_LEVEL"] = "0"
        os.environ["TF_CPP_VMODULE"] = "ir_compiler=1"
        # XLA logs to file descriptor 2: send it to the log file while JAX
        # runs, and keep Python's own errors on the terminal.
        terminal = os.dup(2)
        sys.stderr = os.fdopen(os.dup(terminal), "w", buffering=1)
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
        os.dup2(fd, 2)
        import jax

        run = profile_kernels.reference_run(args)
        before = log.stat().st_size
        t0 = time.perf_counter()
        jax.block_until_ready(run(0))
        first_call = time.perf_counter() - t0
        os.dup2(terminal, 2)
        with open(log) as f:
            f.seek(before)
            times = module_times(f.read())
        hlo = next(dump.glob(f"*{module}.cpu_after_optimizations.txt"))
        stacks = profile_kernels.stack_tables(hlo.read_text())
    spent, count = collections.Counter(), collections.Counter()
    for instruction, ms in times:
        stack = stacks.get(instruction)
        where = f"{stack[-1][0]}:{stack[-1][1]}" if stack else "?"
        spent[where] += ms
        count[where] += 1
    total = sum(spent.values())
    what = "replan_batch" if args.replan else "plan_batch"
    print(
        f"{what}, batch {args.batch}, smoothing {args.smoothing!r}"
        f"{', FAST_COMPILE' if args.fast_compile else ''}: first call "
        f"{first_call:.2f} s; {len(times)} LLVM modules, {total / 1e3:.2f} s "
        "of code generation summed over XLA's threads"
    )
    print("\n| function | modules | codegen (ms) | share |")
    print("|---|---|---|---|")
    for where, ms in spent.most_common(args.top):
        print(f"| {where} | {count[where]} | {ms:.0f} | {ms / total:.1%} |")


if __name__ == "__main__":
    main()
