"""Monte Carlo sample inputs: seeded earthquake and irregularity samples as engine input sets, padded to a run width.

The input sets of one chunk of a Monte Carlo run (:mod:`tbsym.solve.methods.montecarlo_chunks`): each
reads the samples of one source at the times and positions the engine asks for, c samples in columns ``offset …
offset + c − 1`` of ``width`` columns, the others zero (padding), every value formed element-wise
so that a column's values do not depend on the width (see "Reproducibility and memory" in
:mod:`tbsym.solve.methods.montecarlo_chunks`).

Samples (:mod:`tbsym.solve.excitation.ground_motion`, :mod:`tbsym.solve.excitation.track_irregularity`)
---------------------------------------------------------------------------------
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
  product instead, as :class:`~tbsym.solve.excitation.inputs.GroundHistory` does, is first order in Δt at
  the kinks of g_e: 2e-3 of the RMS, 2e-4 in the bridge displacement SDs.)
* Spatially varying earthquake (``case.spatial_earthquake``: loss of coherence and/or a site per
  foundation, :mod:`tbsym.solve.excitation.coherency`): sample i draws the N un-delayed processes x_f jointly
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
  :class:`SampledIrregularity` (the values of :class:`~tbsym.solve.excitation.inputs.IrregularityProfiles`
  at half the cost).
* Sample i of each source depends on (seed, i) only (``spectral_sampling.sample_generator``), and the
  two sources are independent under one seed.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import numpy as np

from tbsym.solve.excitation.inputs import GroundInput, TrackInput, cubic_weights, lags_of
from tbsym.solve.io.background import Background
from tbsym.vehicle_schema import N_CONTACT, N_WHEELSET_COORDINATES, N_WHEELSETS

#: Values a sample input reads ahead in one pass (bytes): about 20 steps of 500 irregularity
#: samples, enough to spread a read's set-up; a fixed amount beside a chunk's memory.
READ_AHEAD_BYTES = 32 * 2**20


class StepBlocks:
    """Values of a run's steps read a block of steps at a time.

    ``keys`` (nt, …): what identifies each step of the run (its time, or its wheelset
    positions); ``read(first, stop)``: the values of steps first … stop − 1, a list of arrays
    whose first axis runs over those steps; ``bytes_per_step``: their size for one step.
    A key equal to the step a marching run asks for next (or the last one again) is served from
    the block; any other key gets None (the caller reads it alone). The values are read point by
    point, so a block gives a step the values of a read of that step alone, bit for bit.

    ``background = True``: while a block is served, the next one is read in a thread of its
    own (two blocks in memory), for a run whose steps are prepared in a thread that would
    otherwise wait for the reads (:meth:`read_in_background`). ``read`` must then be safe to
    call from another thread; a read that failed raises at the step that needs it.
    """

    def __init__(self, keys: np.ndarray, read, bytes_per_step: int):
        self.keys = keys
        self.read = read
        self.block_steps = int(max(1, READ_AHEAD_BYTES // max(int(bytes_per_step), 1)))
        self.background = False
        self._held = range(0)
        self._values: list[np.ndarray] = []
        self._expected = 0
        self._next: tuple[range, Background] | None = None

    def values(self, key) -> list[np.ndarray] | None:
        """The values of the run's step whose key is exactly ``key``, or None."""
        index = self._step_of(np.asarray(key))
        if index is None:
            return None
        if index not in self._held:
            self._held = self._block_at(index)
            self._values = []  # the block before is let go before the next is read
            pending, self._next = self._next, None
            self._values = pending[1].result() if pending is not None and pending[0] == self._held \
                else self._read(self._held)
            if self.background and self._held.stop < self.keys.shape[0]:
                steps = self._block_at(self._held.stop)
                self._next = (steps, Background(self._read, steps, name="tbsym-read-ahead"))
        self._expected = index + 1
        return [values[index - self._held.start] for values in self._values]

    def _block_at(self, index: int) -> range:
        return range(index, min(index + self.block_steps, self.keys.shape[0]))

    def _read(self, steps: range) -> list[np.ndarray]:
        values = self.read(steps.start, steps.stop)
        for part in values:
            part.flags.writeable = False  # the steps get views of the block
        return values

    def _step_of(self, key: np.ndarray) -> int | None:
        if key.shape != self.keys.shape[1:]:
            return None
        for index in (self._expected, self._expected - 1):
            if 0 <= index < self.keys.shape[0] and np.array_equal(self.keys[index], key):
                return index
        return None


class SteppedReads:
    """Sample inputs that read a run's steps in blocks (:class:`StepBlocks`)."""

    _blocks: "StepBlocks | None" = None

    def read_in_background(self, enabled: bool = True) -> None:
        """Read each next block of steps in a thread of its own (:class:`StepBlocks`): for a run
        prepared in a second thread on two or more cores, where the reads would keep that
        thread from the rest of a step's work."""
        if self._blocks is not None:
            self._blocks.background = bool(enabled)


class _SampledGround(SteppedReads, GroundInput):
    """What the earthquake sample inputs share: the foundations read at their lags
    ``foundation_lags`` (N,) s through :meth:`read_times`, a block of the run's steps at a time
    when the run's times are known (:class:`StepBlocks`)."""

    foundation_lags: np.ndarray

    def read_times(self, times: np.ndarray, processes: np.ndarray) -> tuple[np.ndarray, ...]:
        """(disp, vel, acc) of process ``processes[p]`` at ``times[p]`` (s), (P, 2, width) each."""
        raise NotImplementedError

    def foundation_motion(self, t: float):
        """Foundation (disp, vel, acc) at t (s), (N, 2, width) each (m, m/s, m/s²)."""
        values = None if self._blocks is None else self._blocks.values(t)
        if values is not None:
            return tuple(values)
        return self.read_times(t - self.foundation_lags, np.arange(self.foundation_lags.size))

    def _read_ahead(self, run_times) -> None:
        """Serve the foundations of the run's steps ``run_times`` (s; None: no run) from blocks."""
        if run_times is None or np.size(run_times) == 0:
            return
        run_times = np.asarray(run_times, dtype=float)
        lags = self.foundation_lags
        n = lags.size

        def read(first: int, stop: int) -> list[np.ndarray]:
            times = run_times[first:stop, None] - lags[None, :]
            motion = self.read_times(times.ravel(), np.tile(np.arange(n), stop - first))
            return [part.reshape(stop - first, n, 2, self.n_columns) for part in motion]

        self._blocks = StepBlocks(run_times, read, 3 * n * 2 * self.n_columns * self.histories[0].itemsize)


class LaggedGroundSamples(_SampledGround):
    """Earthquake samples of the left abutment read at any wave-passage lag, ``width`` columns.

    ``stationary``: the unmodulated displacement, velocity and acceleration x (m, m/s, m/s²) of c
    samples, each (nt, 2, c) (lateral, vertical) on the times ``t_first + j·dt`` (s);
    ``modulation``: g_e; ``foundation_x`` (N,) m and ``apparent_velocity`` ve (m/s): a ground
    point at x lags by τ = x/ve. A ground point lagging by τ reads ``g_e(t − τ)·x(t − τ)`` with x from
    four-point cubic (Lagrange) interpolation (:func:`tbsym.solve.excitation.inputs.cubic_weights`) and g_e
    exact: interpolating the smooth band-limited x rather than the product keeps the error at
    about 0.023·(ωΔt)⁴ of a harmonic's amplitude, where the kinks of g_e (at tb and tc) would make
    it first order in Δt. Columns c … width − 1 are zero (padding); the values are formed by
    element-wise products, so a column's values do not depend on how many columns there are.
    """

    def __init__(self, t_first: float, dt: float, stationary, modulation, width: int, offset: int = 0, *,
                 foundation_x, apparent_velocity: float, run_times=None):
        self.foundation_x = np.asarray(foundation_x, dtype=float)
        self.apparent_velocity = float(apparent_velocity)
        self.t_first = float(t_first)
        self.dt = float(dt)
        self.histories = tuple(stationary)
        self.modulation = modulation
        self.n_samples = self.histories[0].shape[2]
        self.n_steps = self.histories[0].shape[0]
        self.n_columns = int(width)
        self.offset = int(offset)
        self.foundation_lags = lags_of(self.foundation_x, self.apparent_velocity)
        self._read_ahead(run_times)

    def at_lags(self, t: float, lags):
        """(disp, vel, acc) at ground points lagging by ``lags`` (s, any shape): (*lags.shape, 2, width)."""
        lags = np.asarray(lags, dtype=float)
        times = (t - lags).ravel()
        values = _modulated_reads(self, times, lambda history, index: history[index])
        return tuple(v.reshape(*lags.shape, 2, self.n_columns) for v in values)

    def beyond_motion(self, t: float, x: np.ndarray):
        return self.at_lags(t, lags_of(x, self.apparent_velocity))

    def read_times(self, times: np.ndarray, processes: np.ndarray) -> tuple[np.ndarray, ...]:
        """(disp, vel, acc) of the one process at the times (s), (n, 2, width) each (``processes``
        is for the spatial samples' interface: there is one process here)."""
        return _modulated_reads(self, times, lambda history, index: history[index])


def _modulated_reads(samples, times: np.ndarray, pick) -> tuple[np.ndarray, ...]:
    """``g_e(τ)·x(τ)`` at the times τ (s) of ``samples`` (a :class:`LaggedGroundSamples` or
    :class:`SpatialGroundSamples`) for each of its histories, (n, 2, width), x by four-point cubic
    interpolation; ``pick(history, step_index)`` reads one history at integer steps (n,)."""
    nt = samples.n_steps
    position = np.clip((times - samples.t_first) / samples.dt, 0.0, nt - 1)
    base = np.clip(np.floor(position).astype(int), 1, nt - 3)
    weights = cubic_weights(position - base)[:, :, None, None]  # (n, 4, 1, 1)
    envelope = np.asarray(samples.modulation(times), dtype=float)[:, None, None]
    dtype = samples.histories[0].dtype  # float32 tables: float32 arithmetic, no cast per element
    weights, envelope = weights.astype(dtype, copy=False), envelope.astype(dtype, copy=False)
    out = []
    for history in samples.histories:
        values = np.zeros((times.size, 2, samples.n_columns), dtype)
        live = values[:, :, samples.offset : samples.offset + samples.n_samples]
        term = np.empty_like(live)
        for j, offset in enumerate(range(-1, 3)):
            np.multiply(pick(history, base + offset), weights[:, j], out=term)
            np.add(live, term, out=live)
        np.multiply(live, envelope, out=live)
        out.append(values)
    return tuple(out)


class SpatialGroundSamples(_SampledGround):
    """Spatially varying earthquake samples: each foundation reads its own process, ``width`` columns.

    ``stationary``: the un-delayed unmodulated displacement, velocity and acceleration x_f (m,
    m/s, m/s²) of c samples at the N foundations, each (N, nt, 2, c) on the times
    ``t_first + j·dt`` (s); ``foundation_lags`` (N,) the wave-passage delays t_f (s);
    ``modulation``: g_e; ``apparent_velocity`` ve (m/s). Foundation f moves
    ``g_e(t − t_f)·x_f(t − t_f)``; ground past the right abutment at x, lag τ = x/ve, reads ``g_e(t − τ)·x_N(t − τ)`` (the wave passes on, as in
    :class:`~tbsym.solve.excitation.inputs.PseudoEarthquake`). Interpolation, padding and element-wise
    evaluation as :class:`LaggedGroundSamples`.
    """

    def __init__(self, t_first: float, dt: float, stationary, foundation_lags, modulation, width: int,
                 offset: int = 0, *, apparent_velocity: float, run_times=None):
        self.apparent_velocity = float(apparent_velocity)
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
        self._read_ahead(run_times)

    def read_times(self, times: np.ndarray, processes: np.ndarray) -> tuple[np.ndarray, ...]:
        """(disp, vel, acc) of process ``processes[p]`` at ``times[p]`` (s), (P, 2, width) each."""
        return _modulated_reads(self, times, lambda history, index: history[processes, index])

    def beyond_motion(self, t: float, x: np.ndarray):
        """Free field past the right abutment at positions x (P,) m: (P, 2, width) each."""
        lags = lags_of(x, self.apparent_velocity)
        return self.read_times(t - lags, np.full(lags.size, self.n_foundations - 1))


class SampledIrregularity(SteppedReads, TrackInput):
    """Irregularity profiles read by every wheelset at its own position, ``width`` columns.

    ``profiles`` (:class:`~tbsym.solve.excitation.track_irregularity.IrregularitySamples`, c samples) and the speed V
    (m/s): the irregularities and their first and second time derivatives (Nv, 12, width; m, rad,
    per s, per s²) with ṙ = V·r′, r̈ = V²·r″, columns c … width − 1 zero (padding). The same values,
    bit for bit, as :class:`~tbsym.solve.excitation.inputs.IrregularityProfiles`, in one interpolation pass
    for the three orders instead of three (half the cost per step).

    ``positions`` (nt, Nv, 4) m, optional: the wheelsets' positions at the run's steps. A step
    whose positions are those of a run's step is then served from a block of the next steps read
    in one pass (:class:`StepBlocks`; a third of the cost per step on the Sect. 6.1 case), with
    the values of a read of that step alone, bit for bit.
    """

    def __init__(self, profiles, speed: float, width: int, offset: int = 0, positions=None):
        self.profiles = profiles
        self.speed = float(speed)
        self.n_columns = int(width)
        self.offset = int(offset)
        self._blocks = None
        if positions is not None and np.size(positions):
            positions = np.asarray(positions, dtype=float)
            nv = positions.shape[1]
            itemsize = profiles.series.dtype.itemsize
            self._blocks = StepBlocks(positions, self._read_steps, 3 * nv * N_CONTACT * self.n_columns * itemsize)

    def track(self, step):
        return self.at(step.contact.x)

    def at(self, x: np.ndarray):
        """(r, ṙ, r̈) (Nv, 12, width) under wheelsets at positions ``x`` (Nv, 4) m."""
        values = None if self._blocks is None else self._blocks.values(x)
        if values is not None:
            return tuple(values)
        read = self.profiles.series.interpolate_by_point(x.ravel(), (0, 1, 2))  # rows (Nv, 4), columns 3s + c
        return tuple(part[0] for part in self._laid_out(read, 1, x.shape[0]))

    def _laid_out(self, values, steps: int, nv: int) -> list[np.ndarray]:
        """The three orders as the engine reads them, (steps, Nv, 12, width) each, times V^k and
        padded: ``values`` the interpolated points ((steps, Nv, 4), 3s + c) of :meth:`_read_steps`,
        each point's samples and components swapped in place of a transpose of the whole."""
        count = self.profiles.n_samples
        out = []
        for order, part in enumerate(values):
            padded = np.zeros((steps, nv, N_WHEELSETS, N_WHEELSET_COORDINATES, self.n_columns), part.dtype)
            lined = part.reshape(steps, nv, N_WHEELSETS, count, N_WHEELSET_COORDINATES).swapaxes(-1, -2)
            np.multiply(lined, self.speed**order, out=padded[..., self.offset : self.offset + count])
            out.append(padded.reshape(steps, nv, N_CONTACT, self.n_columns))
        return out

    def _read_steps(self, first: int, stop: int) -> list[np.ndarray]:
        """The three orders under the wheelsets of steps first … stop − 1, laid out as
        :meth:`at` returns them: (steps, Nv, 12, width) each."""
        positions = self._blocks.keys[first:stop]
        values = self.profiles.series.interpolate_by_point(positions.ravel(), (0, 1, 2))
        return self._laid_out(values, stop - first, positions.shape[1])


class HarmonicLines(TrackInput):
    """Unit spectral lines of a track profile: column ``c·n + j`` reads ``e^{iΩ_j x}`` in component
    c (ry, rθ, rz) under every wheelset (Ω_j the lines, rad/m; ω_j = Ω_j·V, V the speed m/s), so
    that a profile ``r_c(x) = Re Σ_j z_cj·e^{iΩ_j x}`` is ``Re Σ z·column``. The steady state of
    a sample is built from the responses to these columns."""

    dtype = np.dtype(complex)

    def __init__(self, wavenumbers, speed: float):
        self.wavenumbers = np.asarray(wavenumbers, dtype=float)
        self.speed = float(speed)
        self.omega = np.tile(self.wavenumbers * self.speed, N_WHEELSET_COORDINATES)  # rad/s, per column
        self.n_columns = self.omega.size

    def track(self, step):
        x = step.contact.x
        nv, nc, nf = x.shape[0], N_WHEELSET_COORDINATES, self.wavenumbers.size
        phase = np.exp(1j * self.wavenumbers[None, None, :] * x[..., None])  # (Nv, 4, nf)
        # (vehicle, wheelset, component read, component of the line, line)
        r = np.zeros((nv, N_WHEELSETS, nc, nc, nf), dtype=complex)
        for c in range(nc):
            r[:, :, c, c, :] = phase
        r = r.reshape(nv, N_CONTACT, nc * nf)
        return r, r * (1j * self.omega), r * (-(self.omega**2))
