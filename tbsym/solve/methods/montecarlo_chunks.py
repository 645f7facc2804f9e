"""Monte Carlo chunks: the plan every chunk shares, the chunks' size and width, one chunk integrated as one engine run.

A chunk of samples is one run of the batched Newmark engine on the model and time axis of the
case's PEM run (:class:`McPlan`), its input sets the seeded samples of
:mod:`tbsym.solve.excitation.samples` (drawn by each source's sampler) and the gravity mean one
more column (:class:`~tbsym.solve.methods.problem.TrainBridgeProblem`).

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
computed once per run (:func:`steady_gains`) and map a sample's line coefficients to
its initial state by one matrix product. While the train is off the bridge the coupled matrices
split into independent blocks (the lateral and vertical planes of each vehicle, each bridge mode);
each block is solved alone (systems of at most 15 DOFs instead of the whole model), which is exact
and takes a fraction of a second.
Starting from rest earlier, on an extended lead-in, would only approach this state.

Reproducibility and memory
--------------------------
Chunks bound memory; their size follows from a memory budget (:data:`MEMORY_BUDGET_BYTES`) or is
given. Every sample's response is the same bit for bit whatever the chunk size, on any CPU,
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
* a sample's extremes are exact (max/min of the element-wise ``mean + y``;
  :class:`~tbsym.solve.methods.montecarlo_statistics.EnsembleSums`).

The sums of squares are accumulated a step at a time over a chunk's samples (the chunk reduced
as it marches, :func:`run_chunk_sums`) and the chunks' sums added in chunk order (each chunk may
run on another worker): the same chunk plan gives the same bits, another chunk size the same
numbers to rounding (a relative 1e-16 per chunk). Two runs that
differ in N (hence in width), or in the number of workers the width was chosen for
(:func:`chunk_plan`'s ``slots``), agree to rounding only: relative differences of order 1e-6 of
an output's peak SD in single precision, 1e-13 in double.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.config.case import Case
from tbsym.solve.config.sources import case_sources
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.harmonic import discrete_frequency, harmonic_steady_state
from tbsym.solve.engine.prefetch import prefetch_pays
from tbsym.solve.excitation.samples import READ_AHEAD_BYTES, SteppedReads
from tbsym.solve.excitation.sources import RandomSource, SourceSampler
from tbsym.solve.io.background import Background
from tbsym.solve.methods.montecarlo_statistics import EnsembleSums, StepwiseSums
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.methods.runner import Model, build_model, frequency_grids, time_axis
from tbsym.solve.model.output_evaluator import OutputEvaluator

#: Working memory a chunk may use by default (bytes): sets the automatic chunk size.
MEMORY_BUDGET_BYTES = 2 << 30
#: Steps of output histories gathered before they are written to the per-sample histories.
HISTORY_BLOCK_STEPS = 64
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
    the sources (in the model's order), their samplers and, for each steady-start sampler, the
    steady-start gains (:func:`steady_gains`; None where the samples start from rest).
    ``gains``: those gains, or the :class:`~tbsym.solve.io.background.Background` solving them
    (:attr:`steady_gains` waits for it)."""

    case: Case
    model: Model
    time: np.ndarray
    samplers: list[SourceSampler]
    gains: "list[np.ndarray | None] | Background"

    @property
    def steady_gains(self) -> list[np.ndarray | None]:
        """Per sampler its steady-start gains, (2·n_dof, 2L) (None: the samples start from rest)."""
        if isinstance(self.gains, Background):
            self.gains = self.gains.result()
        return self.gains

    @property
    def sources(self) -> tuple[str, ...]:
        """The names of the sources, in order."""
        return tuple(source.name for source in self.model.sources)

    @property
    def n_steps(self) -> int:
        return self.time.size - 1

    def bytes_per_sample(self) -> int:
        """Estimated memory (bytes) of one sample of a chunk reduced as it marches
        (:func:`run_chunk_sums`): its inputs, its outputs at a step per source and the running
        sums' five arrays per source and combined."""
        names = len(self.samplers) + (len(self.samplers) > 1)
        running = (len(self.samplers) + 5 * names) * len(self.model.outputs) * 8
        return int(running + sum(sampler.bytes_per_sample() for sampler in self.samplers))

    def with_case(self, case: Case) -> "McPlan":
        """This plan's model and time axis with the sources of ``case``, a case of the same
        model (another intensity or spectrum): no second model build, whose rounding would differ."""
        return _plan(case, replace(self.model, case=case, sources=case_sources(case)), self.time)

    def bytes_per_run(self, width: int) -> int:
        """Estimated memory (bytes) of an engine run ``width`` samples wide, besides the samples
        (with each sampler's two read-ahead blocks, :data:`~tbsym.solve.excitation.samples.READ_AHEAD_BYTES`
        each: the one served and the next, read in the background)."""
        columns = len(self.samplers) * width
        n = self.model.system.n_dof
        lines = [sampler.steady_lines for sampler in self.samplers if sampler.steady_lines is not None]
        gains = sum(2 * n * 2 * line.n_columns * 8 for line in lines)  # the (2n, 2L) float64 gains
        return int(columns * 8 * _ENGINE_ROWS_PER_DOF * n + gains + 2 * len(self.samplers) * READ_AHEAD_BYTES)


def plan_case(case: Case, sources: list[RandomSource] | None = None) -> McPlan:
    """The model, the time axis (the Δt of the PEM run of ``case``), the sources (default those
    the case names) with their samplers and steady-start gains."""
    model = build_model(case, sources=sources)
    grids = frequency_grids(model)
    return _plan(case, model, time_axis(model, max(grid.omega[-1] for grid in grids.values())))


def _plan(case: Case, model: Model, t: np.ndarray) -> McPlan:
    samplers = [source.sampler(model.system, t) for source in model.sources]
    for sampler in samplers:  # single precision: float32 sample tables, as the loads they feed
        sampler.set_precision(np.float32 if case.precision == "single" else np.float64)
    plan = McPlan(case, model, t, samplers, [None] * len(samplers))
    # solved while the first chunk draws its sample tables: they share nothing but the plan's
    # read-only model (the tables are the samplers', the gains a problem of their own)
    plan.gains = Background(lambda: [steady_gains(plan, sampler.steady_lines) if sampler.steady_lines is not None
                                     else None for sampler in samplers], name="tbsym-steady-gains")
    return plan


def steady_gains(plan: McPlan, lines) -> np.ndarray:
    """Steady state at t0 of the system frozen there, per unit spectral line of a sampler.

    ``lines``: the sampler's :attr:`~tbsym.solve.excitation.sources.SourceSampler.steady_lines`,
    complex unit-line columns U_j with frequencies ω_j (rad/s); with the average-acceleration
    scheme the steady state of the discrete recurrence (PEM's start). Returns the real
    (2·n_dof, 2L) block ``[[Re U, Im U], [Re V, Im V]]`` of the displacement U (per unit line)
    and velocity V = iω̃·U, so that a sample with line coefficients z = A − iB starts at
    ``[u0; v0] = gains @ [A; B]``.
    """
    case = plan.case
    problem = TrainBridgeProblem(plan.model.system, [lines])
    t0 = float(plan.time[0])
    F = problem.loads(t0)
    M, C, K = problem.matrices(t0)
    omega = discrete_frequency(lines.omega, float(plan.time[1] - plan.time[0]), case.newmark_gamma,
                               case.newmark_beta)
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
    n = plan.model.system.n_dof
    offset = first % width
    if offset + count > width:
        raise ValueError(f"chunk_inputs: samples {first}…{first + count - 1} wrap the run width {width}")
    columns = {name: slice(index * width + offset, index * width + offset + count)
               for index, name in enumerate(plan.sources)}
    # the sources' samples drawn side by side (their tables are their own; FFTs and array
    # arithmetic leave the interpreter to the other thread), the plan's steady-start gains
    # solved beside them until they are needed
    drawn = [Background(sampler.inputs, seed, first, count, width, offset, name="tbsym-samples")
             for sampler in plan.samplers[1:]]
    input_sets = [sampler.inputs(seed, first, count, width, offset) for sampler in plan.samplers[:1]] \
        + [d.result() for d in drawn]
    u0 = np.zeros((n, width * len(plan.samplers)))
    v0 = np.zeros_like(u0)
    for index, (sampler, inputs, gains) in enumerate(zip(plan.samplers, input_sets, plan.steady_gains)):
        start = index * width
        if gains is not None:
            state = gains @ sampler.line_coefficients(inputs, width)  # fixed width: see the module notes
            u0[:, start : start + width] = state[:n]
            v0[:, start : start + width] = state[n:]
    return ChunkInputs(input_sets, u0, v0, columns, count)


def run_chunk(plan: McPlan, inputs: ChunkInputs, progress=None, step_offset: int = 0,
              total_steps: int | None = None, prefetch: bool | None = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Integrate one chunk with the gravity column: per source the outputs (count, n_out, nt) of
    its samples, and the gravity mean (n_out, nt), in the outputs' units. ``prefetch`` the
    engine's (None: where :func:`~tbsym.solve.engine.prefetch.prefetch_pays`)."""
    n_out, nt = len(plan.model.outputs), plan.time.size
    histories = {source: np.empty((inputs.count, n_out, nt)) for source in inputs.columns}
    # steps gathered time-major and written sample-major in blocks: a step's values scattered one
    # by one across the (count, n_out, nt) histories would miss the cache at every value
    recent = {source: np.empty((HISTORY_BLOCK_STEPS, n_out, inputs.count)) for source in inputs.columns}
    held = []  # the steps in ``recent``, in order

    def write_recent():
        if held:
            steps = slice(held[0], held[-1] + 1)
            for source, block in recent.items():
                histories[source][:, :, steps] = block[: len(held)].transpose(2, 1, 0)
            held.clear()

    def observe(step, parts, mean):
        if held and (step != held[-1] + 1 or len(held) == HISTORY_BLOCK_STEPS):
            write_recent()
        for source, part in parts.items():
            recent[source][len(held)] = part
        held.append(step)

    mean = _march(plan, inputs, observe, progress, step_offset, total_steps, prefetch)
    write_recent()
    return histories, mean


def run_chunk_sums(plan: McPlan, inputs: ChunkInputs, segments: list[tuple[int, int]], progress=None,
                   step_offset: int = 0, total_steps: int | None = None,
                   prefetch: bool | None = None) -> tuple[list[EnsembleSums], np.ndarray]:
    """Integrate one chunk as :func:`run_chunk` does and reduce it as it marches, keeping no
    histories: the :class:`~tbsym.solve.methods.montecarlo_statistics.EnsembleSums` of each of
    ``segments`` (``(start, stop)`` sample ranges of the chunk, in order; each accumulated step
    by step by :class:`~tbsym.solve.methods.montecarlo_statistics.StepwiseSums`, its extremes
    those of ``mean + y``) and the gravity mean (n_out, nt), in the outputs' units."""
    n_out, nt = len(plan.model.outputs), plan.time.size
    accumulators = [StepwiseSums(plan.sources, n_out, nt, stop - start) for start, stop in segments]

    def observe(step, parts, mean):
        for (start, stop), accumulator in zip(segments, accumulators):
            accumulator.add_step(step, [parts[source][:, start:stop] for source in plan.sources], mean)

    mean = _march(plan, inputs, observe, progress, step_offset, total_steps, prefetch)
    return [accumulator.finish() for accumulator in accumulators], mean


def _march(plan: McPlan, inputs: ChunkInputs, observe, progress, step_offset: int, total_steps: int | None,
           prefetch: bool | None) -> np.ndarray:
    """The engine run of a chunk: ``observe(step, parts, mean)`` at every step in turn, ``parts``
    the samples' outputs per source (n_out, count; valid during the call), ``mean`` the gravity
    mean (n_out,); returns the gravity mean (n_out, nt). Units: the outputs'."""
    case, t, outputs = plan.case, plan.time, plan.model.outputs
    problem = TrainBridgeProblem(plan.model.system, inputs.input_sets, gravity=True,
                                 precision=case.precision)
    evaluator = OutputEvaluator(plan.model.system, outputs)
    problem.start(float(t[0]))
    mean = np.empty((len(outputs), t.size))
    total = t.size if total_steps is None else total_steps
    gravity = problem.gravity_column
    parts = {source: np.empty((len(outputs), inputs.count)) for source in inputs.columns}

    def terms(step, time):  # what the outputs add at the time besides the state's response
        return problem.input_outputs(evaluator, time), problem.mean_offset(evaluator, time)

    def observe_outputs(step, time, y, terms):
        extra, offset = terms
        mean[:, step] = y[:, gravity] + offset
        for source, columns in inputs.columns.items():
            if extra is None:
                parts[source][...] = y[:, columns]
            else:
                np.add(y[:, columns], extra[:, columns], out=parts[source])
        observe(step, parts, mean[:, step])
        if progress is not None:
            progress(step_offset + step, total)

    ahead = prefetch_pays() if prefetch is None else prefetch
    for input_set in inputs.input_sets:
        if isinstance(input_set, SteppedReads):  # the preparing thread then waits for no read
            input_set.read_in_background(ahead)
    n = problem.n_dof
    u0 = np.hstack([inputs.u0, np.zeros((n, 1))])
    v0 = np.hstack([inputs.v0, np.zeros((n, 1))])
    newmark(problem, t, u0, v0, outputs=problem.output_rows(evaluator), observe_outputs=observe_outputs,
            output_terms=terms, gamma=case.newmark_gamma, beta=case.newmark_beta, precision=case.precision,
            prefetch=ahead)
    return mean


# ------------------------------------------------------------------------------------------
# Chunk size and run width
# ------------------------------------------------------------------------------------------


def _available_memory() -> int | None:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def chunk_plan(plan: McPlan, n_samples: int, chunk_size: int | None = None,
               memory_budget: int = MEMORY_BUDGET_BYTES, slots: int = 1) -> tuple[int, int]:
    """``(chunk, width)``: samples per chunk and per engine run (each source).

    Without ``chunk_size`` the chunk is the largest that fits ``memory_budget`` (bytes, per chunk),
    at most the run width; a given ``chunk_size`` above the width is lowered to it. ``slots``:
    chunks that run at once (workers); above 1 the width is that of ceil(N / slots) samples and
    an automatic chunk at most that many, so that the N samples make at least ``slots`` chunks,
    each no wider than it needs (one worker: the plan of the module notes). InputError if a given
    chunk needs more memory than is free.
    """
    share = n_samples if slots <= 1 else math.ceil(n_samples / slots)
    width = run_width(share)
    fixed = plan.bytes_per_run(width)
    per_sample = max(plan.bytes_per_sample(), 1)
    if chunk_size is None:
        return int(max(1, min(width, share, (memory_budget - fixed) // per_sample))), width
    chunk = min(chunk_size, width, n_samples)
    needed = fixed + per_sample * chunk
    available = _available_memory()
    if available is not None and needed > available:
        raise InputError(
            f"chunk_size = {chunk_size}: a chunk of {chunk} samples needs about {needed / 2**30:.2f} GiB "
            f"but {available / 2**30:.2f} GiB are free; give a smaller chunk size or none (automatic)"
        )
    return chunk, width
