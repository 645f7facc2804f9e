"""The track-irregularity input: three uncorrelated profiles along the track, as PSDs and seeded samples.

Track irregularities (Sect. 2.4, Eq. 10; docs/model.md §6): :class:`TrackIrregularity`, three
mutually uncorrelated profiles along the track, component order
(alignment ry [m], cross level rθ [rad], vertical profile rz [m]).

PSD convention: two-sided in Ω (rad/m), or in ω (rad/s) at a train speed (Eq. 10), see :mod:`tbsym.solve.excitation.spectra`.

Samples follow the spectral representation of :mod:`tbsym.solve.excitation.spectral_sampling` (stream 2):
one fixed function of position per profile, which every wheelset reads at its own position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbsym.solve.model.defaults import CASE as _CASE
from tbsym.solve.excitation.spectra import (
    DEFAULT_TRACK_BAND,
    TRACK_COMPONENTS,
    TRACK_SPECTRA,
    cell_integrals,
    track_spectrum,
    two_sided_band_integral,
)
from tbsym.solve.excitation.spectral_sampling import (
    IRREGULARITY_STREAM,
    HarmonicSeries,
    band_lines,
    check_sampling,
    standard_normals,
)
from tbsym.validation import Errors, InputError, check_band, check_integer, check_number, check_table

#: Harmonic lines of irregularity samples: ΔΩ ≈ 1.17e-3 rad/m over the paper's band,
#: period 2π/ΔΩ ≈ 5.4 km of track.
DEFAULT_IRREGULARITY_LINES = 2048


class IrregularitySamples:
    """Seeded track-irregularity profiles, evaluable at any positions along the track.

    Profile s, component c (TRACK_COMPONENTS order: alignment m, cross level rad, vertical
    profile m) is ``r(x) = Σ_n A_n cos Ω_n x + B_n sin Ω_n x`` (x in m), row ``3·s + c`` of
    ``series`` (a :class:`HarmonicSeries`). Every wheelset reads the same profile at its own
    position, so with ``x_q(t) = V·t − offset_q`` the lag relation
    ``r_q(t) = r_1(t − offset_q/V)`` holds exactly. :meth:`evaluate` interpolates, with error
    at most ``error_bound`` (≤ tolerance) times the sup of the quantity; :meth:`exact` sums
    the lines directly (slow; for checks).
    """

    def __init__(self, series: HarmonicSeries, seed: int, first_sample: int):
        self.series = series
        self.seed = seed
        self.first_sample = first_sample

    @property
    def n_samples(self) -> int:
        return self.series.rows // 3

    @property
    def grid_step(self) -> float:
        """Spacing of the interpolation nodes, m."""
        return self.series.grid_step

    @property
    def error_bound(self) -> float:
        return self.series.error_bound

    @property
    def period(self) -> float:
        """2π/ΔΩ (m): the profiles' correlation is almost periodic with this length; keep routes shorter."""
        return self.series.period

    def prepare(self, x_min: float, x_max: float, derivatives=(0, 1, 2)) -> None:
        """Build the interpolation tables for positions in [x_min, x_max] (m) at once."""
        self.series.prepare(x_min, x_max, [check_integer("derivative", k, 0) for k in derivatives])

    def evaluate(self, x, derivative: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """``d^k r/dx^k`` at ``x`` (m, any shape), interpolated: ``(n_samples, 3, *x.shape)``.

        Units m/m^k (alignment, vertical profile) and rad/m^k (cross level); time derivatives
        along a train at speed V are V^k times these (Eq. 33), in the series' dtype. ``out``:
        optional C-contiguous array of the result's shape and dtype to write into (saves page
        faults when called in a loop).
        Each call has a fixed cost per block of 96 rows: ask for many positions at once (for
        example all wheelsets over a few hundred time steps) rather than one step at a time.
        """
        k = check_integer("derivative", derivative, 0)
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            raise InputError("x: expected finite positions (m)")
        shape = (self.n_samples, 3) + x.shape
        dtype = self.series.dtype
        if out is not None and (out.shape != shape or not out.flags.c_contiguous or out.dtype != dtype):
            raise InputError(f"out: expected a C-contiguous {dtype} array of shape {shape}")
        buffers = None if out is None else [out.reshape(self.series.rows, x.size)]
        (values,) = self.series.interpolate(x, (k,), out=buffers)
        return values.reshape(shape)

    def exact(self, x, derivative: int = 0) -> np.ndarray:
        """Like :meth:`evaluate` by direct summation of the lines."""
        k = check_integer("derivative", derivative, 0)
        x = np.asarray(x, dtype=float)
        return self.series.exact(x, k).reshape((self.n_samples, 3) + x.shape)


@dataclass(frozen=True)
class TrackIrregularity:
    """Track irregularities: three uncorrelated stationary profiles (alignment, cross level, vertical profile).

    ``kind``: a name in :data:`tbsym.solve.excitation.spectra.TRACK_SPECTRA` ("german_high",
    "german_low"); ``band``: (low, high) spatial frequencies in rad/m, default
    [0.01·2π, 0.4·2π]; no power outside it.
    """

    kind: str = _CASE["excitation"]["irregularity"]["kind"]
    band: tuple[float, float] = DEFAULT_TRACK_BAND

    def __post_init__(self):
        track_spectrum(self.kind)
        object.__setattr__(self, "band", check_band(self.band, "band"))

    @classmethod
    def from_dict(cls, d, where: str = "irregularity") -> "TrackIrregularity":
        """From a table with optional keys ``kind`` and ``band`` ([low, high] rad/m); errors name
        ``where.key``."""
        check_table(d, where)
        problems = Errors()
        problems.keys(d, ("kind", "band"), where)
        kind = problems.choice(d, "kind", where, cls.kind, sorted(TRACK_SPECTRA))
        band = problems.band(d, "band", where, cls.band)
        problems.raise_if_any()
        return cls(kind, band)

    @property
    def spectrum(self):
        return track_spectrum(self.kind)

    def psd_spatial(self, Omega) -> np.ndarray:
        """``(nΩ, 3)`` two-sided PSDs at spatial frequencies Ω (rad/m, flattened):
        m²/(rad/m), rad²/(rad/m), m²/(rad/m); zero where |Ω| is outside ``band``."""
        o = np.asarray(Omega, dtype=float).ravel()
        inside = (np.abs(o) >= self.band[0]) & (np.abs(o) <= self.band[1])
        return np.where(inside[:, None], self.spectrum.psd(o), 0.0)

    def psd_time(self, omega, V: float) -> np.ndarray:
        """``(nω, 3)`` two-sided PSDs in time for train speed V (m/s, > 0), Eq. (10):
        ``S(ω) = S(Ω = ω/V)/V``, in m²/(rad/s), rad²/(rad/s), m²/(rad/s); zero outside the band."""
        V = check_number("V", V, minimum=0.0, include_minimum=False)
        return self.psd_spatial(np.asarray(omega, dtype=float) / V) / V

    def time_band(self, V: float) -> tuple[float, float]:
        """The band in time frequency for speed V (m/s): (Ω_low·V, Ω_high·V) rad/s."""
        V = check_number("V", V, minimum=0.0, include_minimum=False)
        return self.band[0] * V, self.band[1] * V

    def variance(self, derivative: int = 0) -> np.ndarray:
        """``(3,)`` variances of ``d^k r/dx^k``: ``2∫_band Ω^{2k} S(Ω) dΩ`` (m²/m^{2k}, rad²/m^{2k})."""
        k = check_integer("derivative", derivative, 0)
        return np.array(
            [
                two_sided_band_integral(lambda o, c=c: self.spectrum.psd(np.array([o]))[0, c], self.band, 2 * k)
                for c in range(len(TRACK_COMPONENTS))
            ]
        )

    def spectral_lines(self, n_frequencies: int = DEFAULT_IRREGULARITY_LINES):
        """Midpoints ``Omega (n,)`` (rad/m) and the PSDs integrated over each cell ``(n, 3)``
        (m², rad², one side of the line): the profiles' covariance is ``Σ_n 2·W_n cos(Ω_n Δx)``."""
        n = check_integer("n_frequencies", n_frequencies, 1)
        edges, Omega = band_lines(self.band, n)
        return Omega, cell_integrals(self.psd_spatial, edges)

    def sample(
        self,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_IRREGULARITY_LINES,
        tolerance: float = 1e-6,
        dtype=np.float64,
    ) -> IrregularitySamples:
        """Seeded profiles of the three components (see :class:`IrregularitySamples`).

        The profiles repeat every 2π·n_frequencies/(Ω_high − Ω_low) metres (≈ 5.4 km by
        default): keep the route shorter. ``tolerance`` bounds the interpolation error of
        :meth:`IrregularitySamples.evaluate` relative to the sup of the quantity; ``dtype``
        (float64 or float32) that of its tables and values (:class:`HarmonicSeries`).
        """
        n_samples, seed, first_sample, n_frequencies = check_sampling(n_samples, seed, first_sample, n_frequencies)
        tolerance = check_number("tolerance", tolerance, minimum=1e-14, maximum=1e-1)
        Omega, weights = self.spectral_lines(n_frequencies)
        amplitude = np.sqrt(2.0 * weights.T)  # (3, nf)
        normals = standard_normals(seed, first_sample, n_samples, IRREGULARITY_STREAM, (2, 3, n_frequencies))
        series = HarmonicSeries(
            Omega,
            (normals[:, 0] * amplitude).reshape(3 * n_samples, n_frequencies),
            (normals[:, 1] * amplitude).reshape(3 * n_samples, n_frequencies),
            tolerance,
            dtype,
        )
        return IrregularitySamples(series, seed, first_sample)
