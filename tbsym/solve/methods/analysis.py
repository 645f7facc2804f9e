"""Train–bridge analyses on the batched engine: the gravity mean and the pseudo-excitation method.

PEM (Sect. 4): every frequency node of every source gives pseudo-excitation columns
(earthquake: two eigenpairs of the 2×2 lateral–vertical PSD matrix per ω, Eq. 20/27; irregularity:
one column per component per ω, Eqs. 32–33). All columns of a run are integrated together; per
output and source the time-dependent PSD is ``S(ω_k, t) = Σ |ỹ|²`` over the columns of node k
(Eqs. 31, 39) and ``σ²(t) = 2·Σ_k w_k·S(ω_k, t)`` with the grid's quadrature weights (Eq. 42,
two-sided PSD). Irregularity columns start in their steady state on rigid ground (docs/model.md §8)
unless ``steady_start`` is False; earthquake columns start from rest (g_e(0) = 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.harmonic import discrete_frequency, harmonic_steady_state
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.solve.excitation.inputs import NoInput, PseudoEarthquake, PseudoIrregularity
from tbsym.solve.methods.pem import psd_steps_for
from tbsym.solve.methods.pseudo import PseudoProblem
from tbsym.solve.model.response import Output, TrainBridgeProblem


@dataclass
class Source:
    """One random source of a PEM run: its columns, its grid and each column's grid node."""

    name: str
    inputs: object
    grid: FrequencyGrid
    node: np.ndarray  # (ncols,) index into grid.omega of each column
    steady_start: bool


@dataclass
class PemRun:
    """Raw PEM output: per source the variance history and PSDs at the kept times."""

    time: np.ndarray  # (nt,) s
    psd_time: np.ndarray  # (ntp,) s
    sources: list[Source]
    variance: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n_out, nt)
    psd: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n_out, n_nodes, ntp)
    n_columns: int = 0  # pseudo-excitation columns (the gravity column not counted)
    mean: np.ndarray | None = None  # (n_out, nt) deterministic mean (gravity) response


def earthquake_source(ground_motion, bridge, grid: FrequencyGrid, spatial=None, truncation: float = 1e-3) -> Source:
    """Pseudo-earthquake columns on the nodes of ``grid`` (rad/s).

    Coherent input with wave passage (``spatial`` None): the two eigenpairs of the 2×2
    lateral–vertical PSD matrix per ω (Eq. 20). Spatially varying input (a
    :class:`~tbsym.solve.excitation.coherency.SpatialGroundMotion`): the eigenpairs of the 2N × 2N matrix
    of all foundations that carry 1 − ``truncation`` of its variance at each ω.
    """
    if spatial is None:
        lam, vectors = ground_motion.pseudo_factors(grid.omega)  # (nω, 2), (nω, 2, 2)
        amplitude = np.sqrt(np.clip(lam, 0.0, None))[:, None, :] * vectors  # (nω, c, m)
        node, pair = np.nonzero(lam > 0.0)  # a zero eigenvalue gives a column of zeros
        columns = PseudoEarthquake.wave_passage(
            grid.omega[node],
            amplitude[node, :, pair].T,  # (2, k)
            ground_motion.lags(bridge.foundation_x),
            ground_motion.modulation,
        )
        return Source("earthquake", columns, grid, node, steady_start=False)
    factors = spatial.pseudo_factors(grid.omega, truncation)
    node, pair = np.nonzero(np.arange(factors.amplitudes.shape[-1])[None, :] < factors.counts[:, None])
    columns = PseudoEarthquake(
        grid.omega[node],
        np.moveaxis(factors.amplitudes[node, :, :, pair], 0, -1),  # (N, 2, k), phases included
        spatial.lags(),
        spatial.modulation,
    )
    return Source("earthquake", columns, grid, node, steady_start=False)


def irregularity_source(irregularity, train, grid: FrequencyGrid, steady_start: bool = True) -> Source:
    """Pseudo-irregularity columns (ω_k, component m) on the nodes of ``grid`` (rad/s)."""
    psd = irregularity.psd_time(grid.omega, train.speed)  # (nω, 3)
    node, component = np.nonzero(psd > 0.0)
    columns = PseudoIrregularity(
        omega=grid.omega[node],
        component=component,
        amplitude=np.sqrt(psd[node, component]),
        wheelset_lag=train.wheelset_lag,
    )
    return Source("irregularity", columns, grid, node, steady_start=steady_start)


def _initial_state(problem, sources: list[Source], slices: list[slice], t_grid: np.ndarray,
                   gamma: float = 0.5, beta: float = 0.25):
    """Rest for earthquake columns, harmonic steady state for irregularity columns: the steady
    state of the Newmark recurrence itself (:func:`~tbsym.solve.engine.harmonic.discrete_frequency`)."""
    n, k = problem.n_dof, problem.n_columns
    u0 = np.zeros((n, k), dtype=complex)
    v0 = np.zeros_like(u0)
    t0, dt = t_grid[0], t_grid[1] - t_grid[0]
    F0 = None
    for columns, source in zip(slices, sources):
        if not source.steady_start:
            continue
        if F0 is None:
            F0 = problem.loads(t0).copy()
            M, C, K = problem.matrices(t0)
        omega = discrete_frequency(source.inputs.omega, dt, gamma, beta)
        u, v, _ = harmonic_steady_state(M, C, K, F0[:, columns], omega)
        u0[:, columns], v0[:, columns] = u, v
    return u0, v0


def pem(
    system: TrainBridgeSystem,
    sources: list[Source],
    outputs: list[Output],
    t_grid: np.ndarray,
    psd_times: np.ndarray,
    ve: float = np.inf,
    progress=None,
    gamma: float = 0.5,
    beta: float = 0.25,
    precision: str = "double",
) -> PemRun:
    """Run all pseudo-excitation columns of ``sources`` together and reduce to PSD and variance.

    ``t_grid`` uniform times (s); ``psd_times`` (s) the times whose PSDs are kept (nearest step);
    ``ve`` apparent wave velocity (m/s); ``gamma``, ``beta`` the Newmark parameters;
    ``precision`` of the engine's product ("double" or "single", see :func:`newmark`).
    ``progress(step, n_steps)`` is called every step if given. The run also carries the gravity
    column: ``PemRun.mean`` (n_out, nt) is the deterministic mean response, from static
    equilibrium at ``t_grid[0]``.
    """
    by_name = {s.name: s for s in sources}
    eq, irr = by_name.get("earthquake"), by_name.get("irregularity")
    problem = PseudoProblem(system, eq.inputs if eq else None, irr.inputs if irr else None, ve=ve, gravity=True)
    ordered = [s for s in (eq, irr) if s is not None]
    slices = [problem.eq_columns, problem.irr_columns][: len(ordered)] if eq else [problem.irr_columns]
    # the nearest steps, a time outside the run refused as in pem_modulated
    keep_steps = np.unique(psd_steps_for(t_grid, psd_times)) if np.size(psd_times) else np.zeros(0, dtype=int)
    run = PemRun(time=t_grid, psd_time=t_grid[keep_steps], sources=ordered, n_columns=problem.n_columns - 1,
                 mean=np.zeros((len(outputs), t_grid.size)))
    gravity = problem.gravity_column
    reducers = []
    for columns, source in zip(slices, ordered):
        # columns are sorted by grid node: the PSD at a node is a segment sum of |ỹ|²
        starts = np.flatnonzero(np.r_[True, np.diff(source.node) != 0])
        nodes = source.node[starts]
        reducers.append((columns, starts, nodes, 2.0 * source.grid.weights))
        run.variance[source.name] = np.zeros((len(outputs), t_grid.size))
        run.psd[source.name] = np.zeros((len(outputs), source.grid.size, keep_steps.size))
    keep_index = {int(s): i for i, s in enumerate(keep_steps)}
    quasi_rows = problem.quasi_static_rows(outputs)
    quantity = np.array([o.quantity for o in outputs])
    has_quasi = bool(np.any(quasi_rows))

    has_wheels = any(o.wheel_weights is not None for o in outputs)

    def observe(step, t, y):
        offset = problem.mean_offset(outputs, t) if has_wheels else static_offset
        run.mean[:, step] = y[:, gravity].real + offset
        if has_quasi:
            y = y + problem.quasi_static_outputs(quasi_rows, quantity, t)
        if has_wheels:
            y = y + problem.wheel_input_outputs(outputs, t)
        power = y.real**2 + y.imag**2
        for (columns, starts, nodes, w2), source in zip(reducers, ordered):
            psd = np.zeros((len(outputs), source.grid.size))
            psd[:, nodes] = np.add.reduceat(power[:, columns], starts, axis=1)
            run.variance[source.name][:, step] = psd @ w2
            if step in keep_index:
                run.psd[source.name][:, :, keep_index[step]] = psd
        if progress is not None:
            progress(step, t_grid.size)

    u0, v0 = _initial_state(problem, ordered, slices, t_grid, gamma, beta)
    M, C, K = problem.matrices(t_grid[0])
    problem.gravity_reference = np.linalg.solve(K, problem.system.gravity_load(problem.at(t_grid[0])[1]))
    rows = problem.output_matrices(outputs)
    static_offset = None if has_wheels else problem.mean_offset(outputs, t_grid[0])
    newmark(problem, t_grid, u0, v0, outputs=rows, observe_outputs=observe,
            gamma=gamma, beta=beta, precision=precision)
    return run


def mean_response(system: TrainBridgeSystem, outputs: list[Output], t_grid: np.ndarray,
                  gamma: float = 0.5, beta: float = 0.25) -> np.ndarray:
    """Deterministic response to gravity (n_out, nt), from static equilibrium at t_grid[0]."""
    problem = TrainBridgeProblem(system, [NoInput()], gravity=True)
    M, C, K = problem.matrices(t_grid[0])
    u0 = np.linalg.solve(K, problem.loads(t_grid[0]).real)
    history = np.zeros((len(outputs), t_grid.size))

    def observe(step, t, u, v, a):
        history[:, step] = problem.evaluate(outputs, t, u, v, a).real[:, 0]

    newmark(problem, t_grid, u0, None, observe, gamma=gamma, beta=beta)
    return history
