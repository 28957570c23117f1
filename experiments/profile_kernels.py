"""Where a batched plan or replan spends its time, kernel by kernel.

Runs `plan_batch` (or, with `--replan`, `replan_batch` after the local
change of `experiments/dynamic.py`) on the warehouse reference problem
under `jax.profiler`, with XLA dumping the optimised program. Every kernel
of the trace is matched with its instruction in the dump, whose stack
frame names the jaxprm code it was traced from, and the kernel time is
summed per function and per source line of the innermost frame (the
frames recorded do not always reach the outer functions, so there are no
inclusive totals).

    python experiments/profile_kernels.py [--replan] [--batch 64]
        [--smoothing none] [--calls 3] [--top 40] [--fast-compile]

Times are summed over the kernels, so where XLA runs kernels on several
threads at once the total exceeds the wall time, and the profiler slows
the calls; read the shares. Loops (`while`) are containers and are not
counted themselves. XLA may merge identical operations traced from two
functions and keep the stack of one, so a function can be charged for
another's work.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from script_support import positive_int  # experiments/ is on the path

HERE = Path(__file__).resolve().parent
_SECTIONS = ("FileNames", "FunctionNames", "FileLocations", "StackFrames")
_CONTAINERS = ("while", "conditional", "call", "$", "Thunk", "end:")


def stack_tables(hlo: str):
    """{instruction name: [(file, function, line), ...] outermost first}."""
    tables = {name: {} for name in _SECTIONS}
    section = None
    for line in hlo.splitlines():
        if line in _SECTIONS:
            section = line
            continue
        if section is None:
            continue
        if not line.strip():
            section = None
            continue
        key, rest = line.split(" ", 1)
        fields = dict(re.findall(r"(\w+)=(\d+)", rest))
        tables[section][int(key)] = fields or rest.strip('"')
    files, funcs = tables["FileNames"], tables["FunctionNames"]
    locations = {
        i: (
            Path(files[int(f["file_name_id"])]).name,
            funcs[int(f["function_name_id"])],
            int(f["line"]),
        )
        for i, f in tables["FileLocations"].items()
    }
    frames = tables["StackFrames"]

    def chain(frame):
        out = []
        while frame in frames:
            out.append(locations[int(frames[frame]["file_location_id"])])
            parent = int(frames[frame].get("parent_frame_id", 0))
            if parent in (0, frame):
                break
            frame = parent
        return out[::-1]

    stacks = {}
    pattern = re.compile(r"\s*(?:ROOT )?%?([\w.\-]+) = .*stack_frame_id=(\d+)")
    for line in hlo.splitlines():
        m = pattern.match(line)
        if m:
            stacks[m.group(1)] = chain(int(m.group(2)))
    return stacks


def kernel_times(trace_dir: Path) -> list[tuple[str, float]]:
    """(kernel name, microseconds) of every complete event in the trace."""
    path = next(trace_dir.rglob("*.json.gz"))
    events = json.load(gzip.open(path))
    if isinstance(events, dict):
        events = events["traceEvents"]
    return [
        (e["name"], e["dur"])
        for e in events
        if e.get("ph") == "X" and "dur" in e
    ]


def add_problem_options(parser: argparse.ArgumentParser) -> None:
    """The options that choose the profiled call (see `reference_run`)."""
    parser.add_argument("--replan", action="store_true")
    parser.add_argument("--batch", type=positive_int, default=64)
    parser.add_argument(
        "--smoothing", choices=("gradient", "bspline", "none"), default="none"
    )
    parser.add_argument(
        "--fast-compile",
        action="store_true",
        help="profile the program compiled with jaxprm.FAST_COMPILE",
    )


def dump_optimised_program(dump: Path, module: str) -> None:
    """Has XLA write the optimised HLO of `module` as text under `dump`
    (call before JAX starts)."""
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "")
        + f" --xla_dump_to={dump} --xla_dump_hlo_as_text"
        + f" --xla_dump_hlo_module_re=.*{module}.*"
    )


def reference_run(args):
    """A function of a call number: the reference problem's plan_batch
    (or, with args.replan, replan_batch after the local change) at
    args.batch, as `experiments/ab_compare.py` times it."""
    import jaxprm

    sys.path.insert(0, str(HERE))
    import ab_compare

    options = argparse.Namespace(
        nodes=1000,
        smoothing=args.smoothing,
        chunk=None,
        recheck=None,
        batch=args.batch,
        method="astar-prm",
        path_capacity=128,
        fast_compile=args.fast_compile,
    )
    if args.replan:
        return ab_compare.replanner_for(jaxprm, options)
    return ab_compare.planner_for(jaxprm, options)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_problem_options(parser)
    parser.add_argument("--calls", type=int, default=3)
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    module = "replan_vmapped" if args.replan else "plan_vmapped"
    with tempfile.TemporaryDirectory() as tmp:
        dump, trace = Path(tmp, "dump"), Path(tmp, "trace")
        dump_optimised_program(dump, module)
        import jax

        run = reference_run(args)
        for i in range(2):  # compile, then one warm call
            jax.block_until_ready(run(i))
        t0 = time.perf_counter()
        with jax.profiler.trace(str(trace)):
            for i in range(args.calls):
                jax.block_until_ready(run(10 + i))
        wall = time.perf_counter() - t0
        hlo = next(dump.glob(f"*{module}.cpu_after_optimizations.txt"))
        stacks = stack_tables(hlo.read_text())
        times = kernel_times(trace)
    per_plan = 1e-3 / (args.calls * args.batch)  # us -> ms per plan
    by_function, by_line = collections.Counter(), collections.Counter()
    total = 0.0
    for name, us in times:
        if name.startswith(_CONTAINERS) or name not in stacks:
            continue
        total += us
        if stacks[name]:
            file, function, line = stacks[name][-1]
            by_function[f"{file}:{function}"] += us
            by_line[f"{file}:{line} {function}"] += us
    what = "replan_batch" if args.replan else "plan_batch"
    print(
        f"{what}, batch {args.batch}, smoothing {args.smoothing!r}: "
        f"{1e3 * wall / (args.calls * args.batch):.2f} ms per plan under the "
        f"profiler (wall), kernels {total * per_plan:.2f} ms per plan summed"
    )
    for title, table in (
        ("function", by_function),
        ("line", by_line),
    ):
        print(f"\n| {title} | ms per plan | share |")
        print("|---|---|---|")
        for key, us in table.most_common(args.top):
            print(f"| {key} | {us * per_plan:.3f} | {us / total:.1%} |")


if __name__ == "__main__":
    main()
