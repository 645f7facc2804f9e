"""Train–bridge analyses on the batched engine: the pseudo-excitation method and the gravity mean.

PEM (Sect. 4): every frequency node of every source gives pseudo-excitation columns
(:meth:`RandomSource.pseudo_inputs <tbsym.solve.excitation.sources.RandomSource.pseudo_inputs>`;
the earthquake two eigenpairs of the 2×2 lateral–vertical PSD matrix per ω, Eq. 20/27, the
irregularity one column per component per ω, Eqs. 32–33). All columns of a run are integrated
together with the gravity column (:class:`~tbsym.solve.methods.problem.TrainBridgeProblem`); per
output and source the time-dependent PSD is ``S(ω_k, t) = Σ |ỹ|²`` over the columns of node k
(Eqs. 31, 39) and ``σ²(t) = 2·Σ_k w_k·S(ω_k, t)`` with the grid's quadrature weights (Eq. 42,
two-sided PSD), reduced by the one PEM reducer
(:class:`~tbsym.solve.methods.pem.PseudoResponseAccumulator`). A source's columns start in their
steady state (the steady state of the Newmark recurrence itself) when its ``steady_start`` says so,
else from rest.
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.solve.engine.harmonic import carrier_frequency, discrete_frequency, harmonic_steady_state
from tbsym.solve.engine.prefetch import prefetch_pays
from tbsym.solve.excitation.sources import RandomSource
from tbsym.solve.io.results import RandomResponse
from tbsym.solve.methods.pem import PseudoResponseAccumulator, pem_response, psd_steps_for
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.model.output_evaluator import OutputEvaluator
from tbsym.solve.model.response import Output


def steady_start_state(problem: TrainBridgeProblem, omega_of, steady: list[slice], t_grid: np.ndarray,
                       gamma: float = 0.5, beta: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Initial (u0, v0) (n_dof, n_columns): rest, except the harmonic steady state at t_grid[0] of
    the columns in ``steady`` (slices of harmonic columns sampled in time at ``omega_of[i]``,
    rad/s), the steady state of the Newmark recurrence itself
    (:func:`~tbsym.solve.engine.harmonic.discrete_frequency`)."""
    u0 = np.zeros((problem.n_dof, problem.n_columns), dtype=problem.dtype)
    v0 = np.zeros_like(u0)
    if steady:
        t0, dt = t_grid[0], t_grid[1] - t_grid[0]
        F0 = problem.loads(t0).copy()
        M, C, K = problem.matrices(t0)
        for columns, omega in zip(steady, omega_of):
            u, v, _ = harmonic_steady_state(M, C, K, F0[:, columns], discrete_frequency(omega, dt, gamma, beta))
            u0[:, columns], v0[:, columns] = u, v
    return u0, v0


def pem(
    system: TrainBridgeSystem,
    sources: list[RandomSource],
    grids: list[FrequencyGrid],
    outputs: list[Output],
    t_grid: np.ndarray,
    psd_times: np.ndarray,
    progress=None,
    gamma: float = 0.5,
    beta: float = 0.25,
    precision: str = "double",
    prewarp: bool = True,
    structure: str = "auto",
    prefetch: bool | None = None,
) -> RandomResponse:
    """Run the pseudo-excitation columns of ``sources`` (each on its grid of ``grids``, rad/s)
    together and reduce them to PSDs and variances.

    ``t_grid`` uniform times (s); ``psd_times`` (s) the times whose PSDs are kept (nearest step);
    ``gamma``, ``beta`` the Newmark parameters; ``precision`` of the engine's product ("double"
    or "single", see :func:`newmark`); ``prewarp``: sample every harmonic column at its
    :func:`~tbsym.solve.engine.harmonic.carrier_frequency`, so that the recurrence answers it with
    the transfer function at its own ω (else at (2/Δt)·tan(ωΔt/2)); ``structure`` the engine's
    ("auto": the uncoupled parts multiplied apart, "dense": the reference); ``prefetch`` the
    engine's (None: where :func:`~tbsym.solve.engine.prefetch.prefetch_pays`).
    ``progress(step, n_steps)`` is called every step if given. Returns a RandomResponse (method "pem") whose ``mean`` (n_out, nt) is the
    deterministic gravity response from static equilibrium at ``t_grid[0]``; its attrs hold
    ``n_columns`` (pseudo excitations, the gravity column not counted).
    """
    columns = [source.pseudo_inputs(system, grid.omega) for source, grid in zip(sources, grids)]
    dt = float(t_grid[1] - t_grid[0])
    sampled = []  # each input set's frequencies in time (rad/s)
    for (inputs, node), grid in zip(columns, grids):
        omega = grid.omega[node]
        if prewarp and hasattr(inputs, "carrier"):
            inputs.carrier = carrier_frequency(omega, dt, gamma, beta)
            omega = inputs.carrier
        sampled.append(omega)
    problem = TrainBridgeProblem(system, [inputs for inputs, _ in columns], gravity=True, precision=precision)
    evaluator = OutputEvaluator(system, outputs)
    keep_steps = np.unique(psd_steps_for(t_grid, psd_times)) if np.size(psd_times) else np.zeros(0, dtype=int)
    n_pseudo = problem.n_input_columns
    accumulator = PseudoResponseAccumulator(
        grids, np.concatenate([node for _, node in columns]) if columns else np.zeros(0, dtype=int),
        len(outputs), t_grid.size, column_group=np.repeat(np.arange(len(sources)), [n.size for _, n in columns]),
        n_groups=len(sources), psd_steps=keep_steps, group_names=[s.name for s in sources],
    )
    mean = np.zeros((len(outputs), t_grid.size))
    gravity = problem.gravity_column
    varying = evaluator.time_varying

    def terms(step, t):  # what the outputs add at t besides the state's response
        return problem.mean_offset(evaluator, t) if varying else static_offset, problem.input_outputs(evaluator, t)

    def observe(step, t, y, terms):
        offset, extra = terms
        mean[:, step] = y[:, gravity].real + offset
        pseudo = y[:, :n_pseudo]
        if extra is not None:
            pseudo = pseudo + extra[:, :n_pseudo]
        accumulator.add(step, pseudo)
        if progress is not None:
            progress(step, t_grid.size)

    problem.start(float(t_grid[0]))
    steady = [(slc, omega) for slc, omega, source in zip(problem.column_slices, sampled, sources)
              if source.steady_start]
    u0, v0 = steady_start_state(problem, [omega for _, omega in steady], [slc for slc, _ in steady], t_grid,
                                gamma, beta)
    static_offset = None if varying else problem.mean_offset(evaluator, float(t_grid[0]))
    newmark(problem, t_grid, u0, v0, outputs=problem.output_rows(evaluator), observe_outputs=observe,
            output_terms=terms, gamma=gamma, beta=beta, precision=precision, structure=structure,
            prefetch=prefetch_pays() if prefetch is None else prefetch)
    return pem_response(accumulator, t_grid, [o.name for o in outputs], [o.unit for o in outputs], mean,
                        attrs={"n_columns": int(n_pseudo)})


def mean_response(system: TrainBridgeSystem, outputs: list[Output], t_grid: np.ndarray,
                  gamma: float = 0.5, beta: float = 0.25) -> np.ndarray:
    """Deterministic response to gravity (n_out, nt), from static equilibrium at t_grid[0]."""
    problem = TrainBridgeProblem(system, [], gravity=True)
    evaluator = OutputEvaluator(system, outputs)
    problem.start(float(t_grid[0]))
    history = np.zeros((len(outputs), t_grid.size))

    def observe(step, t, y):
        history[:, step] = y[:, 0] + problem.mean_offset(evaluator, t)

    newmark(problem, t_grid, None, None, outputs=problem.output_rows(evaluator), observe_outputs=observe,
            gamma=gamma, beta=beta)
    return history
