"""Monte Carlo chunks: the plan every chunk shares, the chunks' size and width, one chunk integrated as one engine run.

A chunk of samples is one run of the batched Newmark engine on the model and time axis of the
case's PEM run (:class:`McPlan`), its input sets the seeded samples of
:mod:`tbsym.solve.methods.montecarlo_samples` and the gravity mean one more column (:class:`ChunkProblem`).

Columns and sources
-------------------
A chunk of c samples is one engine run: the c earthquake samples, then the c irregularity samples
(the case's sources), each source block padded with zero columns to the run width (below). A
column is the response to one source alone, so the per-source SDs come out of the same run, and
the response of sample i to both sources is the sum of its two columns (linear system, independent
sources): its ensemble variance is the combined result (``RandomResponse.combined_variance``),
estimated from the same samples, not as the sum of the per-source estimates.

Start of a sample
-----------------
Earthquake columns start from rest (g_e(0) = 0), as PEM's do. Irregularity columns start in their
steady state on rigid ground, as PEM's (docs/model.md §8), unless the case sets ``steady_start =
false``. A profile is a finite sum of spectral lines ``r_c(x) = Re Σ_n z_cn·e^{iΩ_n x}``
(z = A − iB), so at t0 its load is a sum of harmonics e^{iω_n t} (ω_n = Ω_n·V), and the steady state
of the system frozen at t0 is exactly the superposition of one harmonic steady state per line and
component: with the complex response ``U_cn`` to a unit line (every wheelset q reading
``e^{iΩ_n x_q}``), ``u0 = Re Σ z_cn·U_cn`` and ``v0 = Re Σ z_cn·iω̃_n·U_cn``. As for PEM's columns
it is the steady state of the Newmark recurrence itself (average acceleration: ``U = H(ω̃)·F``,
ω̃ = (2/Δt)·tan(ωΔt/2)), so the samples stay exactly stationary while the train is on rigid
ground, with no ringing at the scheme's period error. The ``U_cn`` are
computed once per run (:func:`irregularity_steady_gains`) and map a sample's line coefficients to
its initial state by one matrix product. While the train is off the bridge the coupled matrices
split into independent blocks (the lateral and vertical planes of each vehicle, each bridge mode);
each block is solved alone (systems of at most 15 DOFs instead of the whole model), which is exact
and takes a fraction of a second.
Starting from rest earlier, on an extended lead-in, would only approach this state.

Reproducibility and memory
--------------------------
Chunks bound memory; their size follows from a memory budget (:data:`MEMORY_BUDGET_BYTES`) or is
given. The same seed gives bit-for-bit the same numbers whatever the chunk size, on any CPU,
because a sample meets the same floating-point operations in every chunking:

* every engine run has the same width, :func:`run_width` (a multiple of :data:`COLUMN_QUANTUM`
  samples fixed by N alone), and sample i always sits in column ``i mod width`` of its source's
  block (:func:`chunk_ranges` cuts the chunks at multiples of the width, so none wraps). BLAS
  kernels round a column's dot products in an order that depends on the product's shape and on
  the column's place in it (measured with OpenBLAS's Haswell sgemm on an AMD EPYC: a column of
  ``G @ X`` changes in its last bits when moved by any number of columns, 1 to 64, in a product
  of the same shape) but not on the values of the other columns, so a smaller chunk is padded
  with zero columns around its samples instead of run narrower or shifted — a smaller chunk
  saves memory, not time;
* inputs are evaluated element-wise (interpolation by ufuncs, profiles by sparse row products),
  never by width-dependent kernels;
* sums of squares are accumulated sample by sample in sample order; a sample's extremes are
  exact (max/min of the element-wise ``mean + y``;
  :class:`~tbsym.solve.methods.montecarlo_statistics.EnsembleSums`).

Two runs that differ in N (hence in width) agree to rounding only: relative differences of
order 1e-6 of an output's peak SD in single precision, 1e-13 in double.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.config.case import Case
from tbsym.solve.engine.engine import newmark
from tbsym.solve.excitation.ground_motion import DEFAULT_EARTHQUAKE_LINES
from tbsym.solve.engine.harmonic import discrete_frequency, harmonic_steady_state
from tbsym.solve.excitation.modulation import Unmodulated
from tbsym.solve.methods.montecarlo_samples import (
    LaggedGroundSamples,
    SampledIrregularity,
    SpatialGroundSamples,
    sampled_spatial_motion,
)
from tbsym.solve.model.response import TrainBridgeProblem, constant_output_rows, fill_wheel_rows, wheel_groups
from tbsym.solve.methods.runner import Model, build_model, frequency_grids, time_axis
from tbsym.solve.excitation.track_irregularity import DEFAULT_IRREGULARITY_LINES
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS

#: Working memory a chunk may use by default (bytes): sets the automatic chunk size.
MEMORY_BUDGET_BYTES = 2 << 30
#: Engine runs are a multiple of this many samples wide (all BLAS tiles full, see module notes).
COLUMN_QUANTUM = 64
#: Widest engine run (samples per source): wider runs amortise the per-step cost of the coupled
#: matrices and their factorisation over more samples.
MAX_RUN_SAMPLES = 1024
# Rows of n_dof per engine column: the stacked predictors [P; v; u] (3n), the product (n), the
# observed u and v (2n), the load block and the temporaries of the loads (about 4n).
_ENGINE_ROWS_PER_DOF = 10


def run_width(n_samples: int) -> int:
    """Samples per source in every engine run of an N-sample analysis: N rounded up to a multiple
    of :data:`COLUMN_QUANTUM`, at most :data:`MAX_RUN_SAMPLES`. It depends on N only, so that the
    chunk size cannot change the numbers."""
    return min(COLUMN_QUANTUM * math.ceil(n_samples / COLUMN_QUANTUM), MAX_RUN_SAMPLES)


# ------------------------------------------------------------------------------------------
# The analysis plan: model, time axis, sources, steady-start gains
# ------------------------------------------------------------------------------------------


@dataclass
class McPlan:
    """What every chunk of a Monte Carlo run shares: the model of the case, PEM's time axis (s),
    the sources (in the case's order), the wheelset positions' range over the run (m) and the
    steady-start gains (or None: irregularity columns start from rest)."""

    case: Case
    model: Model
    time: np.ndarray
    sources: tuple[str, ...]
    x_range: tuple[float, float]
    lead_steps: int = 2
    steady_gains: np.ndarray | None = None
    n_earthquake_lines: int = DEFAULT_EARTHQUAKE_LINES
    n_irregularity_lines: int = DEFAULT_IRREGULARITY_LINES

    @property
    def n_steps(self) -> int:
        return self.time.size - 1

    def bytes_per_sample(self) -> int:
        """Estimated memory (bytes) of one sample of a chunk: its inputs and output histories."""
        nt = self.time.size
        total = len(self.sources) * len(self.model.outputs) * nt * 8  # output histories
        if "earthquake" in self.sources:
            spatial = sampled_spatial_motion(self.case)
            processes = 1 if spatial is None else spatial.n_foundations  # one x, or one per foundation
            total += 2 * 3 * 2 * processes * (nt + self.lead_steps) * 8  # the samples and their time-major copy
        if "irregularity" in self.sources:
            step = self.case.irregularity.sample(1, 0, n_frequencies=self.n_irregularity_lines).grid_step
            n_nodes = int((self.x_range[1] - self.x_range[0]) / step) + 8
            total += 5 * 3 * 8 * n_nodes  # interpolation tables of orders 0…4, 3 components
            total += 2 * 3 * self.n_irregularity_lines * 8  # line coefficients (steady start)
        return int(total)

    def bytes_per_run(self, width: int) -> int:
        """Estimated memory (bytes) of an engine run ``width`` samples wide, besides the samples."""
        columns = len(self.sources) * width
        n = self.model.system.n_dof
        gains = 0 if self.steady_gains is None else self.steady_gains.nbytes
        return int(columns * 8 * _ENGINE_ROWS_PER_DOF * n + gains)


def plan_case(case: Case) -> McPlan:
    """The model, the time axis (the Δt of the PEM run of ``case``) and the sources of a run."""
    model = build_model(case)
    grids = frequency_grids(model)
    t = time_axis(model, max(grid.omega[-1] for grid in grids.values()))
    x = model.train.wheelset_x(t)
    x_range = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)
    sources = tuple(case.sources)
    ve = case.earthquake.apparent_velocity
    # the earthquake histories start early enough for the largest lag (foundations, wheelsets past them)
    largest_lag = max(model.bridge.length, x_range[1]) / ve if math.isfinite(ve) else 0.0
    lead_steps = int(math.ceil(largest_lag / (t[1] - t[0]))) + 2
    plan = McPlan(case, model, t, sources, x_range, lead_steps)
    if "irregularity" in sources and case.steady_start and model.train.n_vehicles:
        plan.steady_gains = irregularity_steady_gains(plan)
    return plan


def irregularity_steady_gains(plan: McPlan) -> np.ndarray:
    """Steady state at t0 of the system frozen there, per unit spectral line and component.

    Column ``c·n_lines + n`` answers the profile ``r_c(x) = e^{iΩ_n x}`` in component c (ry, rθ,
    rz) under every wheelset (Ω_n the sample lines, rad/m; ω_n = Ω_n·V), with the average-
    acceleration scheme the steady state of the discrete recurrence (PEM's start). Returns the real
    (2·n_dof, 2·3·n_lines) block ``[[Re U, Im U], [Re V, Im V]]`` of the displacement U (m or rad
    per unit profile) and velocity V = iω·U, so that a sample with line coefficients z = A − iB
    starts at ``[u0; v0] = gains @ [A; B]``.
    """
    case, system = plan.case, plan.model.system
    contact = system.contact(float(plan.time[0]), case.earthquake.apparent_velocity)
    matrices = system.matrices(contact)
    M, C, K = matrices.M, matrices.C, matrices.K
    Omega = case.irregularity.spectral_lines(plan.n_irregularity_lines)[0]  # (nf,) rad/m
    nv, nf = system.n_vehicles, Omega.size
    phase = np.exp(1j * Omega[None, None, :] * contact.x[..., None])  # (Nv, 4, nf)
    # (vehicle, wheelset, component read, component of the line, line)
    nc = N_WHEELSET_COORDINATES  # the irregularity components (ry, rθ, rz) are wheelset coordinates
    r = np.zeros((nv, N_WHEELSETS, nc, nc, nf), dtype=complex)
    for c in range(nc):
        r[:, :, c, c, :] = phase
    r = r.reshape(nv, N_CONTACT, nc * nf)
    omega = np.tile(Omega * case.speed, nc)  # rad/s, per column
    F = system.irregularity_load(matrices, r, r * (1j * omega), r * (-(omega**2)))
    # the steady state of the Newmark recurrence itself, as PEM's columns start
    omega = discrete_frequency(omega, float(plan.time[1] - plan.time[0]), case.newmark_gamma, case.newmark_beta)
    U = harmonic_steady_state(M, C, K, F, omega)[0]  # block by block where the system splits
    V = U * (1j * omega)
    return np.block([[U.real, U.imag], [V.real, V.imag]])


# ------------------------------------------------------------------------------------------
# One chunk of samples
# ------------------------------------------------------------------------------------------


@dataclass
class ChunkInputs:
    """Input sets (each ``width`` columns wide) and initial state (n_dof × columns; m, m/s) of a
    chunk of ``count`` samples; ``columns[source]`` the engine columns of its real samples."""

    input_sets: list
    u0: np.ndarray
    v0: np.ndarray
    columns: dict[str, slice]
    count: int


def chunk_ranges(n_samples: int, chunk: int, width: int) -> list[tuple[int, int]]:
    """``(first, count)`` of the chunks of an N-sample run: at most ``chunk`` samples each, cut at
    the multiples of ``width`` so that sample i can sit in column ``i mod width`` of every chunk
    that holds it (see the module notes)."""
    ranges, first = [], 0
    while first < n_samples:
        count = min(chunk, n_samples - first, width - first % width)
        ranges.append((first, count))
        first += count
    return ranges


def chunk_inputs(plan: McPlan, seed: int, first: int, count: int, width: int) -> ChunkInputs:
    """Samples ``first … first + count − 1`` of every source, each source padded to ``width``
    with sample i in column ``i mod width`` of its source's block (the chunk must not wrap)."""
    case, t = plan.case, plan.time
    n = plan.model.system.n_dof
    offset = first % width
    if offset + count > width:
        raise ValueError(f"chunk_inputs: samples {first}…{first + count - 1} wrap the run width {width}")
    input_sets, columns = [], {}
    u0 = np.zeros((n, width * len(plan.sources)))
    v0 = np.zeros_like(u0)
    for index, source in enumerate(plan.sources):
        start = index * width
        columns[source] = slice(start + offset, start + offset + count)
        if source == "earthquake":
            # the unmodulated process of the same samples, from the largest lag before t0 on
            dt = float(t[1] - t[0])
            times = t[0] + dt * np.arange(-plan.lead_steps, t.size)
            spatial = sampled_spatial_motion(case)
            if spatial is not None:  # one process per foundation, from the full 2N × 2N matrix
                samples = spatial.stationary().sample(times, count, seed, first, plan.n_earthquake_lines)
                histories = [np.ascontiguousarray(samples[q].transpose(1, 3, 2, 0))  # (N, nt, 2, count)
                             for q in ("displacement", "velocity", "acceleration")]
                del samples
                input_sets.append(SpatialGroundSamples(times[0], dt, histories, spatial.lags(),
                                                       spatial.modulation, width, offset))
                continue
            stationary = replace(case.earthquake, modulation=Unmodulated())
            samples = stationary.sample(times, [0.0], count, seed, first, plan.n_earthquake_lines)
            histories = [np.ascontiguousarray(samples[q][:, 0].transpose(2, 1, 0))  # (nt, 2, count)
                         for q in ("displacement", "velocity", "acceleration")]
            del samples
            input_sets.append(LaggedGroundSamples(times[0], dt, histories, case.earthquake.modulation, width,
                                                  offset))
            continue
        profiles = case.irregularity.sample(count, seed, first, plan.n_irregularity_lines)
        profiles.prepare(*plan.x_range)
        input_sets.append(SampledIrregularity(profiles, case.speed, width, offset))
        if plan.steady_gains is not None:
            series = profiles.series  # rows 3s + c: sample s, component c; columns: lines
            coefficients = np.zeros((plan.steady_gains.shape[1], width))
            half = coefficients.shape[0] // 2
            live = slice(offset, offset + count)
            coefficients[:half, live] = series.cos_amplitude.reshape(count, -1).T
            coefficients[half:, live] = series.sin_amplitude.reshape(count, -1).T
            state = plan.steady_gains @ coefficients  # fixed width: see the module notes
            u0[:, start : start + width] = state[:n]
            v0[:, start : start + width] = state[n:]
    return ChunkInputs(input_sets, u0, v0, columns, count)


class ChunkProblem:
    """Engine problem of a chunk: the samples' :class:`~tbsym.solve.model.response.TrainBridgeProblem`
    and one last column under gravity alone, whose response is the deterministic mean.

    As PEM's gravity column, it is integrated about the static state ``u_s`` at t0 (load
    ``F_g(t) − K(t)·u_s``: small numbers, accurate in single precision too); the mean of an output
    is its value at ``u_s`` plus the column's response. Riding along costs one column instead of a
    separate run (which costs as much per step as the coupled matrices and their factorisation).
    """

    def __init__(self, problem: TrainBridgeProblem, outputs):
        self.problem = problem
        self.system = problem.system
        self.n_dof = problem.n_dof
        self.n_columns = problem.n_columns + 1
        self.outputs = list(outputs)
        self.rows = constant_output_rows(self.system, self.outputs)  # (3, n_out, n_dof)
        self.groups = wheel_groups(self.outputs)
        self.reference = None

    def start(self, t0: float) -> None:
        """The static state under gravity at t0 (the reference of the gravity column)."""
        _, matrices = self.problem.at(t0)
        self.reference = np.linalg.solve(matrices.K, self.system.gravity_load(matrices))

    def matrices(self, t: float):
        return self.problem.matrices(t)

    def loads(self, t: float) -> np.ndarray:
        _, matrices = self.problem.at(t)
        gravity = self.system.gravity_load(matrices) - matrices.K @ self.reference
        return np.hstack([self.problem.loads(t), gravity[:, None]])

    def evaluate(self, t: float, u, v, a) -> tuple[np.ndarray, np.ndarray]:
        """Outputs of the samples (n_out, columns) and the mean (n_out,) at t (s)."""
        k = self.problem.n_columns
        y = self.problem.evaluate(self.outputs, t, u[:, :k], v[:, :k], a[:, :k])
        rows, static = self.rows, 0.0
        if self.groups:  # wheel-force rows follow the contact; their static part rides along
            rows = self.rows.copy()
            static = fill_wheel_rows(self.system, self.problem.at(t)[0], self.groups, rows)
        mean = rows[0] @ (u[:, k] + self.reference) + rows[1] @ v[:, k] + rows[2] @ a[:, k] + static
        return y, mean


def run_chunk(plan: McPlan, inputs: ChunkInputs, progress=None, step_offset: int = 0,
              total_steps: int | None = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Integrate one chunk: per source the outputs (count, n_out, nt) of its samples, and the
    gravity mean (n_out, nt), in the outputs' units."""
    case, t, outputs = plan.case, plan.time, plan.model.outputs
    problem = ChunkProblem(TrainBridgeProblem(plan.model.system, inputs.input_sets,
                                              ve=case.earthquake.apparent_velocity, dtype=float), outputs)
    problem.start(float(t[0]))
    histories = {source: np.empty((inputs.count, len(outputs), t.size)) for source in inputs.columns}
    mean = np.empty((len(outputs), t.size))
    total = t.size if total_steps is None else total_steps

    def observe(step, time, u, v, a):
        y, mean[:, step] = problem.evaluate(time, u, v, a)
        for source, columns in inputs.columns.items():
            histories[source][:, :, step] = y[:, columns].T
        if progress is not None:
            progress(step_offset + step, total)

    n = problem.n_dof
    u0 = np.hstack([inputs.u0, np.zeros((n, 1))])
    v0 = np.hstack([inputs.v0, np.zeros((n, 1))])
    newmark(problem, t, u0, v0, observe, gamma=case.newmark_gamma, beta=case.newmark_beta,
            precision=case.precision)
    return histories, mean


# ------------------------------------------------------------------------------------------
# Chunk size and run width
# ------------------------------------------------------------------------------------------


def _available_memory() -> int | None:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def chunk_plan(plan: McPlan, n_samples: int, chunk_size: int | None = None,
               memory_budget: int = MEMORY_BUDGET_BYTES) -> tuple[int, int]:
    """``(chunk, width)``: samples per chunk and per engine run (each source).

    Without ``chunk_size`` the chunk is the largest that fits ``memory_budget`` (bytes), at most the
    run width; a given ``chunk_size`` above the width is lowered to it. InputError if a given chunk
    needs more memory than is free.
    """
    width = run_width(n_samples)
    fixed = plan.bytes_per_run(width)
    per_sample = max(plan.bytes_per_sample(), 1)
    if chunk_size is None:
        return int(max(1, min(width, n_samples, (memory_budget - fixed) // per_sample))), width
    chunk = min(chunk_size, width, n_samples)
    needed = fixed + per_sample * chunk
    available = _available_memory()
    if available is not None and needed > available:
        raise InputError(
            f"chunk_size = {chunk_size}: a chunk of {chunk} samples needs about {needed / 2**30:.2f} GiB "
            f"but {available / 2**30:.2f} GiB are free; give a smaller chunk size or none (automatic)"
        )
    return chunk, width
