"""Spatially varying ground motion: loss of coherence, wave passage and a different site per foundation.

Beyond the paper (issue 9). The N foundations at ``x_f`` (m) each have a lateral (y) and a
vertical (z, down) free-field acceleration. Their two-sided cross-PSD matrix (docs/model.md §7) is

    S_{fc,gd}(ω) = γ_fg(|x_f − x_g|, ω) · ρ_cd · sqrt(S_fc(ω)·S_gd(ω)) · e^{−iω(t_f − t_g)},

order foundation-major ``2f + c`` with c = 0 lateral, 1 vertical (2N × 2N, m²/s³), where

- ``S_fc`` is the Clough–Penzien PSD of component c at foundation f's site (Eq. 43; the
  base motion's spectra unless a :class:`Site` is given for f);
- ``ρ = [[1, ρ_hv], [ρ_hv, 1]]`` the lateral–vertical coupling of Eq. (9), applied within and
  across foundations (``GroundMotion.coherence``);
- ``γ_fg`` the real *lagged* coherency (the loss of coherence once the arrival delays are
  removed): :class:`~tbsym.solve.excitation.coherency_models.WavePassage` (γ = 1, the paper), ``HarichandranVanmarcke``,
  ``LucoWong`` (:mod:`tbsym.solve.excitation.coherency_models`), or any object with the same ``__call__``;
- ``t_f = x_f / ve`` the wave-passage delay (``GroundMotion.apparent_velocity``; inf: none).

Sign convention: ``S_ij = E[A_i A_jᴴ]`` for harmonic amplitudes ``a_i(t) = A_i e^{iωt}``, i.e.
``R_ij(τ) = E[a_i(t + τ)·a_j(t)] = ∫ S_ij(ω) e^{iωτ} dω`` — the convention of the pseudo
excitations (:class:`tbsym.solve.excitation.inputs.PseudoEarthquake`, ``Σ ã ãᴴ``). Foundation f receiving
the wave t_f late has ``A_f ∝ e^{−iωt_f}``, hence the factor ``e^{−iω(t_f − t_g)}``; texts
using ``S_ij = E[A_i* A_j]`` write its conjugate ``e^{−iω(x_j − x_i)/ve}``.

The product form is positive semi-definite whenever the coherency matrix ``[γ_fg]`` is (a
Schur product of PSD matrices); the built-in models are (sums of exponential and Gaussian
kernels of the distance). A user coherency that is not raises InputError naming the frequency
and the smallest eigenvalue (:func:`check_positive_semidefinite`).

Uniform modulation travels with the wave: foundation f accelerates ``g_e(t − t_f)·x_f(t − t_f)``
(docs/model.md §5), the x_f jointly stationary with the lagged matrix (the one above without the
phase). With γ ≡ 1 and one site for all foundations this is exactly
:class:`tbsym.solve.excitation.ground_motion.GroundMotion`.

PEM (:meth:`SpatialGroundMotion.pseudo_factors`): per ω the Hermitian matrix is decomposed,
``S = Σ_m λ_m q_m q_mᴴ``, and the fewest eigenpairs (largest first) whose eigenvalues carry at
least ``1 − tolerance`` of the trace (the total variance density of all foundation components)
are kept. The discarded part E is PSD with ``trace(E) ≤ tolerance·trace(S)``; for any linear
output ``y = h·a`` its PSD is then under-estimated by ``hᴴEh ≤ |h|²·tolerance·trace(S)``.
The amplitudes ``sqrt(λ_m)·q_m`` (including the wave-passage phases) plug into
``PseudoEarthquake(omega, amplitude, lags, modulation)``.

Monte Carlo (:meth:`SpatialGroundMotion.sample`): the spectral representation of
:mod:`tbsym.solve.excitation.spectral_sampling` with one factor of the cell-integrated 2N × 2N lagged matrix per
line (eigen factor, every eigenpair kept); each foundation then reads its own series at
``t − t_f``. Samples are reproducible per (seed, sample index) on their own random stream.

Units: x in m, ω in rad/s, t in s, PSDs two-sided in (m/s²)²·s/rad = m²/s³, ve in m/s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from tbsym.solve.excitation.coherency_models import WavePassage, coherency_from_dict
from tbsym.solve.excitation.ground_motion import (
    DEFAULT_EARTHQUAKE_LINES,
    QUANTITIES,
    SPECTRUM_TYPES,
    GroundMotion,
    GroundMotionSamples,
)
from tbsym.solve.excitation.modulation import Unmodulated
from tbsym.solve.excitation.spectral_sampling import HarmonicSeries, check_sampling, sample_generator
from tbsym.solve.excitation.spectra import CloughPenzien, cell_integrals
from tbsym.validation import Errors, InputError, check_integer, check_keys, check_number, check_table

__all__ = [
    "SPATIAL_EARTHQUAKE_STREAM",
    "SPATIAL_KEYS",
    "Site",
    "PseudoFactors",
    "SpatialGroundMotion",
    "check_positive_semidefinite",
]

#: Random stream of spatially varying earthquake samples (1: GroundMotion, 2: irregularities).
SPATIAL_EARTHQUAKE_STREAM = 3

#: Keys of an earthquake table read here on top of those of ``GroundMotion.from_dict``.
SPATIAL_KEYS = ("coherency", "sites")

#: Relative tolerance of the PSD check: an eigenvalue below ``−PSD_TOLERANCE·trace`` is an error.
PSD_TOLERANCE = 1e-10

_BYTES_PER_BLOCK = 16 * 2**20

# Spectral keys of a GroundMotion table, by the spectrum they set (see GroundMotion.from_dict).
_LATERAL_PARAMETER_KEYS = ("S0h", "omega_gh", "zeta_gh", "filter_ratio")
_VERTICAL_RATIO_KEYS = ("vertical_intensity_ratio", "vertical_frequency_ratio")
_SCALING_KEYS = ("target_pga", "peak_factor")


# ---------------------------------------------------------------------------------------
# Sites and the PSD check
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Site:
    """The free-field spectra at one foundation: lateral and vertical :class:`CloughPenzien` (m²/s³),
    or tabulated ones (any of ``ground_motion.SPECTRUM_TYPES``: a design spectrum's PSDs)."""

    lateral: CloughPenzien
    vertical: CloughPenzien

    def __post_init__(self):
        for name in ("lateral", "vertical"):
            if not isinstance(getattr(self, name), SPECTRUM_TYPES):
                raise InputError(f"site {name} = {getattr(self, name)!r}: expected a CloughPenzien spectrum "
                                 "or a TabulatedPSD")

    @classmethod
    def of(cls, motion: GroundMotion) -> "Site":
        return cls(motion.lateral, motion.vertical)

    def psd(self, omega) -> np.ndarray:
        """``(nω, 2)`` lateral and vertical two-sided PSDs (m²/s³) at ω (rad/s, flattened), no band limit."""
        w = np.asarray(omega, dtype=float).ravel()
        return np.stack([self.lateral.psd(w), self.vertical.psd(w)], axis=-1)


def check_positive_semidefinite(matrices, omega, where: str = "cross-PSD matrix", eigenvalues=None) -> None:
    """Raise InputError unless every ``matrices[k]`` (Hermitian, (nω, n, n)) is positive semi-definite.

    The criterion is ``λ_min ≥ −1e-10·trace`` (round-off of a singular matrix passes); the message
    names the first frequency ``omega[k]`` (rad/s) that fails and its smallest eigenvalue (unit of
    the matrix: m²/s³ for ground accelerations). ``eigenvalues`` (nω, n): already computed ones.
    """
    values = np.linalg.eigvalsh(matrices) if eigenvalues is None else eigenvalues
    smallest = values.min(axis=-1) if values.shape[-1] else np.zeros(values.shape[:-1])
    scale = np.abs(values).sum(axis=-1)
    bad = np.flatnonzero(smallest < -PSD_TOLERANCE * scale)
    if bad.size:
        k = int(bad[0])
        w = np.asarray(omega, dtype=float).ravel()[k]
        raise InputError(
            f"{where} is not positive semi-definite at omega = {w:.6g} rad/s: smallest eigenvalue "
            f"{smallest[k]:.4g} (trace {np.trace(matrices[k]).real:.4g}); check the coherency model "
            "and the sites"
        )


class PseudoFactors(NamedTuple):
    """Truncated eigen-factors of the 2N × 2N cross-PSD matrix, per frequency.

    ``amplitudes`` (nω, N, 2, m_max) complex, m/s²·sqrt(s/rad): pseudo excitation m of node k
    accelerates foundation f, component c by ``amplitudes[k, f, c, m]·g_e(t − t_f)·e^{iωt}``
    (wave-passage phase included); slots m ≥ counts[k] are zero.
    ``counts`` (nω,): eigenpairs kept. ``retained_fraction`` (nω,): their share of the trace (the
    total PSD of all foundation components; 1 where the matrix is zero).
    """

    amplitudes: np.ndarray
    counts: np.ndarray
    retained_fraction: np.ndarray


# ---------------------------------------------------------------------------------------
# The spatial ground motion
# ---------------------------------------------------------------------------------------


class SpatialGroundMotion:
    """Ground accelerations of N foundations with coherency loss, wave passage and sites (module notes).

    ``base``: :class:`GroundMotion` giving the default spectra, ρ_hv (``coherence``), the
    modulation g_e, the apparent velocity ve (m/s) and the band (rad/s); ``foundation_x``: (N,)
    foundation positions along the track (m; e.g. ``BridgeModel.foundation_x``);
    ``coherency``: lagged coherency model (default :class:`WavePassage`); ``sites``: None or a
    sequence of N entries, each a :class:`Site` or None (None: the base spectra).
    """

    def __init__(self, base: GroundMotion, foundation_x, coherency=None, sites: Sequence | None = None):
        if not isinstance(base, GroundMotion):
            raise InputError(f"base = {base!r}: expected a GroundMotion")
        x = np.asarray(foundation_x, dtype=float)
        if x.ndim != 1 or x.size < 1 or not np.all(np.isfinite(x)):
            raise InputError(f"foundation_x = {foundation_x!r}: expected a 1-D array of finite positions (m)")
        coherency = WavePassage() if coherency is None else coherency
        if not callable(coherency):
            raise InputError(f"coherency = {coherency!r}: expected a coherency model (callable γ(distance, omega))")
        if sites is None:
            sites = [None] * x.size
        sites = list(sites)
        if len(sites) != x.size:
            raise InputError(f"sites: {len(sites)} entries for {x.size} foundations: expected one per foundation")
        for f, site in enumerate(sites):
            if site is not None and not isinstance(site, Site):
                raise InputError(f"sites[{f}] = {site!r}: expected a Site or None")
        self.base = base
        self.foundation_x = x
        self.coherency = coherency
        self.sites = tuple(Site.of(base) if s is None else s for s in sites)
        self._custom_sites = any(s is not None for s in sites)
        self._distance = np.abs(x[:, None] - x[None, :])

    # -- properties -------------------------------------------------------------------

    @property
    def n_foundations(self) -> int:
        return self.foundation_x.size

    @property
    def modulation(self):
        """g_e(t) of the base motion (dimensionless); foundation f uses g_e(t − t_f)."""
        return self.base.modulation

    @property
    def apparent_velocity(self) -> float:
        return self.base.apparent_velocity

    @property
    def band(self) -> tuple[float, float]:
        return self.base.band

    @property
    def is_fully_coherent(self) -> bool:
        """True for γ ≡ 1 and one site everywhere: then this is exactly the base GroundMotion."""
        return isinstance(self.coherency, WavePassage) and not self._custom_sites

    def lags(self, x=None) -> np.ndarray:
        """Wave-passage delays ``x/ve`` (s) of the foundations (or of positions ``x``, m); zeros if ve = inf."""
        return self.base.lags(self.foundation_x if x is None else x)

    # -- PSD matrices -----------------------------------------------------------------

    def site_psd(self, omega) -> np.ndarray:
        """``(nω, N, 2)`` auto-PSDs (m²/s³) of every foundation and component; zero outside the band."""
        w = np.asarray(omega, dtype=float).ravel()
        inside = (np.abs(w) >= self.band[0]) & (np.abs(w) <= self.band[1])
        values = np.stack([site.psd(w) for site in self.sites], axis=1)  # (nω, N, 2)
        return np.where(inside[:, None, None], values, 0.0)

    def coherency_matrix(self, omega) -> np.ndarray:
        """``(nω, N, N)`` lagged coherency γ_fg(ω) between the foundations (validated)."""
        w = np.asarray(omega, dtype=float).ravel()
        n = self.n_foundations
        gamma = np.asarray(self.coherency(self._distance, w))
        if gamma.shape != (w.size, n, n) or not np.all(np.isfinite(gamma)) or np.iscomplexobj(gamma):
            raise InputError(
                f"coherency {self.coherency!r}: returned shape {gamma.shape}, expected real finite "
                f"values of shape ({w.size}, {n}, {n})"
            )
        off_unit_diagonal = np.abs(np.diagonal(gamma, axis1=1, axis2=2) - 1.0) > 1e-12
        if np.max(np.abs(gamma), initial=0.0) > 1.0 + 1e-12 or np.any(off_unit_diagonal):
            raise InputError(f"coherency {self.coherency!r}: expected |γ| ≤ 1 and γ = 1 at zero distance")
        if np.max(np.abs(gamma - np.swapaxes(gamma, 1, 2)), initial=0.0) > 1e-12:
            raise InputError(f"coherency {self.coherency!r}: expected γ_fg = γ_gf")
        return gamma

    def lagged_psd_matrix(self, omega) -> np.ndarray:
        """``(nω, 2N, 2N)`` real symmetric PSD matrix (m²/s³) of the un-delayed processes x_f (no phase).

        Entry ``(2f + c, 2g + d) = γ_fg·ρ_cd·sqrt(S_fc·S_gd)``; ω (rad/s) flattened.
        """
        w = np.asarray(omega, dtype=float).ravel()
        n = self.n_foundations
        root = np.sqrt(self.site_psd(w)).reshape(w.size, 2 * n)
        rho = np.array([[1.0, self.base.coherence], [self.base.coherence, 1.0]])
        gamma = self.coherency_matrix(w)
        coupling = (gamma[:, :, None, :, None] * rho[None, None, :, None, :]).reshape(w.size, 2 * n, 2 * n)
        return root[:, :, None] * coupling * root[:, None, :]

    def _phase(self, omega) -> np.ndarray:
        """``(nω, 2N)`` wave-passage factors e^{−iω t_f} per foundation component."""
        w = np.asarray(omega, dtype=float).ravel()
        lag = np.repeat(self.lags(), 2)
        return np.exp(-1j * w[:, None] * lag[None, :])

    def psd_matrix(self, omega) -> np.ndarray:
        """``(nω, 2N, 2N)`` complex Hermitian cross-PSD matrix (m²/s³) of the foundation accelerations.

        Order foundation-major, (lateral, vertical); ``S(−ω) = conj(S(ω))``; zero outside the band;
        ω (rad/s) flattened. Entry ``(i, j) = E[A_i A_jᴴ]`` (module notes on the sign).
        """
        phase = self._phase(omega)
        return phase[:, :, None] * self.lagged_psd_matrix(omega) * np.conj(phase)[:, None, :]

    # -- PEM --------------------------------------------------------------------------

    def pseudo_factors(self, omega, tolerance: float = 1e-3) -> PseudoFactors:
        """Eigen-factors of :meth:`psd_matrix` carrying ``1 − tolerance`` of the trace per ω (module notes).

        ``omega`` (rad/s, flattened); ``tolerance`` in [0, 1): discarded variance over the trace at
        each ω (0 keeps every eigenpair above 1e-13 of the trace). Raises InputError when the
        matrix is not positive semi-definite at some ω.
        """
        tolerance = check_number("tolerance", tolerance, minimum=0.0, maximum=1.0, include_maximum=False)
        w = np.asarray(omega, dtype=float).ravel()
        n = self.n_foundations
        lagged = self.lagged_psd_matrix(w)
        # the phases are a unitary similarity: decompose the real matrix, rotate the vectors
        eigenvalues, vectors = np.linalg.eigh(lagged)
        check_positive_semidefinite(lagged, w, "cross-PSD matrix of the foundation accelerations", eigenvalues)
        eigenvalues = np.clip(eigenvalues[:, ::-1], 0.0, None)  # descending
        vectors = vectors[:, :, ::-1]
        total = eigenvalues.sum(axis=1)  # the trace, round-off negatives dropped
        carried = np.cumsum(eigenvalues, axis=1)
        enough = carried >= ((1.0 - tolerance) - 1e-13) * total[:, None]
        counts = np.where(total > 0.0, np.argmax(enough, axis=1) + 1, 0)
        m_max = int(counts.max(initial=0))
        keep = np.arange(m_max)[None, :] < counts[:, None]
        amplitude = vectors[:, :, :m_max] * np.sqrt(eigenvalues[:, :m_max])[:, None, :] * keep[:, None, :]
        amplitude = self._phase(w)[:, :, None] * amplitude  # (nω, 2N, m)
        retained = np.ones(w.size)
        positive = total > 0.0
        retained[positive] = carried[positive, counts[positive] - 1] / total[positive]
        return PseudoFactors(amplitude.reshape(w.size, n, 2, m_max), counts, retained)

    # -- Monte Carlo samples ------------------------------------------------------------

    def stationary(self) -> "SpatialGroundMotion":
        """The un-delayed stationary processes x_f themselves: the same lagged matrix, sites and
        coherency with g_e ≡ 1 and no wave passage (ve = inf), so that :meth:`sample` returns
        ``x_f(t)`` (m/s², m/s, m) for the caller to read at ``t − t_f`` under ``g_e(t − t_f)``
        (Monte Carlo interpolates the smooth x, not the modulated product). Samples keep their
        stream: sample i of the result is the x of sample i of this motion."""
        base = replace(self.base, modulation=Unmodulated(), apparent_velocity=math.inf)
        return SpatialGroundMotion(base, self.foundation_x, self.coherency,
                                   self.sites if self._custom_sites else None)

    def spectral_lines(self, n_frequencies: int = DEFAULT_EARTHQUAKE_LINES):
        """Line midpoints ``omega (n,)`` (rad/s) over the band and the lagged PSD matrix integrated over
        each cell ``(n, 2N, 2N)`` (m²/s⁴, one side of the line); raises InputError if a cell is not PSD."""
        n_frequencies = check_integer("n_frequencies", n_frequencies, 2)
        edges = np.linspace(self.band[0], self.band[1], n_frequencies + 1)
        omega = 0.5 * (edges[1:] + edges[:-1])
        cells = cell_integrals(self.lagged_psd_matrix, edges)
        return omega, cells

    def _line_factors(self, n_frequencies: int):
        omega, cells = self.spectral_lines(n_frequencies)
        mu, u = np.linalg.eigh(cells)
        where = "cross-PSD matrix (cell integrals) of the foundation accelerations"
        check_positive_semidefinite(cells, omega, where, mu)
        return omega, u * np.sqrt(2.0 * np.clip(mu, 0.0, None))[:, None, :]  # (n, row, mode)

    def sample(
        self,
        t,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_EARTHQUAKE_LINES,
        quantities=QUANTITIES,
        tolerance: float = 1e-6,
    ) -> GroundMotionSamples:
        """Seeded ground acceleration, velocity and displacement samples at the N foundations.

        ``t`` (s, 1-D). Foundation f: ``a_f(t) = g_e(t − t_f)·x_f(t − t_f)``, the x_f sampled jointly
        from the lagged matrix; velocity and displacement are the same lines divided by iω and −ω²
        with the same lagged g_e (the PEM convention of Eq. 29, as ``GroundMotion.sample``).
        Returns :class:`GroundMotionSamples` with ``(n_samples, N, 2, nt)`` arrays (m/s², m/s, m).
        Sample s is global sample ``first_sample + s``, a function of (seed, its index,
        n_frequencies, the model) only. ``tolerance`` bounds the interpolation error relative to
        the sup of each stationary quantity. When :attr:`is_fully_coherent`, the samples are
        exactly those of ``base.sample`` (same seeds and stream).
        """
        if self.is_fully_coherent:
            return self.base.sample(
                t, self.foundation_x, n_samples, seed, first_sample, n_frequencies, quantities, tolerance
            )
        n_samples, seed, first_sample, n_frequencies = check_sampling(n_samples, seed, first_sample, n_frequencies)
        tolerance = check_number("tolerance", tolerance, minimum=1e-14, maximum=1e-1)
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InputError("t: expected a 1-D array of finite times (s)")
        quantities = tuple(quantities)
        if not quantities or any(q not in QUANTITIES for q in quantities):
            raise InputError(f"quantities = {quantities!r}: expected a non-empty subset of {', '.join(QUANTITIES)}")
        quantities = tuple(q for q in QUANTITIES if q in quantities)
        orders = [{"acceleration": 0, "velocity": -1, "displacement": -2}[q] for q in quantities]

        omega, factor = self._line_factors(n_frequencies)
        n_found = self.n_foundations
        lags = self.lags()
        tau = t[None, :] - lags[:, None]  # (N, nt)
        envelope = self.modulation(tau)
        period = 2.0 * math.pi * n_frequencies / (self.band[1] - self.band[0])
        if tau.size and np.ptp(tau) > period:
            warnings.warn(
                f"earthquake samples repeat every {period:.3g} s but the lagged record spans "
                f"{np.ptp(tau):.3g} s: raise n_frequencies",
                RuntimeWarning,
                stacklevel=2,
            )
        rows = 2 * n_found
        outputs = {q: np.empty((n_samples, n_found, 2, t.size)) for q in quantities}
        chunk = int(max(1, _BYTES_PER_BLOCK // (8 * 4 * rows * max(omega.size, t.size))))
        for s0 in range(0, n_samples, chunk):
            count = min(chunk, n_samples - s0)
            normals = np.empty((count, 2, rows, omega.size))  # (sample, cos|sin, mode, line)
            for s in range(count):
                generator = sample_generator(seed, first_sample + s0 + s, SPATIAL_EARTHQUAKE_STREAM)
                normals[s] = generator.standard_normal((2, rows, omega.size))
            cos_amplitude = np.einsum("nrm,smn->srn", factor, normals[:, 0])  # (sample, row, line)
            sin_amplitude = np.einsum("nrm,smn->srn", factor, normals[:, 1])
            for f in range(n_found):
                series = HarmonicSeries(
                    omega,
                    cos_amplitude[:, 2 * f : 2 * f + 2].reshape(2 * count, omega.size),
                    sin_amplitude[:, 2 * f : 2 * f + 2].reshape(2 * count, omega.size),
                    tolerance,
                )
                for q, values in zip(quantities, series.interpolate(tau[f], orders)):
                    outputs[q][s0 : s0 + count, f] = values.reshape(count, 2, t.size) * envelope[f]
        return GroundMotionSamples(
            t=t,
            x_foundations=self.foundation_x,
            lags=lags,
            seed=seed,
            first_sample=first_sample,
            n_frequencies=n_frequencies,
            **outputs,
        )

    # -- construction from a case file ----------------------------------------------------

    @classmethod
    def from_dict(cls, d, foundation_x, where: str = "earthquake") -> "SpatialGroundMotion":
        """From an earthquake table: the keys of ``GroundMotion.from_dict`` plus

        - ``coherency``: a model name or table (:func:`coherency_from_dict`), default "wave_passage";
        - ``sites``: a list of tables, each with ``foundations`` (0-based indices into
          ``foundation_x``, 0 = left end) and spectral keys as in the earthquake table
          (``S0h`` m²/s³, ``omega_gh`` rad/s, ``zeta_gh``, ``filter_ratio``,
          ``vertical_intensity_ratio``, ``vertical_frequency_ratio``, or explicit ``lateral`` /
          ``vertical`` tables). A site's keys override the earthquake table's for that spectrum
          (unset ones are inherited); ``target_pga`` scaling of the base applies to the sites with
          the same factor, so a soft site keeps its amplification.
        """
        check_table(d, where)
        problems = Errors()
        base_table = {k: v for k, v in d.items() if k not in SPATIAL_KEYS}
        base = problems.check(GroundMotion.from_dict, base_table, where)
        if "spectrum" in d and d.get("sites"):
            # a site's keys modify the base's Clough–Penzien parameters; a design spectrum has none
            problems.add(f"{where}.sites and {where}.spectrum: sites modify the Clough–Penzien parameters; "
                         "give sites without a spectrum, or a spectrum without sites")
            d = {k: v for k, v in d.items() if k != "sites"}
        coherency = problems.check(coherency_from_dict, d.get("coherency", WavePassage.name), f"{where}.coherency")
        x = np.asarray(foundation_x, dtype=float)
        sites = problems.check(_sites_from_list, d.get("sites", []), base_table, base, x.size, f"{where}.sites")
        problems.raise_if_any()
        return cls(base, x, coherency, sites)

    def to_dict(self) -> dict:
        """Coherency and site spectra as plain values (for results metadata)."""
        to_dict = getattr(self.coherency, "to_dict", None)
        return {
            "coherency": to_dict() if to_dict else repr(self.coherency),
            "foundation_x": self.foundation_x.tolist(),
            "sites": [
                {c: _spectrum_dict(getattr(site, c)) for c in ("lateral", "vertical")} for site in self.sites
            ],
        }


def _spectrum_dict(spectrum) -> dict:
    to_dict = getattr(spectrum, "to_dict", None)
    return to_dict() if to_dict else dict(vars(spectrum))


def _sites_from_list(tables, base_table: Mapping, base: GroundMotion | None, n_foundations: int,
                     where: str) -> list:
    """Per-foundation :class:`Site` or None from the ``sites`` list of a case file.

    Each site's own keys are checked under its path ``where[i].key`` (0-based i); ``base`` None
    (the earthquake table itself is bad) checks them without building the sites."""
    if isinstance(tables, Mapping) or not isinstance(tables, (list, tuple)):
        raise InputError(f"{where} = {tables!r}: expected a list of tables {{foundations = [...], <spectral keys>}}")
    sites: list = [None] * n_foundations
    if not tables:
        return sites
    spectral = _LATERAL_PARAMETER_KEYS + _VERTICAL_RATIO_KEYS + ("lateral", "vertical")
    inherited = {k: v for k, v in base_table.items() if k in spectral + ("band",)}
    problems = Errors()
    owner: dict[int, int] = {}
    for i, table in enumerate(tables):
        here = f"{where}[{i}]"
        if problems.check(check_keys, table, ("foundations",) + spectral, here) is None:
            continue
        indices = table.get("foundations")
        if isinstance(indices, (int, np.integer)) and not isinstance(indices, bool):
            indices = [indices]
        bad = (
            not isinstance(indices, (list, tuple))
            or not indices
            or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in indices)
        )
        if bad or any(not 0 <= k < n_foundations for k in indices):
            shown = "missing" if "foundations" not in table else f"= {table['foundations']!r}"
            problems.add(f"{here}.foundations {shown}: expected a non-empty list of foundation indices "
                         f"0 … {n_foundations - 1} (0 = the left end)")
        else:
            for k in indices:
                if k in owner:
                    problems.add(f"{here}.foundations = {table['foundations']!r}: foundation {k} already has a site "
                                 f"({where}[{owner[k]}])")
                owner.setdefault(k, i)
        # the site's own keys, under its own path (those it inherits were checked with the base)
        problems.check(GroundMotion.from_dict, {k: v for k, v in table.items() if k != "foundations"}, here)
    problems.raise_if_any()
    if base is None:
        return sites
    unscaled = GroundMotion.from_dict(inherited, where)
    scale = base.lateral.S0 / unscaled.lateral.S0  # target_pga factor of the base, 1 without
    for i, table in enumerate(tables):
        here = f"{where}[{i}]"
        merged = dict(inherited)
        if any(k in table for k in _LATERAL_PARAMETER_KEYS):
            merged.pop("lateral", None)
        if "lateral" in table:
            for k in _LATERAL_PARAMETER_KEYS:
                merged.pop(k, None)
        if any(k in table for k in _VERTICAL_RATIO_KEYS):
            merged.pop("vertical", None)
        if "vertical" in table:
            for k in _VERTICAL_RATIO_KEYS:
                merged.pop(k, None)
        merged.update({k: v for k, v in table.items() if k != "foundations"})
        motion = GroundMotion.from_dict(merged, here)
        site = Site(motion.lateral.scaled(scale), motion.vertical.scaled(scale))
        indices = table["foundations"]
        for k in [indices] if isinstance(indices, (int, np.integer)) else indices:
            sites[k] = site
    return sites
