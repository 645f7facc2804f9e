"""Per-step cost of the batched Newmark engine on a random SPD 225-DOF system.

Size of the paper's train–bridge model: 11 vehicles × 15 DOFs + 60 modes. For
1, 100 and 2000 complex columns it prints the per-step time of

* factorisation: explicit inverse of A = M + γΔtC + βΔt²K (numpy LAPACK),
* G build: G = A⁻¹·[B, −C, −K] (and the output/checksum rows), once per change of A,
* fused product: a = G·[P; ṽ; ũ] with outputs, i.e. the solve and the mat-vecs of a step,
* predictor updates: ṽ += Δt·a, ũ += Δt·ṽ (element-wise, by row chunks),

with the GFLOP/s achieved (also in single precision; best of many repeats), then
a conventional step (the mat-vecs ``B·P − C·ṽ − K·ũ``, then an LU solve of
those right-hand sides; the triangular solves are what the fused product
avoids) for comparison, and the median step interval of whole ``newmark`` runs for a
time-invariant and a time-varying system. The machine is shared: under
contention a multi-threaded BLAS call can lose a whole scheduler time slice,
so compare numbers from quiet runs only (the load average is printed).

Run: ``python bench/bench_engine.py`` (about 15 s on 2 cores).
"""

from __future__ import annotations

import os
import time

import numpy as np

from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import CallbackSystem, ConstantSystem, FactoredLoad, OutputMatrices
from tbsym.solve.engine.newmark_kernels import advance_predictors as _advance_predictors  # kernels, timed alone
from tbsym.solve.engine.newmark_kernels import chunk_scratch as _scratch, explicit_inverse as _inverse, gemm as _gemm

N_DOF = 225  # 11 vehicles × 15 + 60 modes
N_LOAD = 16  # load components (e.g. 8 foundations × 2 directions)
N_OUT = 8
DT = 0.005


def best_time(function, repeats: int) -> float:
    """Best of ``repeats`` wall times (s): the least disturbed by other processes."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def random_system(rng):
    # DOF order: arbitrary (random SPD matrices).
    root = rng.standard_normal((N_DOF, N_DOF)) / np.sqrt(N_DOF)
    M = np.eye(N_DOF) + 0.1 * root @ root.T
    K = 1e4 * (root @ root.T) + 1e2 * np.eye(N_DOF)
    C = 0.01 * K + 0.1 * M
    B = rng.standard_normal((N_DOF, N_LOAD))
    return M, C, K, B


def kernel_breakdown(rng, M, C, K, B):
    n, m = N_DOF, N_LOAD
    A = M + 0.5 * DT * C + 0.25 * DT * DT * K
    t_factor = best_time(lambda: _inverse(A, 0.0), 40)
    inverse = _inverse(A, 0.0)
    rhs = np.hstack([B, -C, -K])
    G_all = np.empty((n + N_OUT + 1, m + 2 * n))
    t_build = best_time(lambda: _gemm(inverse, rhs, G_all[:n]), 40)
    t_factor_lu = best_time(lambda: np.linalg.solve(A, np.zeros((n, 1))), 40)
    flops_factor = 2.0 * float(n) ** 3  # LU 2n³/3 + triangular solves with n columns 4n³/3
    flops_build = 2.0 * n * n * (m + 2 * n)
    print(f"\nfactorisation (inverse of A): {t_factor * 1e3:7.3f} ms   {flops_factor / t_factor / 1e9:6.1f} GFLOP/s")
    print(f"G build A⁻¹[B, −C, −K]:       {t_build * 1e3:7.3f} ms   {flops_build / t_build / 1e9:6.1f} GFLOP/s")
    print(f"\n{'complex cols':>12} {'fused product':>22} {'same, single':>22} {'predictor update':>17}"
          f" {'conventional: matvec + LU solve':>33}")
    for ncols in (1, 100, 2000):
        ncr = 2 * ncols
        X = rng.standard_normal((m + 2 * n, ncr))
        Z = np.empty((n + N_OUT + 1, ncr))
        t_fused = best_time(lambda: _gemm(G_all, X, Z), 30 if ncols < 2000 else 15)
        G_single, X_single, Z_single = (x.astype(np.float32) for x in (G_all, X, Z))
        t_single = best_time(lambda: _gemm(G_single, X_single, Z_single), 30 if ncols < 2000 else 15)
        flops_fused = 2.0 * (n + N_OUT + 1) * (m + 2 * n) * ncr
        U, V, a = X[m + n :], X[m : m + n], Z[:n]

        scratch = _scratch(n, ncr, np.float64)
        t_axpy = best_time(lambda: _advance_predictors(a, V, U, DT, 0.0, scratch), 30)
        W = np.hstack([B, -C, -K])
        F = np.empty((n, ncr))
        t_matvec = best_time(lambda: _gemm(W, X, F), 10 if ncols < 2000 else 5)  # F − C·ṽ − K·ũ
        t_solve = best_time(lambda: np.linalg.solve(A, F), 10 if ncols < 2000 else 3) - t_factor_lu
        print(
            f"{ncols:>12} {t_fused * 1e3:9.3f} ms {flops_fused / t_fused / 1e9:6.1f} GF/s"
            f" {t_single * 1e3:9.3f} ms {flops_fused / t_single / 1e9:6.1f} GF/s"
            f" {t_axpy * 1e3:12.3f} ms {t_matvec * 1e3:11.3f} + {t_solve * 1e3:8.3f} ms"
        )


def engine_steps(rng, M, C, K, B):
    n_steps = 60
    t = np.arange(n_steps + 1) * DT
    outputs = OutputMatrices(u_rows=rng.standard_normal((N_OUT, N_DOF)), a_rows=rng.standard_normal((N_OUT, N_DOF)))
    print(f"\nwhole newmark steps ({n_steps} steps, {N_OUT} outputs, FactoredLoad with m = {N_LOAD}), ms per step:")
    print(f"{'':>12} {'time-invariant':^33} {'time-varying (every step)':^33}")
    print(f"{'complex cols':>12} {'double ms':>9} {'GF/s':>6} {'single ms':>9} {'GF/s':>6}"
          f" {'double ms':>9} {'GF/s':>6} {'single ms':>9} {'GF/s':>6}")
    for ncols in (1, 100, 2000):
        amplitudes = rng.standard_normal((N_LOAD, ncols)) + 1j * rng.standard_normal((N_LOAD, ncols))
        omega = np.linspace(0.5, 100.0, ncols)

        def loads(time_now):
            return FactoredLoad(B, amplitudes * np.exp(1j * omega * time_now))

        def matrices(time_now):
            # A coupling block that changes every step, as when wheels move along the deck.
            K_now = K.copy()
            K_now[:165, 165:] += 10.0 * np.sin(time_now)
            K_now[165:, :165] += 10.0 * np.sin(time_now)
            return M, C, K_now

        per_step = []
        for system, precision in (
            (ConstantSystem(M, C, K, loads=loads), "double"),
            (ConstantSystem(M, C, K, loads=loads), "single"),
            (CallbackSystem(matrices, loads, n_dof=N_DOF), "double"),
            (CallbackSystem(matrices, loads, n_dof=N_DOF), "single"),
        ):
            stamps = []
            newmark(system, t, outputs=outputs, precision=precision,
                    observe_outputs=lambda step, time_now, y: stamps.append(time.perf_counter()))
            # Median step interval (from step 2 on): robust to other processes on the 2 cores.
            per_step.append(float(np.median(np.diff(stamps[1:]))))
        n, m = N_DOF, N_LOAD
        product = 2.0 * (n + N_OUT + 1) * (m + 2 * n) * 2 * ncols
        varying = 2.0 * float(n) ** 3 + 2.0 * n * n * (m + 2 * n) + product
        print(
            f"{ncols:>12} {per_step[0] * 1e3:9.3f} {product / per_step[0] / 1e9:6.1f}"
            f" {per_step[1] * 1e3:9.3f} {product / per_step[1] / 1e9:6.1f}"
            f" {per_step[2] * 1e3:9.3f} {varying / per_step[2] / 1e9:6.1f}"
            f" {per_step[3] * 1e3:9.3f} {varying / per_step[3] / 1e9:6.1f}"
        )


def machine_rates(rng):
    """Large square gemm rates (GFLOP/s): the ceiling the kernels above are compared with."""
    rates = {}
    for dtype, flops_per in ((np.float64, 2.0), (np.float32, 2.0), (np.complex128, 8.0)):
        a = rng.standard_normal((1500, 1500)).astype(dtype)
        b = rng.standard_normal((1500, 1500)).astype(dtype)
        rates[np.dtype(dtype).name] = flops_per * 1500**3 / best_time(lambda: a @ b, 3) / 1e9
    print("large gemm rates: " + ", ".join(f"{name} {rate:.0f} GFLOP/s" for name, rate in rates.items()))


def main():
    print(f"batched Newmark engine, n_dof = {N_DOF}, m = {N_LOAD}, {N_OUT} outputs; "
          f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs")
    rng = np.random.default_rng(0)
    M, C, K, B = random_system(rng)
    machine_rates(rng)
    kernel_breakdown(rng, M, C, K, B)
    engine_steps(rng, M, C, K, B)


if __name__ == "__main__":
    main()
