"""Monte Carlo against PEM on the full default case (Sect. 6.1), in one process: wall times and ratio.

Prints

* the PEM run (``runner.run_pem_case``): wall time and column count;
* the Monte Carlo run with ``--samples`` samples (default 500; target < 60 s): wall time, the
  split into planning (model, steady-start gains), sample generation and integration, the ratio
  to PEM, and the curve difference ``max_t |SD_MC − SD_PEM| / max_t SD_PEM`` of every output;
* the sample count MC needs to match PEM's accuracy: PEM's SDs are converged to about 1 % in the
  frequency grid (the grid-convergence criterion of the PEM runs), so MC matches it when the 95 %
  chi-square band of its SD is ±1 % (pointwise, N ≈ 19 200); and when its curve difference, which
  shrinks as 1/√N from the value measured here, is 1 % — with the wall time that would take,
  extrapolated from the measured per-sample cost.

``--measure-interpolation`` (or ``--only-interpolation``, that alone) also measures what the
four-point cubic interpolation of the earthquake samples at the wave-passage lags costs in
accuracy, against exact lagged evaluation (``GroundMotion.sample`` at the foundations themselves):
at the inputs (RMS and maximum error over the record) and at the outputs (the SD curves of 32
samples through the full model, earthquake alone on rigid ground off the bridge, so that only
foundations move), with the Δt of the default case.

Run: ``python bench/bench_montecarlo.py`` (about two minutes on a quiet machine); ``--skip-pem``
for MC alone. The machine is shared: the load average and OPENBLAS_NUM_THREADS are printed. With
other jobs running, two-threaded OpenBLAS loses scheduler slices on every small product (per-step
times vary 3–20×); ``OPENBLAS_NUM_THREADS=1`` gives steady numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
import warnings

import numpy as np

from tbsym.solve.methods import montecarlo as mc
from tbsym.solve.methods import montecarlo_chunks as chunks
from tbsym.solve.methods import montecarlo_tasks as tasks
from tbsym.solve.methods.montecarlo_statistics import samples_for_half_width
from tbsym.solve.excitation.inputs import GroundInput
from tbsym.solve.config.case import load_case
from tbsym.solve.methods.runner import run_pem_case

OUTPUTS_SHOWN = (
    "locomotive.lateral_acceleration",
    "locomotive.vertical_acceleration",
    "bridge_midpoint.lateral_displacement",
    "bridge_midpoint.vertical_displacement",
)


def curve_difference(sd_a: np.ndarray, sd_b: np.ndarray) -> np.ndarray:
    """``max_t |a − b| / max_t b`` per row (the reading of docs/paper.md §1)."""
    return np.max(np.abs(sd_a - sd_b), axis=-1) / np.max(sd_b, axis=-1)


class ExactFoundations(GroundInput):
    """Earthquake samples evaluated exactly at the foundations' own lags on the time grid (for the
    interpolation measurement; only valid while nothing else reads the ground: rigid ground)."""

    def __init__(self, t, samples, lags, width):
        self.t0, self.dt = float(t[0]), float(t[1] - t[0])
        self.lags = np.asarray(lags)
        self.n_columns = width
        self.histories = []
        for q in ("displacement", "velocity", "acceleration"):
            values = samples[q]  # (count, N, 2, nt)
            padded = np.zeros((values.shape[3], values.shape[1], 2, width))
            padded[..., : values.shape[0]] = values.transpose(3, 1, 2, 0)
            self.histories.append(padded)

    def foundation_motion(self, t):
        step = int(round((t - self.t0) / self.dt))
        return tuple(h[step] for h in self.histories)

    def beyond_motion(self, t, x):
        raise ValueError("ExactFoundations only knows the foundations (rigid ground)")


def measure_interpolation(case, seed: int) -> None:
    print("\ncubic interpolation of the lag-0 earthquake history at the wave-passage lags")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dt = float(np.diff(chunks.plan_case(case).time[:2])[0])  # the Δt of the case with both sources
        rigid = dataclasses.replace(case, ground="rigid", sources=("earthquake",), duration=8.0, dt=dt)
        plan = chunks.plan_case(rigid)
    t, count, width = plan.time, 32, 64
    bridge = plan.model.bridge
    lags = rigid.earthquake.lags(bridge.foundation_x)
    cubic = chunks.chunk_inputs(plan, seed, 0, count, width)
    exact_samples = rigid.earthquake.sample(t, bridge.foundation_x, count, seed)
    interpolated = [np.array([q[:, :, :count] for q in cubic.input_sets[0].at_lags(time, lags)])
                    for time in t]  # per step: (3, N, 2, count)
    interpolated = np.array(interpolated)  # (nt, 3, N, 2, count)
    print(f"  Δt = {t[1] - t[0]:.5g} s, top of the band 80 rad/s: ωΔt = {80 * (t[1] - t[0]):.3f}; "
          f"lags {', '.join(f'{x:.4g}' for x in lags)} s")
    for index, q in enumerate(("displacement", "velocity", "acceleration")):
        exact = exact_samples[q].transpose(3, 1, 2, 0)  # (nt, N, 2, count)
        error = interpolated[:, index] - exact
        rms = math.sqrt(np.mean(exact**2))
        print(f"  {q:>12}: RMS error {math.sqrt(np.mean(error**2)) / rms:.2e}, "
              f"max error {np.abs(error).max() / rms:.2e} (of the RMS value)")
    exact_inputs = chunks.ChunkInputs([ExactFoundations(t, exact_samples, lags, width)], cubic.u0, cubic.v0,
                                      cubic.columns, count)
    y_cubic = chunks.run_chunk(plan, cubic)[0]["earthquake"]
    y_exact = chunks.run_chunk(plan, exact_inputs)[0]["earthquake"]
    sd_cubic = np.sqrt(np.mean(y_cubic**2, axis=0))
    sd_exact = np.sqrt(np.mean(y_exact**2, axis=0))
    difference = curve_difference(sd_cubic, sd_exact)
    print(f"  outputs, {count} samples through the full model (same samples): max_t |ΔSD| / max_t SD")
    for name, value in zip((o.name for o in plan.model.outputs), difference):
        print(f"    {name:<40} {value:.2e}")


def step_reporter(label: str, every: float = 60.0):
    """Engine progress on stderr every ``every`` s: a long run under load shows it is alive."""
    start = time.perf_counter()
    last = [start]

    def progress(step: int, n_steps: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= every:
            last[0] = now
            print(f"  {label}: step {step + 1}/{n_steps}, {now - start:.0f} s, load {os.getloadavg()[0]:.1f}",
                  file=sys.stderr, flush=True)

    return progress


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--skip-pem", action="store_true")
    parser.add_argument("--measure-interpolation", action="store_true")
    parser.add_argument("--only-interpolation", action="store_true", help="the interpolation measurement alone")
    args = parser.parse_args()
    if args.only_interpolation:
        measure_interpolation(load_case(), args.seed)
        return

    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    case = load_case()
    pem = None
    if not args.skip_pem:
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pem = run_pem_case(case, progress=step_reporter("PEM"))
        pem_wall = time.perf_counter() - start
        print(f"PEM: {pem.attrs['n_columns']} complex columns, {pem.attrs['n_steps']} steps: {pem_wall:.1f} s")

    start = time.perf_counter()
    plan = chunks.plan_case(case)
    planned = time.perf_counter()
    chunk, width = chunks.chunk_plan(plan, args.samples)
    generation = [0.0]
    original = tasks.chunk_inputs  # a chunk task looks it up in tbsym.solve.methods.montecarlo_tasks, patched there

    def timed_inputs(*a, **k):
        begin = time.perf_counter()
        result = original(*a, **k)
        generation[0] += time.perf_counter() - begin
        return result

    tasks.chunk_inputs = timed_inputs
    try:
        response = mc.run_mc_case(case, args.samples, args.seed, plan=plan, progress=step_reporter("MC"))
    finally:
        tasks.chunk_inputs = original
    end = time.perf_counter()
    mc_wall = end - start
    print(f"MC:  {args.samples} samples ({response.attrs['n_chunks']} chunk(s) of {chunk}, run width {width}), "
          f"{response.attrs['n_steps']} steps: {mc_wall:.1f} s = plan {planned - start:.1f} s "
          f"+ samples {generation[0]:.1f} s + integration and statistics {end - planned - generation[0]:.1f} s "
          f"(target < 60 s for 500)")
    per_sample = (mc_wall - (planned - start)) / args.samples
    if pem is not None:
        print(f"ratio MC/PEM wall time: {mc_wall / pem_wall:.3f}")
        sd_mc, sd_pem = np.sqrt(response.all_variances()), np.sqrt(pem.all_variances())
        difference = curve_difference(sd_mc, sd_pem)  # (source, output)
        print(f"curve difference max_t |SD_MC − SD_PEM| / max_t SD_PEM, {args.samples} samples "
              f"(sources: {', '.join(response.source_names)}):")
        for index, name in enumerate(response.outputs):
            print(f"  {name:<40} " + "  ".join(f"{100 * d:6.2f} %" for d in difference[:, index]))
        shown = [response.outputs.index(n) for n in OUTPUTS_SHOWN if n in response.outputs]
        worst = float(difference[-1, shown].max())
        n_curve = math.ceil(args.samples * (worst / 0.01) ** 2)
    n_band = samples_for_half_width(0.01)
    print("\nsamples for MC to match PEM's ~1 % (grid convergence of the PEM SDs):")
    print(f"  95 % chi-square band of the SD within ±1 % at every time: N = {n_band} "
          f"(≈ {n_band * per_sample / 60:.0f} min at the measured {per_sample:.3f} s per sample"
          + (f", {n_band * per_sample / pem_wall:.0f}× PEM)" if pem is not None else ")"))
    if pem is not None:
        print(f"  curve difference of the combined SDs of {', '.join(OUTPUTS_SHOWN)} at 1 % "
              f"(1/√N from the worst, {100 * worst:.2f} %, measured here): N ≈ {n_curve} "
              f"(≈ {n_curve * per_sample / 60:.0f} min, {n_curve * per_sample / pem_wall:.0f}× PEM)")
    if args.measure_interpolation:
        measure_interpolation(case, args.seed)


if __name__ == "__main__":
    main()
