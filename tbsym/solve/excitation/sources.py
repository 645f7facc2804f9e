"""Random sources: the interface every random excitation of the train–bridge system implements.

A :class:`RandomSource` gives what each method needs of it, and nothing in the methods knows
which source it is:

* ``band()``: its frequency band (rad/s), over which the PEM grid is laid and from which the
  default time step follows;
* ``pseudo_inputs(system, omega)``: its pseudo excitations on the grid nodes ``omega`` (PEM,
  Sect. 4), an :class:`~tbsym.solve.excitation.inputs.InputSet` of complex columns with the node
  index of each column;
* ``sampler(system, time)``: a :class:`SourceSampler` of seeded samples on a run's time axis
  (Monte Carlo), each sample a real column;
* ``steady_start``: its steady-start rule: True when its columns start in their harmonic steady
  state on the system frozen at the first time (a stationary excitation acting since long
  before), False from rest (an excitation switched on by its modulation); a steady-start sampler
  gives the unit spectral lines its samples are made of (:attr:`SourceSampler.steady_lines`);
* its load pattern: the input sets' ``loads``, ``support_motion`` and ``wheelset_input``.

The paper's two sources are :class:`EarthquakeSource` (coherent with wave passage, or spatially
varying) and :class:`IrregularitySource`; a case file names them (``excitation.sources``,
:mod:`tbsym.solve.config.sources`), a Python caller may pass any list of sources, its own included.
Two sources are independent: their responses add in variance (Eq. 41).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace

import numpy as np

from tbsym.solve.excitation.coherency import SpatialGroundMotion
from tbsym.solve.excitation.ground_motion import DEFAULT_EARTHQUAKE_LINES, GroundMotion
from tbsym.solve.excitation.inputs import InputSet
from tbsym.solve.excitation.modulation import Unmodulated
from tbsym.solve.excitation.pseudo_inputs import PseudoEarthquake, PseudoIrregularity
from tbsym.solve.excitation.samples import (HarmonicLines, LaggedGroundSamples, SampledIrregularity,
                                            SpatialGroundSamples)
from tbsym.solve.excitation.track_irregularity import DEFAULT_IRREGULARITY_LINES, TrackIrregularity
from tbsym.solve.model.defaults import TRUNCATION


class SourceSampler(ABC):
    """Seeded samples of one source on a run's time axis ``time`` (s).

    Sample i depends on (seed, i) only. ``steady_lines`` (an input set of complex unit lines
    whose ``omega`` (rad/s) are their frequencies) is set when the samples start in their steady
    state; :meth:`line_coefficients` then gives each sample's real coefficients on those lines.
    """

    steady_lines: InputSet | None = None
    #: The precision of the samples' tables and values (:meth:`set_precision`).
    dtype = np.dtype(np.float64)

    def set_precision(self, dtype) -> None:
        """Draw the samples' tables and values in ``dtype``: float64, or float32 for a run in
        single precision (whose loads are float32). A sampler may keep float64 where its
        samples cost little."""
        self.dtype = np.dtype(dtype)

    @abstractmethod
    def inputs(self, seed: int, first: int, count: int, width: int, offset: int) -> InputSet:
        """Samples ``first … first + count − 1`` in columns ``offset …`` of ``width`` real columns,
        the other columns zero, every value formed element-wise (a column's values must not
        depend on the width: see :mod:`tbsym.solve.methods.montecarlo_chunks`). Called from a
        thread of its own beside the other samplers' (:func:`~tbsym.solve.methods.montecarlo_chunks.chunk_inputs`):
        it may share no mutable state with them."""

    @abstractmethod
    def bytes_per_sample(self) -> int:
        """Memory (bytes) one sample's inputs take."""

    def line_coefficients(self, inputs: InputSet, width: int) -> np.ndarray:
        """(2L, width) real ``[A; B]`` of the samples of ``inputs`` on the L :attr:`steady_lines`
        (a sample is ``Re Σ (A − iB)·line``), zero in the padding columns."""
        raise NotImplementedError

    def attrs(self) -> dict:
        """What a result records of the sampling (line counts, …)."""
        return {}


class RandomSource(ABC):
    """A random excitation of the train–bridge system (module notes). ``name`` labels its
    response in results; ``steady_start`` its start rule."""

    name: str = ""
    steady_start: bool = False
    #: True when the input sets of :meth:`pseudo_inputs` take a ``carrier`` (rad/s per column,
    #: as :class:`~tbsym.solve.excitation.pseudo_inputs.PseudoEarthquake` does): the PEM then
    #: samples them prewarped, and only then may a case's default step be the prewarped one.
    prewarped: bool = False

    @abstractmethod
    def band(self) -> tuple[float, float]:
        """(low, high) rad/s: the band outside which the source has no power."""

    @abstractmethod
    def pseudo_inputs(self, system, omega: np.ndarray) -> tuple[InputSet, np.ndarray]:
        """PEM columns on the nodes ``omega`` (rad/s, increasing) for the train–bridge ``system``:
        the input set and each column's node index (columns sorted by node)."""

    @abstractmethod
    def sampler(self, system, time: np.ndarray) -> SourceSampler:
        """A :class:`SourceSampler` on the uniform times ``time`` (s)."""

    def attrs(self) -> dict:
        """What a result records of the source (e.g. which earthquake input)."""
        return {}


# ----------------------------------------------------------------------------------------------
# The earthquake
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EarthquakeSource(RandomSource):
    """The multi-support earthquake (docs/model.md §5, §13): ``motion`` the lateral and vertical
    Clough–Penzien process with wave passage; ``spatial`` (optional) the spatially varying input,
    its 2N × 2N cross-PSD matrix decomposed keeping 1 − ``truncation`` of its variance per ω."""

    motion: GroundMotion
    spatial: SpatialGroundMotion | None = None
    truncation: float = TRUNCATION

    name = "earthquake"
    steady_start = False  # g_e(0) = 0: switched on by the modulation
    prewarped = True

    def band(self) -> tuple[float, float]:
        return tuple(self.motion.band)

    def pseudo_inputs(self, system, omega):
        """Coherent input with wave passage: the two eigenpairs of the 2×2 lateral–vertical PSD
        matrix per ω (Eq. 20). Spatially varying input: the eigenpairs of the 2N × 2N matrix of
        all foundations that carry 1 − ``truncation`` of its variance at each ω."""
        ve = self.motion.apparent_velocity
        if self.spatial is None:
            lam, vectors = self.motion.pseudo_factors(omega)  # (nω, 2), (nω, 2, 2)
            amplitude = np.sqrt(np.clip(lam, 0.0, None))[:, None, :] * vectors  # (nω, c, m)
            node, pair = np.nonzero(lam > 0.0)  # a zero eigenvalue gives a column of zeros
            columns = PseudoEarthquake.wave_passage(
                omega[node], amplitude[node, :, pair].T, self.motion.lags(system.bridge.foundation_x),
                self.motion.modulation, ve)
            return columns, node
        factors = self.spatial.pseudo_factors(omega, self.truncation)
        node, pair = np.nonzero(np.arange(factors.amplitudes.shape[-1])[None, :] < factors.counts[:, None])
        columns = PseudoEarthquake(
            omega[node],
            np.moveaxis(factors.amplitudes[node, :, :, pair], 0, -1),  # (N, 2, k), phases included
            self.spatial.lags(), self.spatial.modulation, ve)
        return columns, node

    def sampler(self, system, time, n_lines: int = DEFAULT_EARTHQUAKE_LINES) -> "EarthquakeSampler":
        return EarthquakeSampler(self, system, np.asarray(time, dtype=float), n_lines)

    def attrs(self) -> dict:
        return {"earthquake_input": "spatially varying (2N x 2N)" if self.spatial is not None else "wave passage"}


class EarthquakeSampler(SourceSampler):
    """Earthquake samples (:mod:`tbsym.solve.excitation.samples`): the unmodulated process of the
    left abutment (or, spatially varying, of every foundation), drawn on the run's times from
    before t0 by the largest lag, read by every ground point at its own lag."""

    def __init__(self, source: EarthquakeSource, system, time: np.ndarray, n_lines: int):
        self.motion = source.motion
        # a fully coherent spatial table (γ ≡ 1, one site) is exactly the wave-passage input
        spatial = source.spatial
        self.spatial = None if spatial is None or spatial.is_fully_coherent else spatial
        self.foundation_x = system.bridge.foundation_x
        self.n_lines = int(n_lines)
        ve = self.motion.apparent_velocity
        dt = float(time[1] - time[0])
        x = system.train.wheelset_x(time)
        farthest = max(system.bridge.length, float(x.max()) if x.size else 0.0)
        largest_lag = farthest / ve if math.isfinite(ve) else 0.0
        self.lead_steps = int(math.ceil(largest_lag / dt)) + 2
        self.dt = dt
        self.times = time[0] + dt * np.arange(-self.lead_steps, time.size)
        self.run_times = time  # s, the run's steps (the samples read ahead along them)

    def inputs(self, seed, first, count, width, offset):
        ve = self.motion.apparent_velocity
        if self.spatial is not None:  # one process per foundation, from the full 2N × 2N matrix
            samples = self.spatial.stationary().sample(self.times, count, seed, first, self.n_lines)
            histories = [np.ascontiguousarray(samples[q].transpose(1, 3, 2, 0))  # (N, nt, 2, count)
                         for q in ("displacement", "velocity", "acceleration")]
            return SpatialGroundSamples(self.times[0], self.dt, histories, self.spatial.lags(),
                                        self.spatial.modulation, width, offset, apparent_velocity=ve,
                                        run_times=self.run_times)
        stationary = replace(self.motion, modulation=Unmodulated())
        samples = stationary.sample(self.times, [0.0], count, seed, first, self.n_lines, dtype=self.dtype)
        histories = [np.ascontiguousarray(samples[q][:, 0].transpose(2, 1, 0))  # (nt, 2, count)
                     for q in ("displacement", "velocity", "acceleration")]
        return LaggedGroundSamples(self.times[0], self.dt, histories, self.motion.modulation, width, offset,
                                   foundation_x=self.foundation_x, apparent_velocity=ve, run_times=self.run_times)

    def bytes_per_sample(self) -> int:
        # the spatial tables are float64 whatever the precision asked
        processes, itemsize = (1, self.dtype.itemsize) if self.spatial is None else (self.spatial.n_foundations, 8)
        return 2 * 3 * 2 * processes * self.times.size * itemsize  # the samples and their time-major copy

    def attrs(self) -> dict:
        return {"n_lines_earthquake": self.n_lines}


# ----------------------------------------------------------------------------------------------
# The track irregularity
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IrregularitySource(RandomSource):
    """The track irregularity (docs/model.md §6): three independent profiles (ry, rθ, rz) of
    ``irregularity``, read by the wheelsets of a train at ``speed`` (m/s); ``steady_start``:
    start in the steady state on rigid ground (docs/model.md §8), else from rest."""

    irregularity: TrackIrregularity
    speed: float
    steady_start: bool = True

    name = "irregularity"
    prewarped = True

    def band(self) -> tuple[float, float]:
        return tuple(self.irregularity.time_band(self.speed))

    def pseudo_inputs(self, system, omega):
        """One column per component per ω node (Eqs. 32–33), component by component (each
        component's columns one run: its loads are one block)."""
        psd = self.irregularity.psd_time(omega, self.speed)  # (nω, 3)
        component, node = np.nonzero(psd.T > 0.0)
        columns = PseudoIrregularity(omega=omega[node], component=component,
                                     amplitude=np.sqrt(psd[node, component]),
                                     wheelset_lag=system.train.wheelset_lag)
        return columns, node

    def sampler(self, system, time, n_lines: int = DEFAULT_IRREGULARITY_LINES) -> "IrregularitySampler":
        return IrregularitySampler(self, system, np.asarray(time, dtype=float), n_lines)


class IrregularitySampler(SourceSampler):
    """Irregularity samples: three profiles per sample, each a finite sum of spectral lines
    (:meth:`TrackIrregularity.sample`), tabulated over the wheelsets' range of the run."""

    def __init__(self, source: IrregularitySource, system, time: np.ndarray, n_lines: int):
        self.irregularity = source.irregularity
        self.speed = float(source.speed)
        self.n_lines = int(n_lines)
        x = system.train.wheelset_x(time)
        self.positions = x  # (nt, Nv, 4) m: the wheelsets' positions at the run's steps
        self.x_range = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)
        if source.steady_start and system.n_vehicles:
            self.steady_lines = HarmonicLines(self.irregularity.spectral_lines(self.n_lines)[0], self.speed)

    def inputs(self, seed, first, count, width, offset):
        profiles = self.irregularity.sample(count, seed, first, self.n_lines, dtype=self.dtype)
        profiles.prepare(*self.x_range)
        return SampledIrregularity(profiles, self.speed, width, offset, positions=self.positions)

    def line_coefficients(self, inputs: SampledIrregularity, width: int) -> np.ndarray:
        series = inputs.profiles.series  # rows 3s + c: sample s, component c; columns: lines
        count = inputs.profiles.n_samples
        half = series.cos_amplitude.size // count
        coefficients = np.zeros((2 * half, width))
        live = slice(inputs.offset, inputs.offset + count)
        coefficients[:half, live] = series.cos_amplitude.reshape(count, -1).T
        coefficients[half:, live] = series.sin_amplitude.reshape(count, -1).T
        return coefficients

    def bytes_per_sample(self) -> int:
        step = self.irregularity.sample(1, 0, n_frequencies=self.n_lines).grid_step
        n_nodes = int((self.x_range[1] - self.x_range[0]) / step) + 8
        tables = 5 * 3 * self.dtype.itemsize * n_nodes  # interpolation tables of orders 0…4, 3 components
        return int(tables + 2 * 3 * self.n_lines * 8)  # and the line coefficients (steady start)

    def attrs(self) -> dict:
        return {"n_lines_irregularity": self.n_lines}
