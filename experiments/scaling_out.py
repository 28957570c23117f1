"""The same sweep on 1, 2 and 4 emulated CPU devices and on 2 processes.

Each run is a fresh interpreter (`XLA_FLAGS=--xla_force_host_platform_
device_count=D` fixes the device count at start-up). The sweep is the
reference problem on the warehouse map (A*-PRM, N and k as given, R seeds
in one chunk); the figure per run is the median over rows of the amortised
time per plan of the timed chunks (compile excluded), and every run's rows
are compared with those of the one-device run (inputs and metrics, bit for
bit). Writes `experiments/results/scaling_out.md`.

Usage (from the repository root)::

    python experiments/scaling_out.py            # N=1000, 64 seeds
    python experiments/scaling_out.py --seeds 8 --nodes 300 \\
        --out experiments/results/quick   # a quick check
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from jaxprm.sweep import KEY_COLUMN, RUN_COLUMNS  # noqa: E402


def _env(devices: int) -> dict[str, str]:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _sweep_cmd(args, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "jaxprm", "sweep",
        "--map", str(ROOT / "maps/warehouse.yaml"),
        "--methods", "astar-prm",
        "--nodes", str(args.nodes),
        "--k", str(args.k),
        "--seeds", str(args.seeds),
        "--chunk-size", str(args.seeds),
        "--option", f"smoothing={args.smoothing}",
        "--no-progress", "--no-paths",
        "--out", str(out),
    ]  # fmt: skip


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as f:
        return {r[KEY_COLUMN]: r for r in csv.DictReader(f)}


def _same(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for key, row in a.items():
        other = b[key]
        for col, value in row.items():
            if col not in RUN_COLUMNS and value != other[col]:
                return False
    return True


def _median(values: list[float]) -> float:
    values = sorted(values)
    mid = len(values) // 2
    if len(values) % 2:
        return values[mid]
    return 0.5 * (values[mid - 1] + values[mid])


def _time_per_plan(rows: dict) -> float:
    return _median([float(r["time_per_plan_s"]) for r in rows.values()])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nodes", type=int, default=1000)
    p.add_argument("--k", type=int, default=10)
    p.add_argument("--seeds", type=int, default=64)
    p.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--smoothing", default="gradient")
    p.add_argument("--work", default="/tmp/jaxprm-scaling-out")
    p.add_argument("--out", default=str(ROOT / "experiments/results"))
    args = p.parse_args(argv)
    work = Path(args.work)
    runs = []
    reference = None
    for devices in args.devices:
        out = work / f"devices-{devices}-{time.time_ns()}"
        t0 = time.perf_counter()
        if subprocess.run(_sweep_cmd(args, out), env=_env(devices)).returncode:
            raise SystemExit(f"the sweep on {devices} device(s) failed")
        wall = time.perf_counter() - t0
        rows = _rows(out / "results.csv")
        reference = reference or rows
        runs.append(
            (
                f"1 process, {devices} device(s)",
                wall,
                rows,
                _same(rows, reference),
            )
        )
        print(runs[-1][0], f"{_time_per_plan(rows) * 1e3:.2f} ms/plan")
    # Two processes of one device each, on loopback.
    out = work / f"processes-2-{time.time_ns()}"
    port = _free_port()
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(
            [
                *_sweep_cmd(args, out),
                "--distributed",
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
            ],  # fmt: skip
            env=_env(1),
        )
        for i in range(2)
    ]
    if any(proc.wait() != 0 for proc in procs):
        raise SystemExit("a distributed sweep process failed")
    subprocess.run(
        [sys.executable, "-m", "jaxprm", "report", str(out)],
        env=_env(1),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    rows = _rows(out / "merged.csv")
    shard_rows = [
        _rows(out / f"process-{i}-of-2/results.csv") for i in range(2)
    ]
    # The processes run side by side: a plan costs the slower one's chunk.
    per_plan = max(
        _median([float(r["chunk_wall_s"]) for r in s.values()])
        for s in shard_rows
    ) / len(rows)
    runs.append(
        ("2 processes, 1 device each", wall, rows, _same(rows, reference))
    )
    machine = f"{os.cpu_count()}-core CPU ({platform.machine()})"
    header = (
        f"# Scaling out: one sweep over devices and processes\n\n"
        f"`python experiments/scaling_out.py --nodes {args.nodes} --k "
        f"{args.k} --seeds {args.seeds} --smoothing {args.smoothing}` on a "
        f"{machine}, shared machine. Warehouse reference problem, A*-PRM, "
        f"{args.seeds} plans in one chunk. ms/plan: amortised run time of "
        "the chunk (compile apart); wall: the whole command, with start-up "
        "and compile. Rows are compared bit for bit in every input, path "
        "and metric column (run columns such as timings apart).\n\n"
        "| run | ms/plan | wall s | rows identical to 1 device |\n"
        "|---|---|---|---|\n"
    )
    lines = []
    for name, wall, rows, same in runs:
        ms = (
            per_plan if name.startswith("2 processes") else _time_per_plan(rows)
        )
        lines.append(
            f"| {name} | {ms * 1e3:.2f} | {wall:.1f} | "
            f"{'yes' if same else 'NO'} ({len(rows)} rows) |"
        )
    text = header + "\n".join(lines) + "\n"
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scaling_out.md").write_text(text)
    print(text)
    return 0 if all(same for *_, same in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
