"""Benchmark: wall time of a sweep on a Dask LocalCluster with 1 and with 2 worker processes
(one thread each), the speed-up, and the serial in-process run for reference.

Default sweep: a medium case (3 vehicles, 12 modes, 3 s, the paper's bands on a coarse grid)
at four apparent wave velocities, so that each case takes seconds on a quiet machine. ``--sweep NAME``
times a shipped or user sweep instead (``wave_velocity`` and ``train_speed`` are the ones the
issue's 10-minute budget is about; each takes long). Every timing starts from an empty output
directory and includes starting the cluster. The machine is shared: the load average is printed,
and a speed-up measured under load says little.

``--values N`` keeps the first N values of every axis of that sweep: full cases, fewer of them,
for the 1-vs-2-worker speed-up without an hour of benchmarking.

Run: ``python bench/bench_sweep.py [--sweep NAME|PATH] [--values N] [--keep DIR] [--skip-serial]``.
Prints wall times; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from tbsym.solve.io.files import read_toml
from tbsym.solve.study.sweep import run_sweep
from tbsym.solve.study.sweep_spec import SWEEPS_DIR, load_sweep, sweep_from_dict

MEDIUM_BASE = {
    "case": {"name": "bench"},
    "bridge": {"n_modes": 12},
    "train": {"vehicles": ["locomotive", "coach", "locomotive"], "speed_kmh": 180.0, "lead_in": 10.0},
    "excitation": {"earthquake": {"coherence": 0.6}},
    "analysis": {"duration": 3.0},
    "grid": {"n_base": 12, "points_per_halfwidth": 0.5},
}


def medium_sweep():
    return sweep_from_dict(
        {"name": "bench", "base": MEDIUM_BASE,
         "axes": {"excitation.earthquake.apparent_velocity": [600.0, 1200.0, 1800.0, "inf"]}},
        "bench_sweep.py",
    )


def first_values(name_or_path: str, n: int):
    """The sweep with every axis cut to its first ``n`` values (same base, same cases otherwise)."""
    path = Path(name_or_path)
    if not path.is_file():
        path = SWEEPS_DIR / f"{name_or_path}.toml"
    _, data = read_toml(path, "sweep")
    data["axes"] = {key: values[:n] for key, values in data["axes"].items()}
    return sweep_from_dict(data, str(path), path.parent)


def timed(sweep, out: Path, **options) -> tuple[float, float]:
    """(wall time of the sweep, sum of the cases' own run times), s."""
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    run = run_sweep(sweep, out, figures=False, **options)
    wall = time.perf_counter() - start
    return wall, sum(outcome.wall_time_s for outcome in run.outcomes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", default=None, help="sweep name or file (default: the medium 4-case sweep)")
    parser.add_argument("--values", type=int, default=None, metavar="N",
                        help="keep the first N values of every axis of --sweep")
    parser.add_argument("--keep", default=None, metavar="DIR", help="keep the outputs under DIR")
    parser.add_argument("--skip-serial", action="store_true", help="do not time the serial in-process run")
    args = parser.parse_args()

    if args.sweep is None:
        sweep = medium_sweep()
    elif args.values is not None:
        sweep = first_values(args.sweep, args.values)
    else:
        sweep = load_sweep(args.sweep)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    print(f"sweep {sweep.name}: {len(sweep.cases)} cases; {os.cpu_count()} CPUs; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results = {}
    for workers in (1, 2):
        wall, busy = timed(sweep, root / f"workers{workers}", workers=workers)
        results[workers] = wall
        print(f"LocalCluster, {workers} worker(s): {wall:8.2f} s wall, {busy:8.2f} s in the cases "
              f"({wall / len(sweep.cases):.2f} s per case)")
    print(f"speed-up 2 workers vs 1: {results[1] / results[2]:.2f}x")
    if not args.skip_serial:
        wall, busy = timed(sweep, root / "serial", serial=True)
        print(f"serial, in-process:       {wall:8.2f} s wall, {busy:8.2f} s in the cases "
              "(multi-threaded BLAS, unlike the single-threaded workers)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
