"""PEM on the full default case (Sect. 6.1: 11 vehicles, 60 modes, both sources, default grids).

Prints the wall time, peak memory, the columns per step, the floating-point work per step of the
engine's fused product and the fraction of the machine's dense rate it achieves, and the same case
done the paper's way — one Newmark run per frequency and pseudo excitation — timed on a subset of
frequencies and extrapolated. With ``--convergence`` it also runs a grid with twice the node
density and prints the relative change of every output's max SD (the 1 % grid-convergence check
on the full case).

    python bench/bench_pem.py [--convergence] [--paper-subset 4]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from tbsym.solve.methods.analysis import pem
from tbsym.solve.config.case import case_from_dict, load_case
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.solve.methods.runner import build_model, frequency_grids, psd_times, run_pem_case, time_axis

MACHINE_RATE = 200e9  # FLOP/s, dense complex products on this 2-core machine (issue 6)


def paper_way(case, n_subset: int) -> tuple[float, int]:
    """Seconds for all columns of the case run one frequency at a time, extrapolated from
    ``n_subset`` frequencies of each source; and the number of runs that would take."""
    model = build_model(case)
    grids = frequency_grids(model)
    t = time_axis(model, max(g.omega[-1] for g in grids.values()))
    total_runs = 0
    seconds = 0.0
    for source, grid in zip(model.sources, grids.values()):
        pick = np.linspace(0, grid.size - 1, n_subset).astype(int)
        elapsed = 0.0
        for k in pick:
            single = FrequencyGrid(grid.omega[k : k + 1], grid.weights[k : k + 1])
            start = time.perf_counter()
            pem(model.system, [source], [single], model.outputs, t, psd_times(case, t)[:1])
            elapsed += time.perf_counter() - start
        seconds += elapsed / n_subset * grid.size
        total_runs += grid.size
    return seconds, total_runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--convergence", action="store_true", help="also run a grid twice as dense")
    parser.add_argument("--paper-subset", type=int, default=3, help="frequencies per source timed the paper's way")
    args = parser.parse_args()

    case = load_case()
    start = time.perf_counter()
    response = run_pem_case(case)
    wall = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    n_cols = response.attrs["n_columns"]
    n_steps = response.attrs["n_steps"]
    model = build_model(case)
    n = model.system.n_dof
    n_out = len(model.outputs)
    # fused product per step: (n + n_out + 1) × (3n) times 2·n_cols real columns, 2 flops per MAC
    flops_step = 2.0 * (n + n_out + 1) * (3 * n) * (2 * n_cols)
    print(f"full default case: {n_steps} steps, {n_cols} complex columns per step, {n} DOFs")
    print("  frequencies: " + ", ".join(f"{k[len('n_frequencies_'):]} {v}" for k, v in response.attrs.items()
                                       if k.startswith("n_frequencies_")))
    print(f"  wall time {wall:.1f} s, {wall / n_steps * 1e3:.2f} ms per step, peak memory {peak_mb:.0f} MB")
    print(f"  engine product {flops_step / 1e9:.2f} GFLOP per step; at the wall time per step that is "
          f"{flops_step / (wall / n_steps) / 1e9:.0f} GFLOP/s = {flops_step / (wall / n_steps) / MACHINE_RATE:.0%} "
          f"of {MACHINE_RATE / 1e9:.0f} GFLOP/s")
    print("  paper: 48.7 CPU min on a Pentium D 3.2 GHz")

    paper_seconds, runs = paper_way(case, args.paper_subset)
    print(f"paper's way (one Newmark run per frequency, {runs} runs, extrapolated from "
          f"{args.paper_subset} per source): {paper_seconds:.0f} s; batched is {paper_seconds / wall:.1f}x faster")

    if args.convergence:
        import tomllib

        data = tomllib.loads(case.text)
        grid = data.get("grid", {})
        data["grid"] = {"n_base": 2 * grid.get("n_base", case.n_base),
                        "points_per_halfwidth": 2 * grid.get("points_per_halfwidth", case.points_per_halfwidth)}
        fine = run_pem_case(case_from_dict(data, "fine grid"))
        print(f"grid convergence (default vs {fine.attrs['n_columns']} columns), max SD per output:")
        for s, source in enumerate(response.sources):
            for o, name in enumerate(response.outputs):
                a = np.sqrt(response.variance[s, o]).max()
                b = np.sqrt(fine.variance[s, o]).max()
                print(f"  {source:>12} {name:<40} {a:.5g} vs {b:.5g}: {abs(a / b - 1):.2%}")


if __name__ == "__main__":
    main()
