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
:func:`newmark_stability_limit` = 1/√(γ/2 − β); never for γ < ½. The engine integrates what
it is given; callers check Δt against the limit beforehand (tbsym.solve.runner), and a run that
still blows up stops with :class:`NonFiniteStateError` (non-finite state, or ũ past the
displacement bound of :func:`bounded_displacements`).

How the work per step is kept to one factorisation and one matrix product
--------------------------------------------------------------------------
* Loads are taken in factored form ``F = B·P`` (:class:`FactoredLoad`): a real
  pattern ``B`` (n_dof × m) and coefficients ``P`` (m × ncols). A plain load
  block is the special case ``B = I``.
* The state is kept as the stacked predictor block ``X = [P; ṽ; ũ]``. Per step
  (only when the matrices changed) the explicit inverse ``A⁻¹`` is formed and
  ``G = A⁻¹·[B, −C, −K]``, so that ``a_{n+1} = G·X`` is ONE dense product over
  all columns (BLAS gemm). Triangular solves with thousands of right-hand
  sides run about five times slower per flop than gemm with OpenBLAS (see
  the benchmark), which is why the inverse is explicit; ``A`` is dominated by
  ``M`` and well conditioned for any sensible Δt.
* Output rows ``H`` (``y = Cu·u + Cv·v + Ca·a + D·P``, see
  :class:`OutputMatrices`) and one checksum row ``1ᵀG`` are appended to ``G``,
  so outputs and the non-finite check come out of the same product without
  forming ``u`` and ``v``.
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

Structure ("constant blocks + a time-varying coupling block"): what pays is
done — one inverse per *change* of the matrices (none while e.g. a train is
still on rigid ground), and a per-step cost of one inverse (n³) plus one
``n × (m + 2n)`` product over the columns. With thousands of columns the
product dominates (at n = 225 and 2000 complex columns about 80 % of a
time-invariant and 60 % of a time-varying step, ``bench/bench_engine.py``);
a block elimination of the constant blocks would cut the product by about a
quarter only, at the price of a system-specific layout, so it is left to
callers that know their block structure. A plain ``(n_dof, ncols)`` load
block costs a product with ``m = n`` (``3n`` instead of ``m + 2n`` columns in
``G``): return a :class:`FactoredLoad` when the loads have few components.

Thread pools: numpy and scipy each bundle their own OpenBLAS, each with its
own worker threads that keep spinning for a while after a call. Alternating
between the two pools every step makes them wait for each other, which costs
a scheduler time slice per switch on 2 cores (measured: 0.4 → 12 ms per step
with one 225×225 numpy product in a callback while the step used scipy's
BLAS). The step loop therefore uses numpy only (``np.matmul``,
``np.linalg.inv``, element-wise updates), the pool most callbacks use anyway;
avoid ``scipy.linalg`` calls inside per-step callbacks (``matrices``,
``loads``, observers).

Units: time in s, loads in N (or N·m), displacements in m (or rad), and their
rates; any consistent set works.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np

from tbsym.errors import InputError

__all__ = [
    "LinearSystem",
    "FactoredLoad",
    "ConstantSystem",
    "CallbackSystem",
    "OutputMatrices",
    "NewmarkResult",
    "NonFiniteStateError",
    "newmark",
    "newmark_stability_limit",
    "newmark_spectral_radius",
    "bounded_displacements",
    "harmonic_steady_state",
    "validate_time_grid",
]


class NonFiniteStateError(InputError):
    """The integrated state became NaN or infinite, or grew past the displacement bound of the
    run (:func:`bounded_displacements`); ``time`` (s) and ``dof`` (state index, −1 for a load)
    locate it.

    An :class:`InputError`: a blow-up follows from what the user chose (Δt, the Newmark
    parameters, an input), and the CLI reports it like any bad input, on one line with exit 2.
    """

    def __init__(self, message: str, time: float, dof: int):
        super().__init__(message)
        self.time = time
        self.dof = dof


class FactoredLoad(NamedTuple):
    """Load columns ``F = pattern @ coefficients`` (N).

    pattern: real (n_dof × m), force per unit of each load component.
    coefficients: real or complex (m × ncols), the load components of every column.
    """

    pattern: np.ndarray
    coefficients: np.ndarray


@runtime_checkable
class LinearSystem(Protocol):
    """A linear system ``M(t)ü + C(t)u̇ + K(t)u = F(t)`` with ``ncols`` load columns.

    ``matrices(t)`` returns dense real ``(M, C, K)`` (n_dof × n_dof; kg, N·s/m,
    N/m) at time t (s). ``loads(t)`` returns an ``(n_dof, ncols)`` array (N) or
    a :class:`FactoredLoad`, or None for no load (free vibration: the
    columns are then those of u0/v0); the number of columns (and m) must not
    change over the run. An optional attribute ``time_invariant = True`` lets the
    engine factor once.
    """

    n_dof: int

    def matrices(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def loads(self, t: float) -> np.ndarray | FactoredLoad: ...


class ConstantSystem:
    """Time-invariant ``(M, C, K)`` (n_dof × n_dof; kg, N·s/m, N/m) with given loads.

    ``loads`` is an ``(n_dof, ncols)`` array (N, constant in time), a
    :class:`FactoredLoad`, a callable ``t -> array | FactoredLoad``, or None
    (free vibration; the columns are those of u0/v0).
    """

    time_invariant = True

    def __init__(self, M, C, K, loads=None):
        self._matrices = _checked_matrices((M, C, K), None, "ConstantSystem")
        self.n_dof = self._matrices[0].shape[0]
        self._loads = loads

    def matrices(self, t: float):
        return self._matrices

    def loads(self, t: float):
        if self._loads is None:
            return None
        if callable(self._loads):
            return self._loads(t)
        return self._loads


class CallbackSystem:
    """A system given by callables ``matrices_fn(t) -> (M, C, K)`` and ``loads_fn(t)``.

    ``loads_fn`` may be None (free vibration; the columns are those of u0/v0). ``n_dof`` is read from
    ``matrices_fn(0.0)`` when not given. Set ``time_invariant=True`` only if
    the matrices really never change.
    """

    def __init__(
        self,
        matrices_fn: Callable[[float], tuple],
        loads_fn: Callable[[float], np.ndarray | FactoredLoad] | None = None,
        n_dof: int | None = None,
        time_invariant: bool = False,
    ):
        self._matrices_fn = matrices_fn
        self._loads_fn = loads_fn
        self.n_dof = int(n_dof) if n_dof is not None else np.shape(matrices_fn(0.0)[0])[0]
        self.time_invariant = bool(time_invariant)

    def matrices(self, t: float):
        return self._matrices_fn(t)

    def loads(self, t: float):
        if self._loads_fn is None:
            return None
        return self._loads_fn(t)


@dataclass(frozen=True)
class OutputMatrices:
    """Linear outputs ``y = u_rows·u + v_rows·v + a_rows·a + load_rows·P``.

    Each of ``u_rows``, ``v_rows``, ``a_rows`` is (n_out × n_dof) or None (zero);
    ``load_rows`` (n_out × m) is a direct feed-through of the load coefficients
    ``P`` of a :class:`FactoredLoad` (e.g. a contact force that depends on the
    prescribed irregularity), or None. The unit of y is whatever the rows make
    of m, m/s, m/s² and the load components.
    """

    u_rows: np.ndarray | None = None
    v_rows: np.ndarray | None = None
    a_rows: np.ndarray | None = None
    load_rows: np.ndarray | None = None

    @staticmethod
    def from_stacked(rows: np.ndarray, n_dof: int) -> "OutputMatrices":
        """Split ``Cy`` (n_out × 3·n_dof), acting on ``[u; v; a]``, into its blocks."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 3 * n_dof:
            raise InputError(
                f"output matrix shape {rows.shape}: expected (n_out, 3*n_dof) = (n_out, {3 * n_dof})"
            )
        return OutputMatrices(rows[:, :n_dof], rows[:, n_dof : 2 * n_dof], rows[:, 2 * n_dof :])

    def n_outputs(self) -> int:
        for block in (self.u_rows, self.v_rows, self.a_rows, self.load_rows):
            if block is not None:
                return np.shape(block)[0]
        raise InputError("OutputMatrices: all blocks are None; give at least one of u_rows, v_rows, a_rows")

    def blocks(self, n_dof: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Dense float blocks ``(Cu, Cv, Ca, D)`` with validated shapes."""
        n_out = self.n_outputs()
        result = []
        for name, block, width in (
            ("u_rows", self.u_rows, n_dof),
            ("v_rows", self.v_rows, n_dof),
            ("a_rows", self.a_rows, n_dof),
            ("load_rows", self.load_rows, m),
        ):
            if block is None:
                result.append(np.zeros((n_out, width)))
                continue
            block = np.asarray(block, dtype=float)
            if block.shape != (n_out, width):
                raise InputError(f"OutputMatrices.{name} shape {block.shape}: expected ({n_out}, {width})")
            if not np.all(np.isfinite(block)):
                raise InputError(f"OutputMatrices.{name}: contains NaN or inf; expected finite numbers")
            result.append(block)
        return tuple(result)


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


def newmark_stability_limit(gamma: float, beta: float) -> float:
    """Ω_crit (rad): the largest ω·Δt at which Newmark's method is stable on an undamped mode of
    circular frequency ω; ``inf`` when it is stable at every step.

    One undamped mode advances by an amplification matrix whose eigenvalues are the roots of
    λ² − 2A₁λ + A₂ with, for Ω = ωΔt (Hughes, *The Finite Element Method*, 1987/2000, §9.1)::

        2A₁ = 2 − (γ + ½)Ω²/(1 + βΩ²),    A₂ = 1 − (γ − ½)Ω²/(1 + βΩ²).

    As 1 − 2A₁ + A₂ = Ω²/(1 + βΩ²) ≥ 0 always, both roots lie in the closed unit disc iff
    A₂ ≤ 1, i.e. γ ≥ ½, and 1 + 2A₁ + A₂ ≥ 0 (no root below −1), i.e. (γ − 2β)Ω² ≤ 2. Hence the
    standard result:

    * 2β ≥ γ ≥ ½: unconditionally stable, ``inf`` (e.g. the default γ = ½, β = ¼);
    * γ ≥ ½, β < γ/2: stable for Ω ≤ Ω_crit = 1/√(γ/2 − β) (2 for γ = ½, β → 0; √6 for the
      Fox–Goodwin β = 1/12). Viscous damping raises the limit when γ > ½ and leaves it for γ = ½,
      so this undamped limit is safe for damped systems;
    * γ < ½: A₂ > 1 at every Ω > 0 — negative numerical damping, every mode grows (by
      √A₂ per step while the roots are complex, :func:`newmark_spectral_radius`). The value
      returned is then the same 1/√(γ/2 − β) (or ``inf``) beyond which a root also leaves
      through −1 and the growth turns violent; it is not a stability limit.

    β ≥ (γ + ½)²/4 in addition keeps the roots complex at every Ω (the high-frequency
    dissipation of γ > ½ works at every step); stability does not need it. A test checks this
    function against the spectral radius of :func:`newmark` itself on one mode.
    """
    gamma, beta = float(gamma), float(beta)
    if not (math.isfinite(gamma) and math.isfinite(beta) and gamma > 0.0 and beta >= 0.0):
        raise InputError(f"Newmark gamma = {gamma!r}, beta = {beta!r}: expected finite numbers, gamma > 0, beta >= 0")
    excess = gamma / 2.0 - beta
    return math.inf if excess <= 0.0 else 1.0 / math.sqrt(excess)


def newmark_spectral_radius(omega_dt, gamma: float, beta: float, damping_ratio: float = 0.0) -> np.ndarray:
    """Spectral radius of Newmark's amplification matrix (growth factor per step of the worst
    solution, –) for one mode ``ü + 2ζω·u̇ + ω²u = 0`` at Ω = ``omega_dt`` = ωΔt (rad).

    Built from the acceleration form of :func:`newmark` on the state (u, Δt·u̇); a value above 1
    means the step grows that mode. Vectorised over ``omega_dt``.
    """
    omega_dt = np.atleast_1d(np.asarray(omega_dt, dtype=float))
    xi = float(damping_ratio)
    radius = np.empty(omega_dt.shape)
    for index, big_omega in np.ndenumerate(omega_dt):
        # columns: the state after one step from u = 1 and from Δt·v = 1; Δt²·a from equilibrium
        state = np.eye(2)
        a = -(big_omega**2) * state[0] - 2.0 * xi * big_omega * state[1]
        u_pred = state[0] + state[1] + (0.5 - beta) * a
        v_pred = state[1] + (1.0 - gamma) * a
        a_next = -(big_omega**2 * u_pred + 2.0 * xi * big_omega * v_pred) / (
            1.0 + 2.0 * xi * big_omega * gamma + beta * big_omega**2)
        amplification = np.array([u_pred + beta * a_next, v_pred + gamma * a_next])
        radius[index] = np.max(np.abs(np.linalg.eigvals(amplification)))
    return radius


# Displacement bound of the runs inside bounded_displacements (see there).
_DISPLACEMENT_BOUND: ContextVar = ContextVar("tbsym_newmark_displacement_bound", default=None)
# Steps between two checks of the bound: one pass over ũ every so many steps costs well under
# 1 % of a step, and an instability grows by orders of magnitude within that many steps anyway.
BOUND_CHECK_INTERVAL = 16


@contextmanager
def bounded_displacements(bound):
    """Within the block, :func:`newmark` runs not given ``displacement_bound`` use ``bound``
    (a number or an (n_dof,) array, the state's units) and stop with
    :class:`NonFiniteStateError` when a displacement exceeds it.

    A context rather than an argument so that a driver (a case runner) can bound the runs that
    intermediate layers start on its behalf; a context variable, so each thread has its own.
    """
    token = _DISPLACEMENT_BOUND.set(bound)
    try:
        yield
    finally:
        _DISPLACEMENT_BOUND.reset(token)


def _checked_bound(bound, n: int) -> np.ndarray | None:
    if bound is None:
        return None
    values = np.broadcast_to(np.asarray(bound, dtype=float), (n,)) if np.ndim(bound) == 0 \
        else np.asarray(bound, dtype=float)
    if values.shape != (n,) or not np.all(values > 0.0) or np.any(np.isnan(values)):
        raise InputError(f"displacement_bound: expected a number > 0 or an ({n},) array of numbers > 0")
    return values


def _grown_past_bound(t: float, step: int, U: np.ndarray, bound: np.ndarray) -> NonFiniteStateError | None:
    """The error for the first DOF whose predicted displacement exceeds ``bound``, or None."""
    peak = np.max(np.abs(U), axis=1)
    bad_rows = np.flatnonzero(peak > bound)
    if not bad_rows.size:
        return None
    index = int(bad_rows[0])
    return NonFiniteStateError(
        f"state grew past the displacement bound at t = {t:.6g} s (step {step}): predicted displacement "
        f"of DOF {index} reached {peak[index]:.3g} > {bound[index]:.3g} ({bad_rows.size} rows affected); "
        "the run is unstable",
        time=t,
        dof=index,
    )


def _checked_matrices(matrices, n_dof: int | None, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        M, C, K = matrices
    except (TypeError, ValueError):
        raise InputError(f"{where}: matrices must be a tuple (M, C, K)") from None
    checked = []
    for name, matrix in (("M", M), ("C", C), ("K", K)):
        matrix = np.asarray(matrix)
        if np.iscomplexobj(matrix):
            raise InputError(f"{where}: {name} is complex; expected a real matrix")
        matrix = np.asarray(matrix, dtype=float)
        n = n_dof if n_dof is not None else (matrix.shape[0] if matrix.ndim == 2 else -1)
        if matrix.shape != (n, n):
            raise InputError(f"{where}: {name} shape {matrix.shape}: expected a square ({n}, {n}) matrix")
        if not np.all(np.isfinite(matrix)):
            raise InputError(f"{where}: {name} contains NaN or inf; expected finite numbers")
        checked.append(matrix)
    return tuple(checked)


def _as_factored(loads, n_dof: int, t: float, ncols: int | None = None) -> FactoredLoad:
    if loads is None:
        if ncols is None:
            raise InputError("free vibration (loads None): give u0 or v0 to fix the number of columns")
        return FactoredLoad(np.zeros((n_dof, 0)), np.zeros((0, ncols)))
    if isinstance(loads, FactoredLoad):
        pattern = np.asarray(loads.pattern)
        if np.iscomplexobj(pattern):
            raise InputError(f"loads at t = {t:.6g} s: pattern is complex; expected a real (n_dof, m) array")
        pattern = np.asarray(pattern, dtype=float)
        coefficients = np.asarray(loads.coefficients)
        if pattern.ndim != 2 or pattern.shape[0] != n_dof:
            raise InputError(f"loads at t = {t:.6g} s: pattern shape {pattern.shape}: expected ({n_dof}, m)")
        if coefficients.ndim != 2 or coefficients.shape[0] != pattern.shape[1]:
            raise InputError(
                f"loads at t = {t:.6g} s: coefficients shape {coefficients.shape}: "
                f"expected ({pattern.shape[1]}, ncols)"
            )
        return FactoredLoad(pattern, coefficients)
    block = np.asarray(loads)
    if block.ndim == 1:
        block = block[:, None]
    if block.ndim != 2 or block.shape[0] != n_dof:
        raise InputError(f"loads at t = {t:.6g} s: shape {block.shape}: expected ({n_dof}, ncols)")
    return FactoredLoad(None, block)  # pattern None = identity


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


def _inverse(A: np.ndarray, t: float, name: str = "effective matrix M + γΔt·C + βΔt²·K") -> np.ndarray:
    """Explicit inverse (numpy's LAPACK: the same thread pool as the products)."""
    try:
        return np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise InputError(f"{name} is singular at t = {t:.6g} s; check M(t) (and Δt)") from None


def _gemm(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` in place (numpy's BLAS)."""
    np.matmul(a, b, out=out)


_CHUNK_ELEMENTS = 32768  # per chunk of the element-wise updates: the temporary (256 KB) stays in cache


def _scratch(n_rows: int, n_columns: int, dtype) -> np.ndarray:
    """Temporary for row-chunked element-wise updates of (n_rows × n_columns) blocks."""
    return np.empty((max(1, min(n_rows, _CHUNK_ELEMENTS // max(n_columns, 1))), n_columns), dtype=dtype)


def _axpy(alpha: float, x: np.ndarray, y: np.ndarray, scratch: np.ndarray) -> None:
    """``y += alpha·x`` in place, by row chunks so that the temporary stays in cache.

    Element-wise numpy, not BLAS axpy: scipy's BLAS is a second OpenBLAS
    thread pool (see the module docstring).
    """
    for first in range(0, y.shape[0], scratch.shape[0]):
        rows = slice(first, first + scratch.shape[0])
        part = scratch[: y[rows].shape[0]]
        np.multiply(x[rows], alpha, out=part)
        np.add(y[rows], part, out=y[rows])


def _advance_predictors(a: np.ndarray, V: np.ndarray, U: np.ndarray, dt: float, extra_u: float,
                        scratch: np.ndarray) -> None:
    """``ṽ += Δt·a; ũ += Δt·ṽ + extra_u·a`` in place, row chunk by row chunk (one pass)."""
    for first in range(0, V.shape[0], scratch.shape[0]):
        rows = slice(first, first + scratch.shape[0])
        part = scratch[: V[rows].shape[0]]
        np.multiply(a[rows], dt, out=part)
        np.add(V[rows], part, out=V[rows])
        np.multiply(V[rows], dt, out=part)
        np.add(U[rows], part, out=U[rows])
        if extra_u != 0.0:
            np.multiply(a[rows], extra_u, out=part)
            np.add(U[rows], part, out=U[rows])


_COMPLEX_OF = {np.float32: np.complex64, np.float64: np.complex128}


def _state_view(block: np.ndarray, is_complex: bool) -> np.ndarray:
    view = block.view(_COMPLEX_OF[block.dtype.type]) if is_complex else block.view()
    view.flags.writeable = False
    return view


def _locate_non_finite(t: float, step: int, blocks: list[tuple[str, np.ndarray]]) -> NonFiniteStateError:
    """The error for the first non-finite row among ``blocks`` (name, rows × columns)."""
    for name, block in blocks:
        bad_rows = np.flatnonzero(~np.all(np.isfinite(block), axis=1))
        if bad_rows.size:
            index = int(bad_rows[0])
            where = f"load coefficient row {index}" if name == "load" else f"{name} of DOF {index}"
            return NonFiniteStateError(
                f"state became non-finite at t = {t:.6g} s (step {step}): {where} "
                f"({bad_rows.size} rows affected); the run is unstable or an input is NaN/inf",
                time=t,
                dof=-1 if name == "load" else index,
            )
    return NonFiniteStateError(
        f"state became non-finite at t = {t:.6g} s (step {step}): the run is unstable", time=t, dof=-1
    )


def newmark(
    system: LinearSystem,
    t_grid,
    u0=None,
    v0=None,
    observe: Callable | None = None,
    *,
    outputs: OutputMatrices | Callable[[float], OutputMatrices] | None = None,
    observe_outputs: Callable | None = None,
    gamma: float = 0.5,
    beta: float = 0.25,
    precision: str = "double",
    displacement_bound=None,
) -> NewmarkResult:
    """Integrate all load columns of ``system`` over the uniform ``t_grid`` (s).

    Parameters
    ----------
    system: a :class:`LinearSystem`.
    t_grid: uniform increasing times (s); the loads and matrices are evaluated there.
    u0, v0: initial displacement (m) and velocity (m/s), (n_dof × ncols), real or
        complex; zero if None. The initial acceleration follows from
        equilibrium at ``t_grid[0]`` (M(t0) must be invertible).
    observe: ``observe(step, t, u, v, a)`` called at every step including step
        0 with read-only (n_dof × ncols) views valid only during the call (copy
        what you keep). Forming u and v costs two extra passes over the state;
        prefer ``outputs`` when only a few linear combinations are needed.
    outputs: :class:`OutputMatrices`, or a callable ``t -> OutputMatrices`` for
        time-varying output rows; needed by ``observe_outputs``.
    observe_outputs: ``observe_outputs(step, t, y)`` with the read-only
        (n_out × ncols) output view, at every step including 0.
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
        :data:`BOUND_CHECK_INTERVAL` steps and at the last one. None: the bound
        of an enclosing :func:`bounded_displacements`, if any.

    Returns the final state and counters. Raises :class:`NonFiniteStateError`
    naming the time and the DOF when the state becomes NaN or infinite or
    grows past the displacement bound, and InputError on malformed input.
    """
    t, dt = validate_time_grid(t_grid)
    gamma = float(gamma)
    beta = float(beta)
    if not (np.isfinite(gamma) and gamma > 0.0 and np.isfinite(beta) and beta > 0.0):
        raise InputError(f"Newmark gamma = {gamma!r}, beta = {beta!r}: expected finite numbers > 0")
    if precision not in ("double", "single"):
        raise InputError(f"precision = {precision!r}: expected 'double' or 'single'")
    work = np.float32 if precision == "single" else np.float64
    if observe_outputs is not None and outputs is None:
        raise InputError("observe_outputs given without outputs: pass outputs=OutputMatrices(...)")
    n = int(system.n_dof)
    time_invariant = bool(getattr(system, "time_invariant", False))
    bound = _checked_bound(_DISPLACEMENT_BOUND.get() if displacement_bound is None else displacement_bound, n)
    # the cheap test (the extreme entries of ũ against the smallest bound) precedes the per-row one
    bound_floor = math.inf if bound is None else float(bound.min())

    initial_columns = next((np.shape(x)[1] if np.ndim(x) == 2 else 1 for x in (u0, v0) if x is not None), None)
    load = _as_factored(system.loads(t[0]), n, t[0], initial_columns)
    pattern_is_identity = load.pattern is None
    m = n if pattern_is_identity else load.pattern.shape[1]
    ncols = load.coefficients.shape[1]
    is_complex = any(np.iscomplexobj(x) for x in (load.coefficients, u0, v0) if x is not None)
    dtype = np.complex128 if is_complex else np.float64
    ncr = 2 * ncols if is_complex else ncols  # real columns actually integrated
    if ncols == 0:
        raise InputError(f"loads at t = {t[0]:.6g} s have 0 columns: expected at least one load column")

    def real_columns(block: np.ndarray) -> np.ndarray:
        """(rows × ncols) real/complex -> (rows × ncr) float64 (re/im interleaved)."""
        block = np.ascontiguousarray(block, dtype=dtype)
        return block.view(np.float64) if is_complex else block

    def load_coefficients(load_t: FactoredLoad, t_now: float) -> np.ndarray:
        coefficients = load_t.coefficients
        if coefficients.shape != (m, ncols):
            raise InputError(
                f"loads at t = {t_now:.6g} s: coefficient shape {coefficients.shape}: "
                f"expected ({m}, {ncols}) as at the first step"
            )
        if np.iscomplexobj(coefficients) and not is_complex:
            raise InputError(
                f"loads at t = {t_now:.6g} s are complex but the run started real; "
                "return complex loads from the first step"
            )
        return real_columns(coefficients)

    def pattern_of(load_t: FactoredLoad, t_now: float) -> np.ndarray | None:
        if pattern_is_identity:
            if load_t.pattern is not None:
                raise InputError(f"loads at t = {t_now:.6g} s: switched from a plain block to a FactoredLoad")
            return None
        if load_t.pattern is None or load_t.pattern.shape != (n, m):
            raise InputError(f"loads at t = {t_now:.6g} s: pattern must stay a ({n}, {m}) array")
        if not np.all(np.isfinite(load_t.pattern)):
            raise InputError(f"loads at t = {t_now:.6g} s: pattern contains NaN or inf")
        return load_t.pattern

    def outputs_at(t_now: float) -> tuple | None:
        if outputs is None:
            return None
        rows = outputs if isinstance(outputs, OutputMatrices) else outputs(t_now)
        if not isinstance(rows, OutputMatrices):
            raise InputError("outputs must be OutputMatrices or a callable t -> OutputMatrices")
        return rows.blocks(n, m)

    # DOF order of every (n × ·) block: the system's own DOF order.
    M, C, K = _checked_matrices(system.matrices(t[0]), n, f"matrices at t = {t[0]:.6g} s")
    B0 = pattern_of(load, t[0])
    output_blocks = outputs_at(t[0])
    n_out = 0 if output_blocks is None else output_blocks[0].shape[0]

    # Step 0 in float64. Stacked block, rows: [load coefficients (m); v (n); u (n)].
    X0 = np.empty((m + 2 * n, ncr))
    X0[:m] = load_coefficients(load, t[0])
    X0[m : m + n] = real_columns(_initial_block(v0, n, ncols, "v0"))
    X0[m + n :] = real_columns(_initial_block(u0, n, ncols, "u0"))
    P0, V, U = X0[:m], X0[m : m + n], X0[m + n :]
    # Initial acceleration from equilibrium: M·a0 = [B, −C, −K]·[P; v; u].
    residual = np.empty((n, ncr))
    _gemm(np.hstack([np.eye(n) if B0 is None else B0, -C, -K]), X0, residual)
    acceleration = np.empty((n, ncr))
    _gemm(_inverse(M, t[0], "mass matrix M"), residual, acceleration)
    if not np.all(np.isfinite(acceleration)):
        raise _locate_non_finite(t[0], 0, [("acceleration", acceleration)])

    if observe is not None:
        observe(0, t[0], _state_view(U, is_complex), _state_view(V, is_complex),
                _state_view(acceleration, is_complex))
    if observe_outputs is not None:
        Cu, Cv, Ca, D = output_blocks
        y0 = np.empty((n_out, ncr))
        _gemm(np.hstack([D, Cv, Cu]), X0, y0)
        y0 += Ca @ acceleration
        observe_outputs(0, t[0], _state_view(y0, is_complex))

    # Predictors of step 1, in place: ũ = u + Δt·v + (½ − β)Δt²·a, ṽ = v + (1 − γ)Δt·a.
    scratch = _scratch(n, ncr, np.float64)
    _axpy(dt, V, U, scratch)
    _axpy((0.5 - beta) * dt * dt, acceleration, U, scratch)
    _axpy((1.0 - gamma) * dt, acceleration, V, scratch)
    # Stacked predictor block, rows: [load coefficients (m); ṽ (n); ũ (n)].
    X = X0 if work is np.float64 else X0.astype(work)
    del X0, P0, V, U, residual, acceleration
    P_rows, V_pred, U_pred = X[:m], X[m : m + n], X[m + n :]
    scratch = _scratch(n, ncr, work)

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
            load = _as_factored(system.loads(t_now), n, t_now, ncols)
            np.copyto(P_rows, load_coefficients(load, t_now))
            B = pattern_of(load, t_now)

            matrices_changed = inverse is None
            if not (time_invariant and inverse is not None):
                M, C, K = _checked_matrices(system.matrices(t_now), n, f"matrices at t = {t_now:.6g} s")
                if not matrices_changed:
                    matrices_changed = not all(np.array_equal(x, y) for x, y in zip((M, C, K), matrices_prev))
            pattern_changed = B is not None and (B_prev is None or not np.array_equal(B, B_prev))
            if matrices_changed:
                A = M + (gamma * dt) * C + (beta * dt * dt) * K
                inverse = _inverse(A, t_now)
                n_factorisations += 1
                matrices_prev = (M.copy(), C.copy(), K.copy())
                RHS[:, :m] = np.eye(n) if B is None else B
                np.negative(C, out=RHS[:, m : m + n])
                np.negative(K, out=RHS[:, m + n :])
                _gemm(inverse, RHS, G_all[:n])
            elif pattern_changed:
                pattern_gain = np.empty((n, m))
                _gemm(inverse, np.ascontiguousarray(B), pattern_gain)
                G_all[:n, :m] = pattern_gain
            if pattern_changed:
                B_prev = B.copy()

            outputs_changed = False
            if n_out:
                if isinstance(outputs, OutputMatrices):
                    blocks = output_blocks
                    outputs_changed = outputs_prev is None
                else:
                    blocks = outputs_at(t_now)
                    outputs_changed = outputs_prev is None or not all(
                        np.array_equal(x, y) for x, y in zip(blocks, outputs_prev)
                    )
                if matrices_changed or pattern_changed or outputs_changed:
                    Cu, Cv, Ca, D = blocks
                    # y = Cu(ũ + βΔt²a) + Cv(ṽ + γΔt a) + Ca·a + D·P with a = G·X.
                    Ca_eff = Ca + (beta * dt * dt) * Cu + (gamma * dt) * Cv
                    H = G_all[n : n + n_out]
                    _gemm(np.ascontiguousarray(Ca_eff), G_all[:n], H)
                    H[:, :m] += D
                    H[:, m : m + n] += Cv
                    H[:, m + n :] += Cu
                    outputs_prev = blocks if isinstance(outputs, OutputMatrices) else tuple(x.copy() for x in blocks)
            if matrices_changed or pattern_changed:
                np.sum(G_all[:n], axis=0, out=G_all[n + n_out])
            if G_work is not G_all and (matrices_changed or pattern_changed or outputs_changed):
                np.copyto(G_work, G_all)

            _gemm(G_work, X, Z)
            if not np.all(np.isfinite(checksum)):
                raise _locate_non_finite(
                    t_now, step, [("load", P_rows), ("predicted displacement", U_pred),
                                  ("predicted velocity", V_pred), ("acceleration", a_view)]
                )
            if bound_floor < math.inf and (step % BOUND_CHECK_INTERVAL == 0 or step + 1 == t.size) \
                    and max(U_pred.max(), -U_pred.min()) > bound_floor:
                grown = _grown_past_bound(t_now, step, U_pred, bound)
                if grown is not None:
                    raise grown

            if observe is not None:
                np.copyto(U_out, U_pred)
                _axpy(beta * dt * dt, a_view, U_out, scratch)
                np.copyto(V_out, V_pred)
                _axpy(gamma * dt, a_view, V_out, scratch)
                observe(step, t_now, _state_view(U_out, is_complex), _state_view(V_out, is_complex),
                        _state_view(a_view, is_complex))
            if observe_outputs is not None:
                observe_outputs(step, t_now, _state_view(y_view, is_complex))

            if step + 1 < t.size:
                _advance_predictors(a_view, V_pred, U_pred, dt, c_pred_u, scratch)

    # The predictors were not advanced after the last step.
    a_final = np.array(a_view)
    u_final = U_pred + (beta * dt * dt) * a_final
    v_final = V_pred + (gamma * dt) * a_final

    def as_out(block):
        block = np.ascontiguousarray(block)
        return block.view(_COMPLEX_OF[work]).astype(np.complex128) if is_complex else block.astype(np.float64)

    return NewmarkResult(
        u=as_out(u_final), v=as_out(v_final), a=as_out(a_final),
        n_steps=t.size - 1, n_factorisations=n_factorisations,
    )


def discrete_frequency(omega, dt: float, gamma: float = 0.5, beta: float = 0.25) -> np.ndarray:
    """Frequency (rad/s) whose continuous steady state the Newmark recurrence reproduces exactly.

    For average acceleration (γ = ½, β = ¼, the trapezoidal rule) a load sampled as e^{iωt_n} is
    answered by H(ω̃), ω̃ = (2/Δt)·tan(ωΔt/2), velocity iω̃·u: start there and a time-invariant
    system stays stationary from the first step. Other parameters return ω unchanged (the
    continuous steady state, which then rings at the scheme's period error).
    """
    omega = np.asarray(omega, dtype=float)
    if (gamma, beta) != (0.5, 0.25):
        return omega
    return (2.0 / dt) * np.tan(omega * dt / 2.0)


def independent_blocks(M, C, K) -> list[np.ndarray]:
    """DOF index sets that M, C and K do not couple (connected components of their pattern)."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    count, label = connected_components(csr_array((M != 0.0) | (C != 0.0) | (K != 0.0)), directed=False)
    return [np.flatnonzero(label == index) for index in range(count)]


def harmonic_steady_state(M, C, K, F, omega) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady state of ``M ü + C u̇ + K u = F·e^{iωt}`` per column, at the time F is given.

    M, C, K: real (n_dof × n_dof; kg, N·s/m, N/m). F: complex load columns (N),
    (n_dof × ncols), the load at the start time. omega: (ncols,) circular
    frequency of each column (rad/s), or a scalar for all.

    Solves ``(K − ω²M + iωC)·u = F`` once per distinct ω (columns sharing an ω
    share the factorisation), block by block where the matrices split into uncoupled parts
    (exact: the blocks do not interact), and returns ``(u, v, a) = (u, iω·u, −ω²·u)``
    (m, m/s, m/s²), each (n_dof × ncols) complex.
    """
    M, C, K = _checked_matrices((M, C, K), None, "harmonic_steady_state")
    n = M.shape[0]
    F = np.asarray(F, dtype=np.complex128)
    if F.ndim == 1:
        F = F[:, None]
    if F.ndim != 2 or F.shape[0] != n:
        raise InputError(f"harmonic_steady_state: F shape {F.shape}: expected ({n}, ncols)")
    omega = np.broadcast_to(np.asarray(omega, dtype=float), (F.shape[1],))
    if not np.all(np.isfinite(omega)):
        raise InputError("harmonic_steady_state: omega contains NaN or inf; expected finite rad/s")
    u = np.zeros_like(F)
    blocks = independent_blocks(M, C, K)
    if len(blocks) > 1:  # uncoupled parts (e.g. vehicles off a bridge) are solved one by one
        for block in blocks:
            if np.any(F[block]):
                grid = np.ix_(block, block)
                u[block] = harmonic_steady_state(M[grid], C[grid], K[grid], F[block], omega)[0]
        v = (1j * omega)[None, :] * u
        return u, v, (-(omega**2))[None, :] * u
    distinct, which = np.unique(omega, return_inverse=True)
    order = np.argsort(which, kind="stable")
    counts = np.bincount(which, minlength=distinct.size)

    def dynamic_stiffness(w):
        w = np.asarray(w)[..., None, None]
        return (K - w * w * M) + (1j * w) * C

    def singular(w):
        return InputError(
            f"harmonic_steady_state: K − ω²M + iωC is singular at ω = {w:.6g} rad/s "
            "(an undamped resonance, or a rigid-body mode at ω = 0)"
        )

    if np.all(counts == counts[0]):
        # Equal column counts per ω (the PEM case): batched LAPACK calls over stacks of ω.
        columns = order.reshape(distinct.size, counts[0])
        batch = 32
        for first in range(0, distinct.size, batch):
            block = columns[first : first + batch]
            try:
                solution = np.linalg.solve(dynamic_stiffness(distinct[first : first + batch]),
                                           np.swapaxes(F[:, block], 0, 1))
            except np.linalg.LinAlgError:
                for w in distinct[first : first + batch]:
                    if np.linalg.cond(dynamic_stiffness(w)) > 1e15:
                        raise singular(w) from None
                raise
            u[:, block] = np.swapaxes(solution, 0, 1)
    else:
        bounds = np.concatenate([[0], np.cumsum(counts)])
        for index, w in enumerate(distinct):
            block = order[bounds[index] : bounds[index + 1]]
            try:
                u[:, block] = np.linalg.solve(dynamic_stiffness(w), F[:, block])
            except np.linalg.LinAlgError:
                raise singular(w) from None
    v = (1j * omega)[None, :] * u
    a = (-(omega**2))[None, :] * u
    return u, v, a
