"""Batched Newmark integration of linear, possibly time-varying systems.

The systems are ``M(t)·ü + C(t)·u̇ + K(t)·u = F(t)`` with dense real matrices of
size ``n_dof × n_dof`` and ``ncols`` right-hand-side columns, real or complex,
integrated together: every random-vibration analysis of tbsym (pseudo
excitations, Monte Carlo samples) is a block of load columns fed to
:func:`newmark`.

Algorithm (acceleration form, valid for time-varying matrices)
--------------------------------------------------------------
With the predictors ``ũ = u_n + Δt·v_n + (½ − β)Δt²·a_n`` and
``ṽ = v_n + (1 − γ)Δt·a_n``, equilibrium at ``t_{n+1}`` gives

    A·a_{n+1} = F_{n+1} − C·ṽ − K·ũ,      A = M + γΔt·C + βΔt²·K   (at t_{n+1})

and ``u_{n+1} = ũ + βΔt²·a_{n+1}``, ``v_{n+1} = ṽ + γΔt·a_{n+1}``.

Stability: unconditional for 2β ≥ γ ≥ ½; for γ ≥ ½, β < γ/2 only while Δt·ω_max ≤
:func:`~tbsym.solve.engine.newmark_stability.newmark_stability_limit` = 1/√(γ/2 − β); never for γ < ½.
The engine integrates what it is given; callers check Δt against the limit beforehand
(tbsym.solve.methods.runner), and a run that still blows up stops with
:class:`~tbsym.solve.engine.newmark_stability.NonFiniteStateError` (non-finite state, or ũ past the
displacement bound of :func:`~tbsym.solve.engine.newmark_stability.bounded_displacements`).

How the work per step is kept to one factorisation and one matrix product
--------------------------------------------------------------------------
* Loads are taken in factored form ``F = B·P``
  (:class:`~tbsym.solve.engine.linear_system.FactoredLoad`): a real pattern ``B`` (n_dof × m) and
  coefficients ``P`` (m × ncols). A plain load block is the special case ``B = I``.
* The state is kept as the stacked predictor block ``X = [P; ṽ; ũ]``. Per step
  (only when the matrices changed) the explicit inverse ``A⁻¹`` is formed and
  ``G = A⁻¹·[B, −C, −K]``, so that ``a_{n+1} = G·X`` is ONE dense product over
  all columns (BLAS gemm). Triangular solves with thousands of right-hand
  sides run about five times slower per flop than gemm with OpenBLAS (see
  the benchmark), which is why the inverse is explicit; ``A`` is dominated by
  ``M`` and well conditioned for any sensible Δt.
* Output rows ``H`` (``y = Cu·u + Cv·v + Ca·a + D·P``, see
  :class:`~tbsym.solve.engine.linear_system.OutputMatrices`) and one checksum row ``1ᵀG`` are appended
  to ``G``, so outputs and the non-finite check come out of the same product without forming
  ``u`` and ``v``.
* The predictors of the next step follow from the current ones:
  ``ṽ' = ṽ + Δt·a``, ``ũ' = ũ + Δt·ṽ' + (γ − ½)Δt²·a`` (the last term vanishes
  for the default γ = ½): one element-wise pass over ``ṽ`` and ``ũ``, by row
  chunks so that temporaries stay in cache.
* Complex columns with real matrices are integrated as pairs of real columns
  (the complex array viewed as float64, real and imaginary parts
  interleaved): the factorisation is never upcast to complex.
* If ``matrices(t)`` returns values equal to the previous step's (or the system
  declares ``time_invariant = True``), the inverse and ``G`` are reused.
* ``precision="single"`` runs the state and the product in float32 (twice the
  gemm rate); the inverse and ``G`` are still formed in float64.

Structure ("constant blocks + a time-varying coupling block"): one inverse per *change* of the
matrices (none while e.g. a train is still on rigid ground); with the default structure the parts
that nothing couples are batched and the vehicles on a bridge are eliminated onto it
(:mod:`~tbsym.solve.engine.decoupled_step`), so that a step costs the bridge's inverse and a
product of about half the dense one's operations; a system that offers its coupling as
projections (:mod:`~tbsym.solve.engine.projected_system`) has them eliminated with blocks formed
once per run (:mod:`~tbsym.solve.engine.projected_blocks`). A plain ``(n_dof, ncols)`` load
block costs a product with ``m = n`` (``3n`` instead of ``m + 2n`` columns in
``G``): return a :class:`~tbsym.solve.engine.linear_system.FactoredLoad` when the loads have few
components.

Thread pools: numpy and scipy each bundle their own OpenBLAS, each with its
own worker threads that keep spinning for a while after a call. Alternating
between the two pools every step makes them wait for each other, which costs
a scheduler time slice per switch on 2 cores (measured: 0.4 → 12 ms per step
with one 225×225 numpy product in a callback while the step used scipy's
BLAS). The step loop therefore uses numpy only (``np.matmul``,
``np.linalg.inv``, element-wise updates), the pool most callbacks use anyway;
avoid ``scipy.linalg`` calls inside per-step callbacks (``matrices``,
``loads``, observers).

Two threads (``prefetch``): what a step needs that depends on its time alone (loads, matrices,
output rows, their blocks, ``output_terms``) can be formed one step ahead in a second thread while
the product runs, BLAS then on one thread per caller (:mod:`~tbsym.solve.engine.prefetch`).

Units: time in s, loads in N (or N·m), displacements in m (or rad), and their
rates; any consistent set works.
"""

from __future__ import annotations

import math
from contextlib import closing, nullcontext
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.engine.decoupled_step import DecoupledStep
from tbsym.solve.engine.linear_system import LinearSystem, OutputMatrices, as_factored_load, checked_matrices
from tbsym.solve.engine.newmark_kernels import (COMPLEX_OF, advance_predictors, axpy, chunk_scratch, explicit_inverse, gemm,
                                         state_view)
from tbsym.solve.engine.newmark_stability import (BOUND_CHECK_INTERVAL, grown_past_bound, locate_non_finite,
                                           run_displacement_bound)
from tbsym.solve.engine.prefetch import prepared_steps, single_threaded_blas
from tbsym.solve.engine.projected_system import checked_projection
from tbsym.solve.engine.step_preparation import (StepPreparation, Unformed, load_coefficients, output_blocks_at,
                                                 pattern_of, real_columns, step_loads)

__all__ = ["NewmarkResult", "newmark", "validate_time_grid"]


@dataclass(frozen=True)
class NewmarkResult:
    """Final state (n_dof × ncols; m, m/s, m/s²) and counters of a run."""

    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    n_steps: int
    n_factorisations: int


def validate_time_grid(t_grid) -> tuple[np.ndarray, float]:
    """Return ``(t, dt)`` for a uniform, increasing, finite time grid (s), else InputError."""
    t = np.asarray(t_grid, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"t_grid shape {t.shape}: expected a 1-D array of at least 2 times (s)")
    if not np.all(np.isfinite(t)):
        raise InputError("t_grid contains NaN or inf: expected finite times (s)")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not (np.isfinite(dt) and dt > 0.0):
        raise InputError(f"t_grid time step dt = {dt!r} s: expected a finite number > 0")
    steps = np.diff(t)
    if np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise InputError(
            f"t_grid steps range from {steps.min():.6g} to {steps.max():.6g} s: expected a uniform step"
        )
    return t, float(dt)


def _initial_block(value, n_dof: int, ncols: int, name: str) -> np.ndarray:
    if value is None:
        return np.zeros((n_dof, ncols))
    block = np.asarray(value)
    if block.ndim == 1 and ncols == 1:
        block = block[:, None]
    if block.shape != (n_dof, ncols):
        raise InputError(f"{name} shape {block.shape}: expected ({n_dof}, {ncols}) to match the load columns")
    if not np.all(np.isfinite(block)):
        raise InputError(f"{name} contains NaN or inf; expected finite numbers")
    return block


def _observe(observe_outputs, output_terms, step: int, t_now: float, y: np.ndarray) -> None:
    """``observe_outputs`` at a step of the dense loop, with the terms of ``output_terms`` if given."""
    if output_terms is None:
        observe_outputs(step, t_now, y)
    else:
        observe_outputs(step, t_now, y, output_terms(step, t_now))


def _as_out(block: np.ndarray, work, is_complex: bool) -> np.ndarray:
    """A final state block of the run in float64 (complex128 for complex columns)."""
    block = np.ascontiguousarray(block)
    return block.view(COMPLEX_OF[work]).astype(np.complex128) if is_complex else block.astype(np.float64)


def newmark(
    system: LinearSystem,
    t_grid,
    u0=None,
    v0=None,
    observe: Callable | None = None,
    *,
    outputs: OutputMatrices | Callable[[float], OutputMatrices] | None = None,
    observe_outputs: Callable | None = None,
    output_terms: Callable | None = None,
    gamma: float = 0.5,
    beta: float = 0.25,
    precision: str = "double",
    displacement_bound=None,
    structure: str = "auto",
    prefetch: bool = False,
) -> NewmarkResult:
    """Integrate all load columns of ``system`` over the uniform ``t_grid`` (s).

    Parameters
    ----------
    system: a :class:`~tbsym.solve.engine.linear_system.LinearSystem`.
    t_grid: uniform increasing times (s); the loads and matrices are evaluated there.
    u0, v0: initial displacement (m) and velocity (m/s), (n_dof × ncols), real or
        complex; zero if None. The initial acceleration follows from
        equilibrium at ``t_grid[0]`` (M(t0) must be invertible).
    observe: ``observe(step, t, u, v, a)`` called at every step including step
        0 with read-only (n_dof × ncols) views valid only during the call (copy
        what you keep). Forming u and v costs two extra passes over the state;
        prefer ``outputs`` when only a few linear combinations are needed.
    outputs: :class:`~tbsym.solve.engine.linear_system.OutputMatrices`, or a callable
        ``t -> OutputMatrices`` for time-varying output rows; needed by ``observe_outputs``.
    observe_outputs: ``observe_outputs(step, t, y)`` with the read-only
        (n_out × ncols) output view, at every step including 0; with ``output_terms``,
        ``observe_outputs(step, t, y, terms)``.
    output_terms: ``output_terms(step, t)``, what the observer needs at a step besides the
        outputs that depends on t alone (its inputs' own terms, say), called in step order where
        the loads and matrices are (with ``prefetch``, ahead of the step and in the second
        thread); its result goes to ``observe_outputs``.
    gamma, beta: Newmark parameters (default: average acceleration, no
        numerical damping).
    precision: "double" (default) or "single": the state and the per-step
        product in float32 (complex64 views), about twice as fast for many
        columns. Factorisation and G are still formed in float64 and rounded
        once; relative rounding per step ~1e-7, ample for variances to 1e-4.
        Observers then receive float32/complex64 views.
    displacement_bound: a number or an (n_dof,) array (> 0, the units of u; a
        complex column counts by its real and imaginary parts): the run stops
        when a predicted displacement ũ exceeds it, checked every
        :data:`~tbsym.solve.engine.newmark_stability.BOUND_CHECK_INTERVAL` steps and at the last one.
        None: the bound of an enclosing
        :func:`~tbsym.solve.engine.newmark_stability.bounded_displacements`, if any.
    structure: "auto" (default) multiplies only the parts of the system that its matrices couple
        (:mod:`~tbsym.solve.engine.decoupled_step`) when the loads are a plain block and no
        ``observe`` asks for the full state, forming its blocks from ``system.projected_matrices(t)``
        where the system has that method (a
        :class:`~tbsym.solve.engine.projected_system.ProjectedCoupling` system,
        :mod:`~tbsym.solve.engine.projected_blocks`; it must describe the matrices of
        ``system.matrices(t)``); "dense" always forms the whole product from ``system.matrices(t)``
        (the reference the others are tested against).
    prefetch: on the "auto" structure, form each step's time-dependent part (loads, matrices,
        output rows, their blocks, ``output_terms``) one step ahead in a second thread while this
        one multiplies the state, with BLAS on one thread each
        (:mod:`~tbsym.solve.engine.prefetch`; :func:`~tbsym.solve.engine.prefetch.prefetch_pays`
        tells when it pays). The system's methods, ``outputs`` and ``output_terms`` are then
        called from that thread, in step order; ``observe_outputs`` from this one. The numbers
        are those of a run without it to rounding.

    Returns the final state and counters. Raises
    :class:`~tbsym.solve.engine.newmark_stability.NonFiniteStateError` naming the time and the DOF when
    the state becomes NaN or infinite or grows past the displacement bound, and InputError on
    malformed input.
    """
    t, dt = validate_time_grid(t_grid)
    gamma = float(gamma)
    beta = float(beta)
    if not (np.isfinite(gamma) and gamma > 0.0 and np.isfinite(beta) and beta > 0.0):
        raise InputError(f"Newmark gamma = {gamma!r}, beta = {beta!r}: expected finite numbers > 0")
    if precision not in ("double", "single"):
        raise InputError(f"precision = {precision!r}: expected 'double' or 'single'")
    if structure not in ("auto", "dense"):
        raise InputError(f"structure = {structure!r}: expected 'auto' or 'dense'")
    work = np.float32 if precision == "single" else np.float64
    if observe_outputs is not None and outputs is None:
        raise InputError("observe_outputs given without outputs: pass outputs=OutputMatrices(...)")
    n = int(system.n_dof)
    time_invariant = bool(getattr(system, "time_invariant", False))
    bound = run_displacement_bound(displacement_bound, n)
    # the cheap test (the extreme entries of ũ against the smallest bound) precedes the per-row one
    bound_floor = math.inf if bound is None else float(bound.min())

    initial_columns = next((np.shape(x)[1] if np.ndim(x) == 2 else 1 for x in (u0, v0) if x is not None), None)
    load = as_factored_load(system.loads(t[0]), n, t[0], initial_columns)
    pattern_is_identity = load.pattern is None
    m = n if pattern_is_identity else load.pattern.shape[1]
    ncols = load.coefficients.shape[1]
    is_complex = any(np.iscomplexobj(x) for x in (load.coefficients, u0, v0) if x is not None)
    ncr = 2 * ncols if is_complex else ncols  # real columns actually integrated
    if ncols == 0:
        raise InputError(f"loads at t = {t[0]:.6g} s have 0 columns: expected at least one load column")

    # DOF order of every (n × ·) block: the system's own DOF order.
    M, C, K = checked_matrices(system.matrices(t[0]), n, f"matrices at t = {t[0]:.6g} s")
    B0 = pattern_of(load, t[0], n, m, pattern_is_identity)
    output_blocks = output_blocks_at(outputs, t[0], n, m)
    n_out = 0 if output_blocks is None else output_blocks[0].shape[0]

    # Step 0 in float64. Stacked block, rows: [load coefficients (m); v (n); u (n)].
    X0 = np.empty((m + 2 * n, ncr))
    X0[:m] = load_coefficients(load, t[0], m, ncols, is_complex)
    X0[m : m + n] = real_columns(_initial_block(v0, n, ncols, "v0"), is_complex)
    X0[m + n :] = real_columns(_initial_block(u0, n, ncols, "u0"), is_complex)
    P0, V, U = X0[:m], X0[m : m + n], X0[m + n :]
    # Initial acceleration from equilibrium: M·a0 = [B, −C, −K]·[P; v; u].
    residual = np.empty((n, ncr))
    gemm(np.hstack([np.eye(n) if B0 is None else B0, -C, -K]), X0, residual)
    acceleration = np.empty((n, ncr))
    gemm(explicit_inverse(M, t[0], "mass matrix M"), residual, acceleration)
    if not np.all(np.isfinite(acceleration)):
        raise locate_non_finite(t[0], 0, [("acceleration", acceleration)])

    if observe is not None:
        observe(0, t[0], state_view(U, is_complex), state_view(V, is_complex),
                state_view(acceleration, is_complex))
    if observe_outputs is not None:
        Cu, Cv, Ca, D = output_blocks
        y0 = np.empty((n_out, ncr))
        gemm(np.hstack([D, Cv, Cu]), X0, y0)
        y0 += Ca @ acceleration
        _observe(observe_outputs, output_terms, 0, t[0], state_view(y0, is_complex))

    # Predictors of step 1, in place: ũ = u + Δt·v + (½ − β)Δt²·a, ṽ = v + (1 − γ)Δt·a.
    scratch = chunk_scratch(n, ncr, np.float64)
    axpy(dt, V, U, scratch)
    axpy((0.5 - beta) * dt * dt, acceleration, U, scratch)
    axpy((1.0 - gamma) * dt, acceleration, V, scratch)
    # Stacked predictor block, rows: [load coefficients (m); ṽ (n); ũ (n)].
    X = X0 if work is np.float64 else X0.astype(work)
    del X0, P0, V, U, residual, acceleration
    if structure == "auto" and pattern_is_identity and observe is None:
        projected = callable(getattr(system, "projected_matrices", None))
        first = checked_projection(system.projected_matrices(t[0]), None, f"matrices at t = {t[0]:.6g} s") \
            if projected else (M, C, K)
        return _decoupled_run(system, t, dt, X, outputs, output_blocks, observe_outputs, output_terms, gamma, beta,
                              first, time_invariant, bound, bound_floor, ncols, is_complex, work, prefetch, projected)
    P_rows, V_pred, U_pred = X[:m], X[m : m + n], X[m + n :]
    scratch = chunk_scratch(n, ncr, work)

    # Rows: [G = A⁻¹[B, −C, −K] (n); output rows H (n_out); checksum 1ᵀG (1)],
    # columns in the order of X.
    G_all = np.empty((n + n_out + 1, m + 2 * n))
    G_work = G_all if work is np.float64 else np.empty(G_all.shape, dtype=work)
    Z = np.empty((n + n_out + 1, ncr), dtype=work)  # G_work @ X: [a (n); y (n_out); checksum (1)]
    RHS = np.empty((n, m + 2 * n))  # [B, −C, −K]
    a_view = Z[:n]
    y_view = Z[n : n + n_out]
    checksum = Z[n + n_out]
    if observe is not None:
        U_out = np.empty((n, ncr), dtype=work)
        V_out = np.empty((n, ncr), dtype=work)

    inverse = None
    B_prev = None
    matrices_prev = (M, C, K)
    outputs_prev = None
    n_factorisations = 0
    c_pred_u = (gamma - 0.5) * dt * dt

    # Non-finite values are detected by the checksum row, with a clear error.
    with np.errstate(over="ignore", invalid="ignore"):
        for step in range(1, t.size):
            t_now = t[step]
            coefficients, B = step_loads(system, t_now, n, m, ncols, is_complex, pattern_is_identity)
            np.copyto(P_rows, coefficients)

            matrices_changed = inverse is None
            if not (time_invariant and inverse is not None):
                M, C, K = checked_matrices(system.matrices(t_now), n, f"matrices at t = {t_now:.6g} s")
                if not matrices_changed:
                    matrices_changed = not all(np.array_equal(x, y) for x, y in zip((M, C, K), matrices_prev))
            pattern_changed = B is not None and (B_prev is None or not np.array_equal(B, B_prev))
            if matrices_changed:
                A = M + (gamma * dt) * C + (beta * dt * dt) * K
                inverse = explicit_inverse(A, t_now)
                n_factorisations += 1
                matrices_prev = (M.copy(), C.copy(), K.copy())
                RHS[:, :m] = np.eye(n) if B is None else B
                np.negative(C, out=RHS[:, m : m + n])
                np.negative(K, out=RHS[:, m + n :])
                gemm(inverse, RHS, G_all[:n])
            elif pattern_changed:
                pattern_gain = np.empty((n, m))
                gemm(inverse, np.ascontiguousarray(B), pattern_gain)
                G_all[:n, :m] = pattern_gain
            if pattern_changed:
                B_prev = B.copy()

            outputs_changed = False
            if n_out:
                if isinstance(outputs, OutputMatrices):
                    blocks = output_blocks
                    outputs_changed = outputs_prev is None
                else:
                    blocks = output_blocks_at(outputs, t_now, n, m)
                    outputs_changed = outputs_prev is None or not all(
                        np.array_equal(x, y) for x, y in zip(blocks, outputs_prev)
                    )
                if matrices_changed or pattern_changed or outputs_changed:
                    Cu, Cv, Ca, D = blocks
                    # y = Cu(ũ + βΔt²a) + Cv(ṽ + γΔt a) + Ca·a + D·P with a = G·X.
                    Ca_eff = Ca + (beta * dt * dt) * Cu + (gamma * dt) * Cv
                    H = G_all[n : n + n_out]
                    gemm(np.ascontiguousarray(Ca_eff), G_all[:n], H)
                    H[:, :m] += D
                    H[:, m : m + n] += Cv
                    H[:, m + n :] += Cu
                    outputs_prev = blocks if isinstance(outputs, OutputMatrices) else tuple(x.copy() for x in blocks)
            if matrices_changed or pattern_changed:
                np.sum(G_all[:n], axis=0, out=G_all[n + n_out])
            if G_work is not G_all and (matrices_changed or pattern_changed or outputs_changed):
                np.copyto(G_work, G_all)

            gemm(G_work, X, Z)
            if not np.all(np.isfinite(checksum)):
                raise locate_non_finite(
                    t_now, step, [("load", P_rows), ("predicted displacement", U_pred),
                                  ("predicted velocity", V_pred), ("acceleration", a_view)]
                )
            if bound_floor < math.inf and (step % BOUND_CHECK_INTERVAL == 0 or step + 1 == t.size) \
                    and max(U_pred.max(), -U_pred.min()) > bound_floor:
                grown = grown_past_bound(t_now, step, U_pred, bound)
                if grown is not None:
                    raise grown

            if observe is not None:
                np.copyto(U_out, U_pred)
                axpy(beta * dt * dt, a_view, U_out, scratch)
                np.copyto(V_out, V_pred)
                axpy(gamma * dt, a_view, V_out, scratch)
                observe(step, t_now, state_view(U_out, is_complex), state_view(V_out, is_complex),
                        state_view(a_view, is_complex))
            if observe_outputs is not None:
                _observe(observe_outputs, output_terms, step, t_now, state_view(y_view, is_complex))

            if step + 1 < t.size:
                advance_predictors(a_view, V_pred, U_pred, dt, c_pred_u, scratch)

    # The predictors were not advanced after the last step.
    a_final = np.array(a_view)
    u_final = U_pred + (beta * dt * dt) * a_final
    v_final = V_pred + (gamma * dt) * a_final

    return NewmarkResult(
        u=_as_out(u_final, work, is_complex), v=_as_out(v_final, work, is_complex),
        a=_as_out(a_final, work, is_complex),
        n_steps=t.size - 1, n_factorisations=n_factorisations,
    )


def _decoupled_run(system, t, dt, X, outputs, output_blocks, observe_outputs, output_terms, gamma, beta,
                   first_matrices, time_invariant, bound, bound_floor, ncols, is_complex, work,
                   prefetch: bool, projected: bool) -> NewmarkResult:
    """The step loop of :func:`newmark` on :class:`~tbsym.solve.engine.decoupled_step.DecoupledStep`
    (plain load blocks, no full-state observer); ``X`` the predictors of step 1; ``prefetch``:
    each step's time-dependent part prepared one step ahead in a second thread
    (:mod:`~tbsym.solve.engine.prefetch`); ``projected``: the blocks formed from the system's
    ``projected_matrices`` (:mod:`~tbsym.solve.engine.projected_blocks`), ``first_matrices`` then
    those of the first step."""
    n = int(system.n_dof)
    n_out = 0 if output_blocks is None else output_blocks[0].shape[0]
    ahead = bool(prefetch) and t.size > 2
    prepare = StepPreparation(system, t, dt, outputs, output_blocks, output_terms, gamma, beta, first_matrices,
                              time_invariant, ncols, is_complex, work, X.shape[1], rotate=ahead, projected=projected)
    state = DecoupledStep(X, n, n_out, dt, gamma, beta)
    del X
    c_pred_u = (gamma - 0.5) * dt * dt
    with np.errstate(over="ignore", invalid="ignore"), (single_threaded_blas() if ahead else nullcontext()), \
            closing(prepared_steps(prepare, range(1, t.size), ahead, slack=prepare.slack)) as steps:
        for step, t_now, loads, blocks, terms in steps:
            if isinstance(blocks, Unformed):
                blocks = prepare.form(blocks.inputs, blocks.blocks, t_now)
            if blocks is not None:
                state.use(blocks)
            state.set_loads(loads)
            state.product()
            if not state.finite():
                raise locate_non_finite(
                    t_now, step, [("load", state.loads()), ("predicted displacement", state.displacement_predictor()),
                                  ("predicted velocity", state.velocity_predictor()),
                                  ("acceleration", state.acceleration())])
            if bound_floor < math.inf and (step % BOUND_CHECK_INTERVAL == 0 or step + 1 == t.size) \
                    and state.largest_displacement() > bound_floor:
                grown = grown_past_bound(t_now, step, state.displacement_predictor(), bound)
                if grown is not None:
                    raise grown
            if observe_outputs is not None:
                y = state_view(state.outputs, is_complex)
                observe_outputs(step, t_now, y) if output_terms is None else observe_outputs(step, t_now, y, terms)
            if step + 1 < t.size:
                state.advance(c_pred_u)

    a_final = state.acceleration()
    u_final = state.displacement_predictor() + (beta * dt * dt) * a_final
    v_final = state.velocity_predictor() + (gamma * dt) * a_final
    return NewmarkResult(
        u=_as_out(u_final, work, is_complex), v=_as_out(v_final, work, is_complex),
        a=_as_out(a_final, work, is_complex),
        n_steps=t.size - 1, n_factorisations=prepare.n_factorisations,
    )
