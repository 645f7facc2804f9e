"""Time-dependent pseudo-excitation method (PEM): the generic, system-independent part.

Theory (Zhang et al. 2011, Sect. 4; docs/model.md §7–8)
--------------------------------------------------
A load ``f(t) = B(t)·g(t)·x(t)`` with ``x`` a zero-mean stationary vector
process of ``m`` components, two-sided PSD matrix ``S(ω)`` (m × m, Hermitian,
positive semi-definite; unit² of x per rad/s), acts on a linear, possibly
time-varying system started from a deterministic state. Decompose
``S(ω) = Σ_e λ_e·q_e·q_eᴴ``; the pseudo excitation of eigenpair e at ω is
``x̃_e(ω, t) = sqrt(λ_e)·q_e·e^{iωt}`` and the deterministic response ``ỹ_e(ω, t)`` to
``B(t)·g(t)·x̃_e(ω, t)`` gives the time-dependent (evolutionary) PSD of any linear
output and its variance

    S_yy(ω, t) = Σ_e |ỹ_e(ω, t)|²,        σ_y²(t) = 2∫_0^∞ S_yy(ω, t) dω ≈ 2·Σ_k w_k·S_yy(ω_k, t),

exactly (not a stationary approximation), for any modulation g and any
time-varying linear system. All (ω_k, e) pseudo excitations are columns of one
batched Newmark run (:mod:`tbsym.solve.engine.engine`).

Start: from rest (the default) is exact for ``x`` switched on by ``g``; with
``steady_state_start=True`` each pseudo response starts in its harmonic
steady state at ``t_0`` (``(K − ω²M + iωC)·u = F``), which represents an
excitation that has been acting since ``t = −∞`` on the system frozen at
``t_0`` with ``g`` constant before ``t_0``.

Reusable pieces for other excitations
-------------------------------------
* :func:`pseudo_excitation_amplitudes`: eigen-decomposition of sampled PSD
  matrices into columns ``sqrt(λ)·q`` with their frequency index.
* :class:`PseudoResponseAccumulator`: takes pseudo output columns step by step
  with the column → (frequency node, group) map and accumulates
  ``S_yy(ω_k, t)`` at requested steps and ``σ²(t)`` per group (source).
  Application code that builds its own pseudo loads (e.g. lagged multi-support
  seismic inputs, irregularities with wheelset lags) feeds it from
  ``newmark(..., observe_outputs=...)``.

Units: t in s, ω in rad/s, PSDs two-sided (unit²·s/rad), variances unit².
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sparse

from tbsym.errors import InputError
from tbsym.solve.engine.engine import newmark, validate_time_grid
from tbsym.solve.engine.harmonic import harmonic_steady_state
from tbsym.solve.engine.linear_system import FactoredLoad, OutputMatrices
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.solve.io.results import RandomResponse

__all__ = [
    "PseudoResponseAccumulator",
    "pem_response",
    "union_psd",
    "pseudo_excitation_amplitudes",
    "psd_steps_for",
    "sample_psd_matrix",
    "pem_modulated",
]


def sample_psd_matrix(psd_matrix, omega: np.ndarray, m: int | None = None) -> np.ndarray:
    """Evaluate/validate a two-sided PSD matrix on ``omega`` (rad/s) -> (nω, m, m) complex.

    ``psd_matrix``: a callable taking the 1-D array of ω and returning
    (nω, m, m) — or (nω,) for a single component — or such an array itself.
    """
    omega = np.asarray(omega, dtype=float)
    values = psd_matrix(omega) if callable(psd_matrix) else psd_matrix
    values = np.asarray(values)
    if values.ndim == 1:
        values = values[:, None, None]
    if values.ndim != 3 or values.shape[0] != omega.size or values.shape[1] != values.shape[2]:
        raise InputError(
            f"psd_matrix shape {values.shape}: expected (n_omega, m, m) = ({omega.size}, m, m) "
            "two-sided PSD values (unit²·s/rad)"
        )
    if m is not None and values.shape[1] != m:
        raise InputError(f"psd_matrix has {values.shape[1]} components, the load patterns have {m}")
    if not np.all(np.isfinite(values)):
        raise InputError("psd_matrix contains NaN or inf: expected finite PSD values")
    values = values.astype(np.complex128)
    scale = np.max(np.abs(values)) if values.size else 0.0
    if np.max(np.abs(values - np.conj(np.swapaxes(values, 1, 2))), initial=0.0) > 1e-10 * max(scale, 1e-300):
        raise InputError("psd_matrix is not Hermitian: expected S(ω) = S(ω)ᴴ at every ω")
    return values


def pseudo_excitation_amplitudes(
    psd_values: np.ndarray, relative_tolerance: float = 1e-12
) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decompose sampled PSD matrices into pseudo-excitation columns.

    psd_values: (nω, m, m) Hermitian PSD matrices (unit²·s/rad), e.g. from
    :func:`sample_psd_matrix`. Returns ``(column_frequency, amplitudes)``:
    the frequency-node index (ncols,) and ``sqrt(λ)·q`` (m × ncols, complex;
    unit·sqrt(s/rad)) of every eigenpair with ``λ > relative_tolerance·λ_max``
    (λ_max over all nodes); zero-intensity components give no columns.
    Raises InputError for a matrix that is not positive semi-definite.
    """
    eigenvalues, eigenvectors = np.linalg.eigh(psd_values)  # ascending per node
    largest = float(np.max(eigenvalues, initial=0.0))
    if largest <= 0.0:
        return np.zeros(0, dtype=int), np.zeros((psd_values.shape[1], 0), dtype=np.complex128)
    most_negative = float(np.min(eigenvalues))
    if most_negative < -1e-8 * largest:
        node = int(np.argmin(np.min(eigenvalues, axis=1)))
        raise InputError(
            f"psd_matrix at node {node} has eigenvalue {most_negative:.3g} < 0: "
            "expected a positive semi-definite PSD matrix"
        )
    keep_node, keep_pair = np.nonzero(eigenvalues > relative_tolerance * largest)
    amplitudes = eigenvectors[keep_node, :, keep_pair].T * np.sqrt(eigenvalues[keep_node, keep_pair])
    return keep_node.astype(int), np.ascontiguousarray(amplitudes, dtype=np.complex128)


class PseudoResponseAccumulator:
    """The one PEM reducer: accumulates |ỹ|² of pseudo output columns into S_yy(ω_k, t) and σ²(t).

    grid: the :class:`FrequencyGrid` (weights w_k) of every group, or a sequence of one grid
    per group (sources on their own bands). column_frequency: (ncols,) node index k of every
    pseudo-excitation column in its group's grid. column_group: (ncols,) group (source) index
    per column, default all 0; n_groups defaults to ``max + 1`` (or the number of grids).
    n_outputs, n_steps: output rows and time steps. psd_steps: step indices at which
    S_yy(ω, t) is kept. column_scale: optional (ncols,) factor c_j on |y_j|² (default 1), e.g.
    for columns that stand for several equal pseudo excitations.

    ``add(step, y, columns)`` adds ``σ²_g(t) += 2·Σ_j c_j·w_{k(j)}·|y_j|²`` for the columns
    of group g, and at psd steps ``S_g(ω_k) += Σ_{j: k(j)=k} c_j·|y_j|²``; ``columns``
    (slice or index array, default all) says which global columns ``y``
    holds, so the columns may come from several engine runs. :meth:`variance_of` and
    :meth:`psd_of` give a group's σ² (n_out, nt) and S (n_out, nω_g, n_psd).
    """

    def __init__(
        self,
        grid,
        column_frequency,
        n_outputs: int,
        n_steps: int,
        *,
        column_group=None,
        n_groups: int | None = None,
        psd_steps: Sequence[int] = (),
        group_names: Sequence[str] | None = None,
        column_scale=None,
    ):
        self.column_frequency = np.asarray(column_frequency, dtype=int)
        ncols = self.column_frequency.size
        group = np.zeros(ncols, dtype=int) if column_group is None else np.asarray(column_group, dtype=int)
        if group.shape != (ncols,):
            raise InputError(f"column_group shape {group.shape}: expected ({ncols},)")
        grids = None if isinstance(grid, FrequencyGrid) else list(grid)
        if n_groups is None:
            n_groups = len(grids) if grids is not None else (int(group.max()) + 1 if ncols else 1)
        if ncols and (group.min() < 0 or group.max() >= n_groups):
            raise InputError(f"column_group: indices must lie in [0, {n_groups})")
        self.grids = grids if grids is not None else [grid] * int(n_groups)
        if len(self.grids) != n_groups:
            raise InputError(f"grid: {len(self.grids)} grids for {n_groups} groups")
        self.grid = self.grids[0]
        sizes = np.array([g.size for g in self.grids])
        if ncols and np.any((self.column_frequency < 0) | (self.column_frequency >= sizes[group])):
            raise InputError("column_frequency: indices must lie in [0, n_nodes) of their group's grid")
        self.n_groups = int(n_groups)
        self.group_names = tuple(group_names) if group_names is not None else tuple(
            f"group{g}" for g in range(self.n_groups)
        )
        if len(self.group_names) != self.n_groups:
            raise InputError(f"group_names: {len(self.group_names)} names for {self.n_groups} groups")
        self.n_outputs = int(n_outputs)
        self.n_steps = int(n_steps)
        self.psd_steps = np.asarray(psd_steps, dtype=int)
        self._psd_slot = {int(s): i for i, s in enumerate(self.psd_steps)}
        scale = np.ones(ncols) if column_scale is None else np.asarray(column_scale, dtype=float)
        if scale.shape != (ncols,) or not np.all(np.isfinite(scale)) or np.any(scale < 0):
            raise InputError(f"column_scale: expected ({ncols},) finite values ≥ 0")
        # Column j -> (group, node) with factor c_j, and the variance weights 2·c_j·w_k per group;
        # the groups' nodes lie one after another on one axis.
        self._node_offset = np.concatenate([[0], np.cumsum(sizes)])
        slot = self._node_offset[group] + self.column_frequency
        self._to_psd = sparse.csr_matrix((scale, (np.arange(ncols), slot)), shape=(ncols, int(self._node_offset[-1])))
        weights = np.zeros(ncols)
        for g, grid_g in enumerate(self.grids):
            mine = group == g
            weights[mine] = grid_g.weights[self.column_frequency[mine]]
        self._to_variance = np.zeros((ncols, self.n_groups))
        self._to_variance[np.arange(ncols), group] = 2.0 * scale * weights
        self.variance = np.zeros((self.n_groups, self.n_outputs, self.n_steps))
        self._psd = np.zeros((self.psd_steps.size, self.n_outputs, int(self._node_offset[-1])))

    def add(self, step: int, y: np.ndarray, columns=None) -> None:
        """Accumulate the pseudo outputs ``y`` (n_out × len(columns)) of ``step``."""
        y = np.asarray(y)
        power = y.real**2 + y.imag**2 if np.iscomplexobj(y) else y * y
        to_variance = self._to_variance if columns is None else self._to_variance[columns]
        # einsum, not matmul: numpy's BLAS in a step callback would contend with the
        # engine's (scipy's) BLAS threads (see tbsym.solve.engine.newmark_kernels.gemm).
        self.variance[:, :, step] += np.einsum("oj,jg->go", power, to_variance)
        slot = self._psd_slot.get(int(step))
        if slot is not None:
            to_psd = self._to_psd if columns is None else self._to_psd[columns]
            # (n_out × ncols) @ (ncols × nodes of all groups), via the sparse transpose product
            self._psd[slot] += (to_psd.T @ power.T).T

    def variance_of(self, group: int) -> np.ndarray:
        """(n_out, nt) σ²(t) of one group (unit²)."""
        return self.variance[group]

    def psd_of(self, group: int) -> np.ndarray:
        """(n_out, nω_g, n_psd) S_yy(ω_k, t) of one group on its own grid (unit²·s/rad)."""
        nodes = slice(int(self._node_offset[group]), int(self._node_offset[group + 1]))
        return np.moveaxis(self._psd[:, :, nodes], 0, -1)


def union_psd(nodes: dict[str, np.ndarray], psd: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """PSDs of every source on the union of the sources' grid nodes (``nodes[name]``, rad/s),
    (n_source, n_out, nω, ntp): exact on a source's own nodes, linearly interpolated between them,
    zero outside its band. ``psd[name]`` (n_out, n_nodes, ntp) on the source's own nodes."""
    omega = np.unique(np.concatenate(list(nodes.values())))
    out = []
    for name, own in nodes.items():
        values = psd[name]
        if own.size == omega.size and np.array_equal(own, omega):
            out.append(values)
            continue
        inside = (omega >= own[0]) & (omega <= own[-1])
        moved = np.moveaxis(values, 1, -1)  # (n_out, ntp, n_nodes)
        flat = moved.reshape(-1, own.size)
        interp = np.array([np.interp(omega, own, row) for row in flat]).reshape(*moved.shape[:-1], omega.size)
        interp[..., ~inside] = 0.0
        out.append(np.moveaxis(interp, -1, 1))
    return omega, np.array(out)


def pem_response(accumulator: PseudoResponseAccumulator, time: np.ndarray, outputs: Sequence[str],
                 units: Sequence[str], mean: np.ndarray | None = None, **fields) -> RandomResponse:
    """The :class:`~tbsym.solve.io.results.RandomResponse` (method "pem") of an accumulated run on
    ``time`` (s): a source per group, its variances, and its PSDs on the union of the groups'
    grids (:func:`union_psd`) at the kept steps; ``mean`` (n_out, nt) the deterministic mean
    (zero if None); ``fields`` the response's other fields (``case_text``, ``attrs``, …)."""
    time = np.asarray(time, dtype=float)
    names = accumulator.group_names
    psd_fields = {}
    if accumulator.psd_steps.size:
        omega, psd = union_psd({name: g.omega for name, g in zip(names, accumulator.grids)},
                               {name: accumulator.psd_of(i) for i, name in enumerate(names)})
        psd_fields = {"omega": omega, "psd_time": time[accumulator.psd_steps], "psd": psd}
    return RandomResponse(
        time=time, sources=names, outputs=tuple(outputs), units=tuple(units),
        variance=accumulator.variance,
        mean=np.zeros((len(outputs), time.size)) if mean is None else mean,
        method="pem", **psd_fields, **fields,
    )


def psd_steps_for(t: np.ndarray, psd_times) -> np.ndarray:
    """Indices of the grid times ``t`` (s) nearest to each requested time (s)."""
    requested = np.atleast_1d(np.asarray(psd_times, dtype=float))
    dt = t[1] - t[0]
    outside = requested[(requested < t[0] - 0.5 * dt) | (requested > t[-1] + 0.5 * dt)]
    if outside.size or not np.all(np.isfinite(requested)):
        raise InputError(
            f"psd_times {requested.tolist()}: expected finite times within [{t[0]:.6g}, {t[-1]:.6g}] s"
        )
    return nearest_steps(t, requested)


def nearest_steps(t: np.ndarray, times) -> np.ndarray:
    """Indices of the uniform grid times ``t`` (s) nearest to ``times`` (s), clipped to the grid."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    return np.clip(np.rint((np.asarray(times, dtype=float) - t[0]) / dt).astype(int), 0, t.size - 1)


class _ModulatedPseudoLoads:
    """A LinearSystem: ``system``'s matrices, loads ``B(t)·g(t)·A·e^{iω_j t}`` as columns."""

    def __init__(self, system, pattern, modulation, amplitudes, column_omega, m):
        self._system = system
        self.n_dof = int(system.n_dof)
        self.time_invariant = bool(getattr(system, "time_invariant", False))
        self._pattern = pattern
        self._modulation = modulation
        self._amplitudes = amplitudes
        self._omega = column_omega
        self._m = m

    def matrices(self, t):
        return self._system.matrices(t)

    def pattern_at(self, t) -> np.ndarray:
        pattern = np.asarray(self._pattern(t) if callable(self._pattern) else self._pattern, dtype=float)
        if pattern.ndim == 1:
            pattern = pattern[:, None]
        if pattern.shape != (self.n_dof, self._m):
            raise InputError(
                f"load_patterns at t = {t:.6g} s: shape {pattern.shape}: expected ({self.n_dof}, {self._m})"
            )
        return pattern

    def coefficients_at(self, t) -> np.ndarray:
        phase = np.exp(1j * self._omega * t)
        coefficients = self._amplitudes * phase
        if self._modulation is not None:
            g = np.asarray(self._modulation(t), dtype=float)
            if g.ndim == 0:
                coefficients *= float(g)
            elif g.shape == (self._m,):
                coefficients *= g[:, None]
            else:
                raise InputError(f"modulation at t = {t:.6g} s: shape {g.shape}: expected a scalar or ({self._m},)")
            if not np.all(np.isfinite(g)):
                raise InputError(f"modulation at t = {t:.6g} s is NaN or inf: expected finite values")
        return coefficients

    def loads(self, t):
        return FactoredLoad(self.pattern_at(t), self.coefficients_at(t))


def pem_modulated(
    system,
    load_patterns,
    psd_matrix,
    modulation: Callable[[float], float | np.ndarray] | None,
    grid: FrequencyGrid,
    t_grid,
    outputs,
    *,
    steady_state_start: bool = False,
    psd_times: Sequence[float] = (),
    gamma: float = 0.5,
    beta: float = 0.25,
    precision: str = "double",
    output_names: Sequence[str] | None = None,
) -> RandomResponse:
    """PEM for ``f(t) = B(t)·g(t)·x(t)`` on a linear (time-varying) system, from rest or steady state.

    system: anything with ``n_dof`` and ``matrices(t) -> (M, C, K)`` (kg, N·s/m,
        N/m), e.g. a ConstantSystem or CallbackSystem (its loads are ignored).
    load_patterns: B (n_dof × m), force per unit excitation component (N per
        unit of x), or a callable ``t -> B``.
    psd_matrix: two-sided PSD matrix of x, callable ``omega_array -> (nω, m, m)``
        (or (nω,) for m = 1) or the sampled array (unit²·s/rad).
    modulation: g(t), dimensionless, a callable returning a scalar or one
        value per component (m,), or None for g = 1.
    grid: frequency nodes and weights (see :mod:`tbsym.solve.engine.frequency`).
    t_grid: uniform times (s) of the Newmark run.
    outputs: :class:`OutputMatrices` (fast: fused into the engine's product), a
        stacked (n_out × 3·n_dof) matrix on ``[u; v; a]``, or a callable
        ``(t, u, v, a) -> (n_out × ncols)`` (general, two extra state passes
        per step). Time-varying output rows: drive :func:`newmark` with
        ``outputs=callable`` and a :class:`PseudoResponseAccumulator` directly.
    steady_state_start: start every pseudo response in its harmonic steady
        state on the system at ``t_grid[0]`` instead of from rest.
    psd_times: times (s) at which S_yy(ω, t) is returned.
    gamma, beta, precision: passed to :func:`~tbsym.solve.engine.engine.newmark`
        ("single" halves the cost of the per-step product for many columns).
    output_names: names of the output rows (default y0, y1, …; units are not known here).

    Returns a :class:`~tbsym.solve.io.results.RandomResponse` (method "pem", one source named
    "total"; zero mean): ``total_variance()`` (n_out, nt), ``psd`` (1, n_out, nω, n_psd).
    """
    t, _ = validate_time_grid(t_grid)
    n = int(system.n_dof)
    first_pattern = np.asarray(load_patterns(t[0]) if callable(load_patterns) else load_patterns, dtype=float)
    if first_pattern.ndim == 1:
        first_pattern = first_pattern[:, None]
        if not callable(load_patterns):
            load_patterns = first_pattern
    if first_pattern.ndim != 2 or first_pattern.shape[0] != n:
        raise InputError(f"load_patterns shape {first_pattern.shape}: expected ({n}, m)")
    m = first_pattern.shape[1]
    psd_values = sample_psd_matrix(psd_matrix, grid.omega, m)
    column_frequency, amplitudes = pseudo_excitation_amplitudes(psd_values)
    column_omega = grid.omega[column_frequency]

    stacked_outputs = not callable(outputs) or isinstance(outputs, OutputMatrices)
    if isinstance(outputs, OutputMatrices):
        output_rows = outputs
    elif stacked_outputs:
        output_rows = OutputMatrices.from_stacked(outputs, n)
    n_out = output_rows.n_outputs() if stacked_outputs else None
    steps = np.unique(psd_steps_for(t, psd_times)) if np.size(psd_times) else np.zeros(0, dtype=int)

    if column_frequency.size == 0:
        if n_out is None:
            raise InputError("pem_modulated: zero-intensity excitation with callable outputs; "
                             "give OutputMatrices to get zero results")
        accumulator = PseudoResponseAccumulator(grid, column_frequency, n_out, t.size, psd_steps=steps,
                                                group_names=("total",))
        return _modulated_response(accumulator, t, output_names)

    pseudo_system = _ModulatedPseudoLoads(system, load_patterns, modulation, amplitudes, column_omega, m)
    u0 = v0 = None
    if steady_state_start:
        M, C, K = system.matrices(t[0])
        loads0 = pseudo_system.pattern_at(t[0]) @ pseudo_system.coefficients_at(t[0])
        u0, v0, _ = harmonic_steady_state(M, C, K, loads0, column_omega)

    accumulators = []

    def make_accumulator(rows: int) -> PseudoResponseAccumulator:
        accumulator = PseudoResponseAccumulator(grid, column_frequency, rows, t.size, psd_steps=steps,
                                                group_names=("total",))
        accumulators.append(accumulator)
        return accumulator

    if stacked_outputs:
        accumulator = make_accumulator(n_out)
        newmark(pseudo_system, t, u0, v0, outputs=output_rows,
                observe_outputs=lambda step, _t, y: accumulator.add(step, y), gamma=gamma, beta=beta,
                precision=precision)
    else:
        def observe(step, t_now, u, v, a):
            y = np.asarray(outputs(t_now, u, v, a))
            if not accumulators:
                make_accumulator(y.shape[0])
            accumulators[0].add(step, y)

        newmark(pseudo_system, t, u0, v0, observe=observe, gamma=gamma, beta=beta, precision=precision)
    return _modulated_response(accumulators[0], t, output_names)


def _modulated_response(accumulator: PseudoResponseAccumulator, t: np.ndarray, output_names) -> RandomResponse:
    n_out = accumulator.n_outputs
    names = tuple(output_names) if output_names is not None else tuple(f"y{i}" for i in range(n_out))
    if len(names) != n_out:
        raise InputError(f"output_names: {len(names)} names for {n_out} outputs")
    return pem_response(accumulator, t, names, ("",) * n_out,
                        attrs={"n_columns": int(accumulator.column_frequency.size)})
