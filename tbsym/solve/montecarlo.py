"""Monte Carlo simulation of a case: seeded sample excitations as real columns of the batched engine.

The check of the pseudo-excitation method that the paper makes in Sect. 6.1 (Figs. 5–6): N sample
excitations drawn from the same processes PEM describes, each integrated by the same Newmark engine
on the same model, time axis (the Δt of the case's PEM run), Newmark parameters and precision, and
outputs, and the ensemble SD of every output set against PEM's. The gravity mean rides along as
one more column, as in PEM (:class:`ChunkProblem`).

Samples (:mod:`tbsym.solve.excitation`)
---------------------------------------
* Earthquake sample i: lateral and vertical ground acceleration of the left abutment
  ``a(t) = g_e(t)·x(t)`` (m/s²), velocity and displacement in the PEM convention of Eq. (29)
  (``g_e(t)·Σ x_n/(iω_n)``, ``g_e(t)·Σ x_n/(−ω_n²)``: the derivatives of g_e neglected as PEM
  neglects them, so both describe one process), drawn by :meth:`GroundMotion.sample` on the
  analysis time grid (from before t0, for the lags). Every foundation, and the ground under every
  wheelset past the bridge, reads this one function at its own wave-passage lag
  (:class:`LaggedGroundSamples`): the smooth unmodulated x by four-point cubic interpolation at
  t − lag, times the exact g_e(t − lag). Measured against exact lagged evaluation
  (``bench/bench_montecarlo.py --only-interpolation``, default case, 32 samples) the input errors
  are 3e-5 (acceleration), 4e-6 (velocity) and 2e-7 (displacement) of the RMS value, and the SD
  curves of the outputs move by at most 1.3e-5 of their peak — three orders under the sampling
  error of any feasible ensemble, so no exact lagged input is needed. (Interpolating the modulated
  product instead, as :class:`~tbsym.solve.inputs.GroundHistory` does, is first order in Δt at
  the kinks of g_e: 2e-3 of the RMS, 2e-4 in the bridge displacement SDs.)
* Spatially varying earthquake (``case.spatial_earthquake``: loss of coherence and/or a site per
  foundation, :mod:`tbsym.solve.coherency`): sample i draws the N un-delayed processes x_f jointly
  from the full 2N × 2N lagged cross-PSD matrix (an eigen factor per spectral line, every
  eigenpair kept: :meth:`SpatialGroundMotion.sample` of :meth:`SpatialGroundMotion.stationary`,
  its own random stream 3), and foundation f reads its own x_f at t − t_f times g_e(t − t_f)
  (:class:`SpatialGroundSamples`, the same interpolation as above); the ground past the bridge
  reads the last foundation's x_N at its lag, as PEM's columns do. The lateral–vertical
  coupling ρ of Eq. (9) is in the matrix, within and across foundations. A fully coherent
  spatial input (γ ≡ 1, one site) is the wave-passage input and takes its path and stream:
  the same samples, bit for bit.
* Irregularity sample i: three profiles along the track (ry m, rθ rad, rz m) read by every wheelset
  at its own position (ṙ = V·r′, r̈ = V²·r″), :meth:`TrackIrregularity.sample` through
  :class:`SampledIrregularity` (the values of :class:`~tbsym.solve.inputs.IrregularityProfiles`
  at half the cost).
* Sample i of each source depends on (seed, i) only (``excitation.sample_generator``), and the
  two sources are independent under one seed.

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

Ensemble statistics
-------------------
Every response is a linear function of zero-mean Gaussian line amplitudes: ``y_i(t)`` is exactly
Gaussian with mean zero and independent over i. The SD is therefore estimated **about the known
zero mean**, ``σ̂²(t) = (1/N)·Σ_i y_i(t)²``: the unbiased estimator of E[y²], the quantity PEM
computes, with ``N·σ̂²/σ² ~ χ²_N`` exactly (N degrees of freedom, not N − 1: no mean is
estimated). Subtracting the ensemble mean would only add that mean's sampling noise; the mean is
kept as a check (``attrs["ensemble_mean_max_z"]``: the largest |ȳ|/(σ̂/√N) over outputs and
times; |ȳ|/(σ/√N) is a standard normal at each time). The band of the SD at every time is the
two-sided 95 % chi-square interval ``σ̂·sqrt(N/χ²_{N,0.975}) ≤ σ ≤ σ̂·sqrt(N/χ²_{N,0.025})``,
pointwise in time (not simultaneous over the record). The gravity response is the mean, as for PEM.

Extremes of the samples
-----------------------
Every sample's maximum and minimum over the time steps of the whole output, gravity mean plus
random response (``mean + y_i(t)``), are kept per source and combined
(``RandomResponse.sample_max``/``sample_min``, (n_source + 1, n_out, N)): the Monte Carlo
distribution of the maxima against which PEM's first-passage probabilities and expected maxima
are checked (:mod:`tbsym.solve.assessment`). They cost O(N·n_out) memory; the maximum over the
discrete steps is the sampled record's, which can only fall short of the continuous maximum
between steps (by a fraction ~(ωΔt)²/8 of the amplitude of a harmonic at ω).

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
  exact (max/min of the element-wise ``mean + y``).

Two runs that differ in N (hence in width) agree to rounding only: relative differences of
order 1e-6 of an output's peak SD in single precision, 1e-13 in double.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import math
import os
import time as clock
from dataclasses import dataclass, replace

import numpy as np

from tbsym import __version__
from tbsym.errors import InputError
from tbsym.solve.case import Case
from tbsym.solve.engine import discrete_frequency, harmonic_steady_state, newmark
from tbsym.solve.excitation import DEFAULT_EARTHQUAKE_LINES, DEFAULT_IRREGULARITY_LINES, Unmodulated
from tbsym.solve.inputs import cubic_weights
from tbsym.solve.response import TrainBridgeProblem, constant_output_rows, fill_wheel_rows, wheel_groups
from tbsym.solve.results import RandomResponse
from tbsym.solve.runner import Model, build_model, frequency_grids, integration_guard, time_axis
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS

#: Working memory a chunk may use by default (bytes): sets the automatic chunk size.
MEMORY_BUDGET_BYTES = 2 << 30
#: Engine runs are a multiple of this many samples wide (all BLAS tiles full, see module notes).
COLUMN_QUANTUM = 64
#: Widest engine run (samples per source): wider runs amortise the per-step cost of the coupled
#: matrices and their factorisation over more samples.
MAX_RUN_SAMPLES = 1024
CONFIDENCE_LEVEL = 0.95
CONFIDENCE_METHOD = "chi-square, N dof"
CONFIDENCE_DETAIL = ("two-sided, equal tails, pointwise in time: sd*sqrt(N/chi2_N(0.975)) .. sd*sqrt(N/chi2_N(0.025)), "
                     "N degrees of freedom because the SD is taken about the known zero mean")
ESTIMATOR = "sd(t) = sqrt(sum_i y_i(t)^2 / N), about the known zero mean (every response is zero-mean Gaussian)"
# Rows of n_dof per engine column: the stacked predictors [P; v; u] (3n), the product (n), the
# observed u and v (2n), the load block and the temporaries of the loads (about 4n).
_ENGINE_ROWS_PER_DOF = 10


def _check_count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{name} = {value!r}: expected an integer >= {minimum}")
    return int(value)


def chi_square_band(sd, n_samples: int, level: float = CONFIDENCE_LEVEL):
    """``level`` two-sided confidence bounds ``(lower, upper)`` of an SD estimated about a known zero
    mean from ``n_samples`` Gaussian samples (any unit, any shape): χ² with N degrees of freedom."""
    from scipy.stats import chi2

    alpha = 1.0 - level
    sd = np.asarray(sd, dtype=float)
    return (sd * math.sqrt(n_samples / chi2.ppf(1.0 - alpha / 2.0, n_samples)),
            sd * math.sqrt(n_samples / chi2.ppf(alpha / 2.0, n_samples)))


def relative_half_width(n_samples: int, level: float = CONFIDENCE_LEVEL) -> float:
    """Half-width of the chi-square band of the SD relative to the SD (≈ 1.96/sqrt(2N) at 95 %)."""
    lower, upper = chi_square_band(1.0, n_samples, level)
    return float(0.5 * (upper - lower))


def samples_for_half_width(target: float, level: float = CONFIDENCE_LEVEL) -> int:
    """The smallest N whose SD band half-width is at most ``target`` (a fraction of the SD)."""
    if not (0.0 < target < 1.0):
        raise InputError(f"target = {target!r}: expected a fraction in (0, 1)")
    low, high = 2, 4
    while relative_half_width(high, level) > target:
        low, high = high, 2 * high
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if relative_half_width(middle, level) > target else (low, middle)
    return high


def run_width(n_samples: int) -> int:
    """Samples per source in every engine run of an N-sample analysis: N rounded up to a multiple
    of :data:`COLUMN_QUANTUM`, at most :data:`MAX_RUN_SAMPLES`. It depends on N only, so that the
    chunk size cannot change the numbers."""
    return min(COLUMN_QUANTUM * math.ceil(n_samples / COLUMN_QUANTUM), MAX_RUN_SAMPLES)


# ------------------------------------------------------------------------------------------
# Input sets of a chunk, padded to the run width
# ------------------------------------------------------------------------------------------


class LaggedGroundSamples:
    """Earthquake samples of the left abutment read at any wave-passage lag, ``width`` columns.

    ``stationary``: the unmodulated displacement, velocity and acceleration x (m, m/s, m/s²) of c
    samples, each (nt, 2, c) (lateral, vertical) on the times ``t_first + j·dt`` (s);
    ``modulation``: g_e. A ground point lagging by τ reads ``g_e(t − τ)·x(t − τ)`` with x from
    four-point cubic (Lagrange) interpolation (:func:`tbsym.solve.inputs.cubic_weights`) and g_e
    exact: interpolating the smooth band-limited x rather than the product keeps the error at
    about 0.023·(ωΔt)⁴ of a harmonic's amplitude, where the kinks of g_e (at tb and tc) would make
    it first order in Δt. Columns c … width − 1 are zero (padding); the values are formed by
    element-wise products, so a column's values do not depend on how many columns there are.
    """

    irregularity = None

    def __init__(self, t_first: float, dt: float, stationary, modulation, width: int, offset: int = 0):
        self.t_first = float(t_first)
        self.dt = float(dt)
        self.histories = tuple(stationary)
        self.modulation = modulation
        self.n_samples = self.histories[0].shape[2]
        self.n_steps = self.histories[0].shape[0]
        self.n_columns = int(width)
        self.offset = int(offset)

    def ground_motion(self, t: float, lags):
        lags = np.asarray(lags, dtype=float)
        times = (t - lags).ravel()
        values = _modulated_reads(self, times, lambda history, index: history[index])
        return tuple(v.reshape(*lags.shape, 2, self.n_columns) for v in values)


def _modulated_reads(samples, times: np.ndarray, pick) -> tuple[np.ndarray, ...]:
    """``g_e(τ)·x(τ)`` at the times τ (s) of ``samples`` (a :class:`LaggedGroundSamples` or
    :class:`SpatialGroundSamples`) for each of its histories, (n, 2, width), x by four-point cubic
    interpolation; ``pick(history, step_index)`` reads one history at integer steps (n,)."""
    nt = samples.n_steps
    position = np.clip((times - samples.t_first) / samples.dt, 0.0, nt - 1)
    base = np.clip(np.floor(position).astype(int), 1, nt - 3)
    weights = cubic_weights(position - base)[:, :, None, None]  # (n, 4, 1, 1)
    envelope = np.asarray(samples.modulation(times), dtype=float)[:, None, None]
    out = []
    for history in samples.histories:
        values = np.zeros((times.size, 2, samples.n_columns))
        live = values[:, :, samples.offset : samples.offset + samples.n_samples]
        term = np.empty_like(live)
        for j, offset in enumerate(range(-1, 3)):
            np.multiply(pick(history, base + offset), weights[:, j], out=term)
            np.add(live, term, out=live)
        np.multiply(live, envelope, out=live)
        out.append(values)
    return tuple(out)


class SpatialGroundSamples:
    """Spatially varying earthquake samples: each foundation reads its own process, ``width`` columns.

    ``stationary``: the un-delayed unmodulated displacement, velocity and acceleration x_f (m,
    m/s, m/s²) of c samples at the N foundations, each (N, nt, 2, c) on the times
    ``t_first + j·dt`` (s); ``foundation_lags`` (N,) the wave-passage delays t_f (s);
    ``modulation``: g_e. Foundation f moves ``g_e(t − t_f)·x_f(t − t_f)``; ground past the right
    abutment at lag τ reads ``g_e(t − τ)·x_N(t − τ)`` (the wave passes on, as in
    :class:`~tbsym.solve.inputs.PseudoEarthquake`). Interpolation, padding and element-wise
    evaluation as :class:`LaggedGroundSamples`.
    """

    irregularity = None

    def __init__(self, t_first: float, dt: float, stationary, foundation_lags, modulation, width: int,
                 offset: int = 0):
        self.t_first = float(t_first)
        self.dt = float(dt)
        self.histories = tuple(stationary)
        self.foundation_lags = np.asarray(foundation_lags, dtype=float)
        self.modulation = modulation
        self.n_foundations = self.histories[0].shape[0]
        self.n_samples = self.histories[0].shape[3]
        self.n_steps = self.histories[0].shape[1]
        self.n_columns = int(width)
        self.offset = int(offset)

    def _read(self, t: float, series: np.ndarray, lags: np.ndarray):
        """(disp, vel, acc) at ground points reading process ``series[p]`` at lag ``lags[p]`` (s):
        (P, 2, width) each."""
        return _modulated_reads(self, t - lags, lambda history, index: history[series, index])

    def foundation_motion(self, t: float):
        """Foundation (disp, vel, acc) at t (s), (N, 2, width) each (m, m/s, m/s²)."""
        return self._read(t, np.arange(self.n_foundations), self.foundation_lags)

    def ground_motion(self, t: float, lags):
        """Free field past the right abutment at lags (s, any shape): (*lags.shape, 2, width) each."""
        lags = np.asarray(lags, dtype=float)
        flat = lags.ravel()
        values = self._read(t, np.full(flat.size, self.n_foundations - 1), flat)
        return tuple(v.reshape(*lags.shape, 2, self.n_columns) for v in values)


def sampled_spatial_motion(case: Case):
    """The :class:`~tbsym.solve.coherency.SpatialGroundMotion` Monte Carlo samples for ``case``, or
    None when its earthquake is the wave-passage input (no spatial table, or a fully coherent
    one: γ ≡ 1 and one site, exactly :class:`~tbsym.solve.excitation.GroundMotion`)."""
    spatial = case.spatial_earthquake
    return None if spatial is None or spatial.is_fully_coherent else spatial


class SampledIrregularity:
    """Irregularity profiles read by every wheelset at its own position, ``width`` columns.

    ``profiles`` (:class:`~tbsym.solve.excitation.IrregularitySamples`, c samples) and the speed V
    (m/s): the irregularities and their first and second time derivatives (Nv, 12, width; m, rad,
    per s, per s²) with ṙ = V·r′, r̈ = V²·r″, columns c … width − 1 zero (padding). The same values,
    bit for bit, as :class:`~tbsym.solve.inputs.IrregularityProfiles`, in one interpolation pass
    for the three orders instead of three (half the cost per step).
    """

    ground_motion = None

    def __init__(self, profiles, speed: float, width: int, offset: int = 0):
        self.profiles = profiles
        self.speed = float(speed)
        self.n_columns = int(width)
        self.offset = int(offset)

    def irregularity(self, t: float, x):
        nv, count = x.shape[0], self.profiles.n_samples
        values = self.profiles.series.interpolate(x.ravel(), (0, 1, 2))  # rows 3s + c, columns (Nv, 4)
        out = []
        for order, part in enumerate(values):
            padded = np.zeros((nv, N_CONTACT, self.n_columns))
            lined = part.reshape(count, N_WHEELSET_COORDINATES, nv, N_WHEELSETS).transpose(2, 3, 1, 0)
            lined = lined.reshape(nv, N_CONTACT, count)
            np.multiply(lined, self.speed**order, out=padded[:, :, self.offset : self.offset + count])
            out.append(padded)
        return tuple(out)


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
    """Engine problem of a chunk: the samples' :class:`~tbsym.solve.response.TrainBridgeProblem`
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


class EnsembleSums:
    """Sums over samples of y and y² (n_out, nt) per source and for the combined response, and
    (while ``capacity`` lasts) every sample's extremes over time of the whole output ``mean + y``,
    accumulated one sample at a time in sample order (bit-for-bit the same for any chunking).

    ``maximum``/``minimum`` (len(names), n_out, capacity): row k of ``names`` (the sources, then
    "combined" when there are several), column i sample i; the unit of each output.
    """

    def __init__(self, sources: tuple[str, ...], n_out: int, nt: int, capacity: int = 0):
        self.sources = sources
        self.names = sources + (("combined",) if len(sources) > 1 else ())
        self.square = {name: np.zeros((n_out, nt)) for name in self.names}
        self.linear = {name: np.zeros((n_out, nt)) for name in self.names}
        self.maximum = np.zeros((len(self.names), n_out, int(capacity)))
        self.minimum = np.zeros_like(self.maximum)
        self.count = 0
        self._square = np.empty((n_out, nt))
        self._total = np.empty((n_out, nt))
        self._whole = np.empty((n_out, nt))

    def add_sample(self, parts: list[np.ndarray], mean: np.ndarray | None = None) -> None:
        """One sample's response to each source, in the order of ``sources``; with the gravity
        ``mean`` (n_out, nt) its extremes too (mean + response of each source and combined)."""
        for row, (name, y) in enumerate(zip(self.sources, parts)):
            self._accumulate(name, y)
            self._extremes(row, y, mean)
        if len(parts) > 1:
            np.copyto(self._total, parts[0])
            for y in parts[1:]:
                self._total += y
            self._accumulate("combined", self._total)
            self._extremes(len(self.sources), self._total, mean)
        self.count += 1

    def _accumulate(self, name: str, y: np.ndarray) -> None:
        self.linear[name] += y
        np.multiply(y, y, out=self._square)
        self.square[name] += self._square

    def _extremes(self, row: int, y: np.ndarray, mean: np.ndarray | None) -> None:
        if mean is None or self.count >= self.maximum.shape[2]:
            return
        np.add(mean, y, out=self._whole)  # element-wise, and max/min are exact: chunking cannot matter
        np.max(self._whole, axis=1, out=self.maximum[row, :, self.count])
        np.min(self._whole, axis=1, out=self.minimum[row, :, self.count])


# ------------------------------------------------------------------------------------------
# The run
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


def run_mc_case(case: Case, n_samples: int, seed: int, chunk_size: int | None = None, progress=None, *,
                memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None) -> RandomResponse:
    """Monte Carlo analysis of ``case`` with ``n_samples`` seeded samples of each source.

    ``seed`` (integer ≥ 0) fixes the samples: sample i depends on (seed, i) only, and the numbers
    do not depend on ``chunk_size`` (samples integrated together; default the largest that fits
    ``memory_budget``, bytes). ``progress(step, n_steps)`` is called every engine step over all
    chunks. ``plan``: a :func:`plan_case` of the same case to reuse. Returns a
    :class:`RandomResponse` (method "monte_carlo"): variances per source and combined (unit²), the
    gravity mean (unit), 95 % chi-square bands of the SDs, and every sample's maximum and minimum
    over time of mean + response per source and combined (unit; ``sample_max``/``sample_min``).
    InputError for N < 2, a negative seed, a chunk size < 1 or too large for the free memory.
    """
    plan = plan_case(case) if plan is None else plan  # refuses a step Newmark cannot integrate
    with integration_guard(plan.model, float(plan.time[1] - plan.time[0])):  # a blow-up: one line
        return run_mc_checkpoints(case, [n_samples], seed, chunk_size, progress, memory_budget=memory_budget,
                                  plan=plan)[n_samples]


def run_mc_checkpoints(case: Case, counts, seed: int, chunk_size: int | None = None, progress=None, *,
                       memory_budget: int = MEMORY_BUDGET_BYTES, plan: McPlan | None = None,
                       on_checkpoint=None) -> dict[int, RandomResponse]:
    """One run of max(counts) samples, with the ensemble statistics of its first n samples for every
    n in ``counts`` (e.g. 50, 500, 5000 for a convergence table): {n: RandomResponse}. The first n
    samples of a larger run are the samples of an n-sample run; their numbers agree to rounding
    (the engine width follows the largest count). ``on_checkpoint(n, response)`` is called as soon
    as the first n samples are done (to save partial results of a long run). Other arguments as
    :func:`run_mc_case`."""
    start = clock.perf_counter()
    counts = sorted({_check_count("n_samples", n, 2) for n in counts})
    if not counts:
        raise InputError("n_samples: expected at least one sample count")
    seed = _check_count("seed", seed, 0)
    if chunk_size is not None:
        chunk_size = _check_count("chunk_size", chunk_size, 1)
    plan = plan_case(case) if plan is None else plan
    n_total = counts[-1]
    chunk, width = chunk_plan(plan, n_total, chunk_size, memory_budget)
    t, outputs = plan.time, plan.model.outputs
    sums = EnsembleSums(plan.sources, len(outputs), t.size, capacity=n_total)
    ranges = chunk_ranges(n_total, chunk, width)
    n_chunks = len(ranges)
    responses = {}
    pending = list(counts)
    mean = None  # the gravity column's response: the same in every chunk
    for index, (first, count) in enumerate(ranges):
        inputs = chunk_inputs(plan, seed, first, count, width)
        histories, chunk_mean = run_chunk(plan, inputs, progress, index * t.size, n_chunks * t.size)
        mean = chunk_mean if mean is None else mean
        del inputs
        for j in range(count):
            sums.add_sample([histories[source][j] for source in plan.sources], mean)
            if sums.count == pending[0]:
                n = pending.pop(0)
                responses[n] = _response(plan, sums, mean, seed, chunk, width, n_chunks,
                                         clock.perf_counter() - start)
                if on_checkpoint is not None:
                    on_checkpoint(n, responses[n])
        del histories
    return responses


def _response(plan: McPlan, sums: EnsembleSums, mean, seed, chunk, width, n_chunks, wall) -> RandomResponse:
    n = sums.count
    variance = {name: square / n for name, square in sums.square.items()}
    combined = variance.get("combined", variance[plan.sources[0]])
    # bands of every source, then of the combined response (one source is its own combination)
    lower, upper = chi_square_band(np.sqrt(np.array([variance[s] for s in plan.sources] + [combined])), n)
    z_max = {}
    for name, linear in sums.linear.items():
        sd = np.sqrt(variance[name])
        shown = sd > 0.0
        z = np.abs(linear[shown] / n) / (sd[shown] / math.sqrt(n))
        z_max[name] = float(z.max()) if z.size else 0.0
    # extremes of every source, then of the combined response (one source is its own combination)
    rows = list(range(len(plan.sources))) + [len(sums.names) - 1]
    sample_max, sample_min = sums.maximum[rows, :, :n], sums.minimum[rows, :, :n]  # copies
    case, model = plan.case, plan.model
    attrs = {
        "tbsym_version_run": __version__,
        "case_name": case.name,
        "n_steps": int(plan.n_steps),
        "dt_s": float(plan.time[1] - plan.time[0]),
        "chunk_size": int(chunk),
        "run_width": int(width),
        "n_chunks": int(n_chunks),
        "n_columns": int(len(plan.sources) * n),
        "estimator": ESTIMATOR,
        "confidence_band": CONFIDENCE_DETAIL,
        "ensemble_mean_max_z": z_max,
        "steady_start": bool(case.steady_start),
        "precision": case.precision,
    }
    if "earthquake" in plan.sources:
        attrs["n_lines_earthquake"] = plan.n_earthquake_lines
        # as PEM's attribute; a fully coherent spatial table samples the wave-passage input
        attrs["earthquake_input"] = ("spatially varying (2N x 2N)" if case.spatial_earthquake else "wave passage")
    if "irregularity" in plan.sources:
        attrs["n_lines_irregularity"] = plan.n_irregularity_lines
    return RandomResponse(
        time=plan.time,
        sources=plan.sources,
        outputs=tuple(o.name for o in model.outputs),
        units=tuple(o.unit for o in model.outputs),
        variance=np.array([variance[s] for s in plan.sources]),
        mean=mean,
        method="monte_carlo",
        combined_variance=variance["combined"] if "combined" in variance else None,
        n_samples=n,
        seed=seed,
        sd_lower=lower,
        sd_upper=upper,
        sample_max=sample_max,
        sample_min=sample_min,
        confidence_level=CONFIDENCE_LEVEL,
        confidence_method=CONFIDENCE_METHOD,
        case_text=case.text,
        wall_time_s=wall,
        attrs=attrs,
    )
