"""The earthquake input: Clough–Penzien ground motion with wave passage, as PSDs and seeded samples.

Earthquake (Sect. 2.3, Eqs. 7–9, 19, 43–44; docs/model.md §5): :class:`GroundMotion`, uniformly
modulated (:class:`Modulation`, Eq. 8) lateral and vertical Clough–Penzien accelerations
with the lateral–vertical cross-PSD of Eq. (9) and wave passage (foundation k lags by
``t_k = x_k / ve``; ``ve = inf`` is uniform input).

PSD convention: two-sided in ω (rad/s), see :mod:`tbsym.solve.excitation.spectra`.

Samples follow the spectral representation of :mod:`tbsym.solve.excitation.spectral_sampling` (stream 1):
lateral and vertical share each harmonic line through the eigen-factor of the cell-integrated
2×2 PSD matrix, and every foundation reads the one sampled record at its own lag.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from tbsym.solve.model.defaults import EARTHQUAKE as _EARTHQUAKE
from tbsym.solve.model.defaults import EQ9_COHERENCE
from tbsym.solve.excitation.modulation import Modulation, Unmodulated
from tbsym.solve.excitation.spectra import CloughPenzien, cell_integrals, two_sided_band_integral
from tbsym.solve.excitation.tabulated_psd import TabulatedPSD
from tbsym.solve.excitation.spectral_sampling import (
    BYTES_PER_BLOCK,
    EARTHQUAKE_STREAM,
    HarmonicSeries,
    band_lines,
    check_sampling,
    standard_normals,
)
from tbsym.validation import Errors, InputError, check_band, check_integer, check_number, check_table, key_path

#: Harmonic lines of earthquake samples: Δω = 79/1024 ≈ 0.077 rad/s over [1, 80] rad/s,
#: period 2π/Δω ≈ 81 s.
DEFAULT_EARTHQUAKE_LINES = 1024

QUANTITIES = ("acceleration", "velocity", "displacement")
GROUND_COMPONENTS = ("lateral", "vertical")


@dataclass
class GroundMotionSamples:
    """Seeded ground-motion samples at the foundations, SI units.

    ``acceleration`` (m/s²), ``velocity`` (m/s), ``displacement`` (m): each
    ``(n_samples, N_foundations, 2, nt)`` with component 0 lateral (+y) and 1 vertical
    (+z, down), or None when not requested. Sample s is global sample ``first_sample + s``.
    ``lags`` (s): ``(N,)``, or ``(N, nt)`` for moving positions.
    """

    t: np.ndarray
    x_foundations: np.ndarray
    lags: np.ndarray
    seed: int
    first_sample: int
    n_frequencies: int
    acceleration: np.ndarray | None = None
    velocity: np.ndarray | None = None
    displacement: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray | None:
        if name not in QUANTITIES:
            raise KeyError(name)
        return getattr(self, name)

    @property
    def n_samples(self) -> int:
        for q in QUANTITIES:
            if getattr(self, q) is not None:
                return getattr(self, q).shape[0]
        return 0


_PAPER_KEYS = ("S0h", "omega_gh", "zeta_gh", "filter_ratio")
_VERTICAL_RATIO_KEYS = ("vertical_intensity_ratio", "vertical_frequency_ratio")
#: Ranges of the numeric keys of an earthquake table (GroundMotion.from_dict).
EARTHQUAKE_LIMITS = {
    "coherence": dict(minimum=-1.0, maximum=1.0),
    "apparent_velocity": dict(minimum=0.0, include_minimum=False, allow_infinite=True),
    "S0h": dict(minimum=0.0, include_minimum=False),
    "omega_gh": dict(minimum=0.0, include_minimum=False),
    "zeta_gh": dict(minimum=0.0, maximum=1.0, include_minimum=False),
    "filter_ratio": dict(minimum=0.0, maximum=1.0, include_maximum=False),
    "vertical_intensity_ratio": dict(minimum=0.0, include_minimum=False),
    "vertical_frequency_ratio": dict(minimum=0.0, include_minimum=False),
    "target_pga": dict(minimum=0.0, include_minimum=False),
    "peak_factor": dict(minimum=0.0, include_minimum=False),
}
#: Every key of an earthquake table read by GroundMotion.from_dict.
EARTHQUAKE_KEYS = ("coherence", "apparent_velocity", "band", "modulation", "lateral", "vertical") \
    + _PAPER_KEYS + _VERTICAL_RATIO_KEYS + ("target_pga", "peak_factor", "spectrum")
#: Keys that set the spectra the Clough–Penzien way: none of them goes with ``spectrum``.
_CLOUGH_PENZIEN_KEYS = _PAPER_KEYS + _VERTICAL_RATIO_KEYS + ("lateral", "vertical", "target_pga", "peak_factor")
#: What a component's spectrum may be: both offer psd(ω), variance(band) and scaled(factor),
#: all that GroundMotion, the spatial earthquake and their samplers use of it.
SPECTRUM_TYPES = (CloughPenzien, TabulatedPSD)


def _spectrum_modulation(spectrum) -> Modulation:
    """The modulation of a case that gives none: Eq. (8) with the paper's rise and decay, and a
    strong phase tc − tb equal to a design spectrum's ``duration`` (s) when it gives a valid one."""
    duration = spectrum.get("duration") if isinstance(spectrum, dict) else None
    if isinstance(duration, (int, float)) and not isinstance(duration, bool) and 0.0 < duration < math.inf:
        rise = _EARTHQUAKE["modulation"]["tb"]
        return Modulation(rise, rise + float(duration), _EARTHQUAKE["modulation"]["c"])
    return Modulation()


def _eq44_vertical(lateral: CloughPenzien, intensity_ratio: float, frequency_ratio: float) -> CloughPenzien:
    """Vertical spectrum by Eq. (44): S0v = r_S·S0h, ωgv = r_ω·ωgh, ζgv = ζgh, ζfv = ζgv, ωfv/ωgv = ωfh/ωgh."""
    omega_gv = frequency_ratio * lateral.omega_g
    return CloughPenzien(
        intensity_ratio * lateral.S0,
        omega_gv,
        lateral.zeta_g,
        lateral.omega_f / lateral.omega_g * omega_gv,
        lateral.zeta_g,
    )


@dataclass(frozen=True)
class GroundMotion:
    """Multi-support earthquake: lateral and vertical Clough–Penzien, Eq. (9) coupling, wave passage.

    ``lateral``, ``vertical``: :class:`CloughPenzien` spectra (two-sided, m²/s³), or any
    :data:`SPECTRUM_TYPES` object (a :class:`TabulatedPSD`, e.g. spectrum-compatible);
    ``coherence``: the factor ρ of Eq. (9), ``S_hv = S_vh = ρ·sqrt(S_hh·S_vv)``, in [−1, 1]
    (default 0.6, Sects. 6.2–6.3; 0 in Sect. 6.1, which is a case file's default: the case reader
    sets it; positive ρ couples +y with +z down);
    ``modulation``: ge(t) of Eq. (8); ``apparent_velocity``: ve (m/s, > 0, inf = uniform);
    ``band``: (low, high) in rad/s, outside which the process has no power;
    ``design``: the design spectrum the PSDs were matched to
    (:class:`~tbsym.solve.excitation.spectrum_input.SpectrumEarthquake`), None for the paper's
    parameters; it does not enter the comparison of two motions.
    """

    lateral: CloughPenzien
    vertical: CloughPenzien
    coherence: float = EQ9_COHERENCE  # defaults: tbsym.solve.model.defaults (a case file's is 0)
    modulation: Modulation | Unmodulated = Modulation()
    apparent_velocity: float = _EARTHQUAKE["apparent_velocity"]
    band: tuple[float, float] = _EARTHQUAKE["band"]
    design: object = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        for name in ("lateral", "vertical"):
            if not isinstance(getattr(self, name), SPECTRUM_TYPES):
                raise InputError(f"{name} = {getattr(self, name)!r}: expected a CloughPenzien spectrum "
                                 "or a TabulatedPSD")
        if not callable(self.modulation):
            raise InputError(f"modulation = {self.modulation!r}: expected a Modulation")
        object.__setattr__(self, "coherence", check_number("coherence", self.coherence, minimum=-1.0, maximum=1.0))
        object.__setattr__(
            self,
            "apparent_velocity",
            check_number(
                "apparent_velocity", self.apparent_velocity, minimum=0.0, include_minimum=False, allow_infinite=True
            ),
        )
        object.__setattr__(self, "band", check_band(self.band, "band"))

    # -- construction ---------------------------------------------------------------

    @classmethod
    def paper(
        cls,
        coherence: float = EQ9_COHERENCE,
        apparent_velocity: float = _EARTHQUAKE["apparent_velocity"],
        *,
        S0h: float = _EARTHQUAKE["S0h"],
        omega_gh: float = _EARTHQUAKE["omega_gh"],
        zeta_gh: float = _EARTHQUAKE["zeta_gh"],
        filter_ratio: float = _EARTHQUAKE["filter_ratio"],
        vertical_intensity_ratio: float = _EARTHQUAKE["vertical_intensity_ratio"],
        vertical_frequency_ratio: float = _EARTHQUAKE["vertical_frequency_ratio"],
        modulation: Modulation | Unmodulated | None = None,
        band: tuple[float, float] = _EARTHQUAKE["band"],
    ) -> "GroundMotion":
        """The paper's earthquake (Eqs. 8, 43, 44; Sect. 6); the values are those of
        :data:`tbsym.solve.model.defaults.EARTHQUAKE`, the coherence :data:`~tbsym.solve.model.defaults.EQ9_COHERENCE`.

        S0h = 3.64e-4 m²/s³ taken as two-sided (**reading**), ωgh = 17.95 rad/s,
        ζgh = 0.72; filter ωfh = filter_ratio·ωgh with filter_ratio = 0.1 (**reading**; the
        paper allows 0.1…0.2; 0 gives Kanai–Tajimi), ζfh = ζgh; vertical by Eq. (44):
        S0v = 0.218·S0h, ωgv = 1.58·ωgh, ζgv = ζgh, ωfv = filter_ratio·ωgv, ζfv = ζgv.
        Modulation tb = 0.8 s, tc = 7 s, c = 0.35 1/s; band [1, 80] rad/s.
        """
        check_number("filter_ratio", filter_ratio, minimum=0.0, maximum=1.0, include_maximum=False)
        check_number("vertical_intensity_ratio", vertical_intensity_ratio, minimum=0.0, include_minimum=False)
        check_number("vertical_frequency_ratio", vertical_frequency_ratio, minimum=0.0, include_minimum=False)
        lateral = CloughPenzien(S0h, omega_gh, zeta_gh, filter_ratio * omega_gh, zeta_gh)
        vertical = _eq44_vertical(lateral, vertical_intensity_ratio, vertical_frequency_ratio)
        return cls(
            lateral,
            vertical,
            coherence,
            Modulation() if modulation is None else modulation,
            apparent_velocity,
            band,
        )

    @classmethod
    def from_dict(cls, d, where: str = "earthquake") -> "GroundMotion":
        """From a case-file table; every key optional, defaults are those of :meth:`paper`
        (a case file's coherence default, 0, is filled in by the case reader).

        Keys: ``coherence``; ``apparent_velocity`` (m/s, a number, inf or "inf");
        ``band`` ([low, high] rad/s); ``modulation`` (table tb, tc, c, or "none" for ge ≡ 1);
        the lateral spectrum either by the paper's parameters ``S0h`` (m²/s³), ``omega_gh``
        (rad/s), ``zeta_gh``, ``filter_ratio``, or as an explicit table ``lateral`` = {S0,
        omega_g, zeta_g, omega_f, zeta_f}; the vertical one by Eq. (44) with
        ``vertical_intensity_ratio`` and ``vertical_frequency_ratio``, or as an explicit
        table ``vertical``; ``target_pga`` (m/s²) and ``peak_factor`` to rescale both
        intensities (see :meth:`with_target_pga`). Or, instead of all of these, ``spectrum``: a
        design spectrum whose compatible PSDs are the lateral and vertical spectra
        (:mod:`tbsym.solve.excitation.spectrum_input`).

        Every bad key is named by its path, ``where.key`` (``where.modulation.tb``,
        ``where.lateral.omega_g``), as written in the table; the InputError lists them all.
        """
        check_table(d, where)
        problems = Errors()
        problems.keys(d, EARTHQUAKE_KEYS, where)
        for table, keys in (("lateral", _PAPER_KEYS), ("vertical", _VERTICAL_RATIO_KEYS)):
            clash = [k for k in keys if k in d]
            if table in d and clash:
                problems.add(f"{key_path(where, table)} and {', '.join(key_path(where, k) for k in clash)}: "
                             f"give either {table!r} or {', '.join(clash)}, not both")
        values = {key: problems.check(check_number, key_path(where, key), d[key], **limits)
                  for key, limits in EARTHQUAKE_LIMITS.items() if key in d}
        if "band" in d:
            problems.check(check_band, d["band"], key_path(where, "band"))
        spectra = {table: problems.check(CloughPenzien.from_dict, d[table], key_path(where, table))
                   for table in ("lateral", "vertical") if table in d}
        modulation = d.get("modulation")
        if modulation is None:
            modulation = _spectrum_modulation(d.get("spectrum"))
        elif isinstance(modulation, str) and modulation.lower() == "none":
            modulation = Unmodulated()
        elif isinstance(modulation, dict):
            modulation = problems.check(Modulation.from_dict, modulation, key_path(where, "modulation"))
        else:
            problems.add(f"{key_path(where, 'modulation')} = {modulation!r}: expected a table {{tb, tc, c}} "
                         'or "none"')
            modulation = None
        if "peak_factor" in d and "target_pga" not in d:
            problems.add(f"{key_path(where, 'peak_factor')} = {d['peak_factor']!r}: needs target_pga "
                         f"({key_path(where, 'target_pga')}, m/s²)")
        strong_phase = isinstance(modulation, Modulation) and math.isfinite(modulation.tc)
        if "target_pga" in d and "peak_factor" not in d and modulation is not None and not strong_phase:
            problems.add(f"{key_path(where, 'target_pga')} = {d['target_pga']!r}: the modulation has no finite "
                         f"strong phase to take the peak factor from; give {key_path(where, 'peak_factor')}")
        design = None
        if "spectrum" in d:
            clash = [k for k in _CLOUGH_PENZIEN_KEYS if k in d]
            if clash:
                problems.add(f"{key_path(where, 'spectrum')} and {', '.join(key_path(where, k) for k in clash)}: "
                             "give either a design spectrum or the Clough–Penzien parameters, not both")
            elif modulation is not None:
                from tbsym.solve.excitation.spectrum_input import read_spectrum

                try:
                    band = check_band(d.get("band", _EARTHQUAKE["band"]), "band")
                except InputError:  # recorded above
                    band = None
                if band is not None:
                    design = problems.check(read_spectrum, d["spectrum"], band, modulation,
                                            key_path(where, "spectrum"), "modulation" in d)
        problems.raise_if_any()
        if design is not None:
            return cls(design.lateral_psd, design.vertical_psd, values.get("coherence", EQ9_COHERENCE),
                       modulation, values.get("apparent_velocity", _EARTHQUAKE["apparent_velocity"]),
                       d.get("band", _EARTHQUAKE["band"]), design)
        try:
            paper_args = {k: values[k] for k in _PAPER_KEYS + _VERTICAL_RATIO_KEYS if k in values}
            motion = cls.paper(
                values.get("coherence", EQ9_COHERENCE),
                values.get("apparent_velocity", _EARTHQUAKE["apparent_velocity"]),
                modulation=modulation,
                band=d.get("band", _EARTHQUAKE["band"]),
                **paper_args,
            )
            lateral = spectra.get("lateral", motion.lateral)
            if "vertical" in spectra:
                vertical = spectra["vertical"]
            else:
                vertical = _eq44_vertical(
                    lateral,
                    values.get("vertical_intensity_ratio", _EARTHQUAKE["vertical_intensity_ratio"]),
                    values.get("vertical_frequency_ratio", _EARTHQUAKE["vertical_frequency_ratio"]),
                )
            motion = replace(motion, lateral=lateral, vertical=vertical)
            if "target_pga" in values:
                motion = motion.with_target_pga(values["target_pga"], values.get("peak_factor"))
        except InputError as error:  # a combination the key checks above do not foresee
            raise InputError(f"{where}: {error}") from None
        return motion

    def peak_factor(self) -> float:
        """Expected peak of |a_lateral| over its standard deviation during the strong phase (reading).

        Davenport's ``L + 0.5772/L`` with ``L = sqrt(2 ln(2 ν0 T))``, ν0 = sqrt(λ2/λ0)/(2π)
        the mean zero up-crossing rate (Hz) of the band-limited lateral process and
        T = tc − tb (s) the stationary phase of the modulation; dimensionless.
        """
        if not isinstance(self.modulation, Modulation) or not math.isfinite(self.modulation.tc):
            raise InputError("peak_factor: the modulation has no finite strong phase; give peak_factor")
        l0 = self.lateral.variance(self.band)
        l2 = two_sided_band_integral(self.lateral.psd, self.band, power=2)
        nu0 = math.sqrt(l2 / l0) / (2.0 * math.pi)
        duration = self.modulation.tc - self.modulation.tb
        big_l = math.sqrt(2.0 * math.log(max(2.0 * nu0 * duration, math.e)))
        return big_l + 0.5772 / big_l

    def with_target_pga(self, pga: float, peak_factor: float | None = None) -> "GroundMotion":
        """Both intensities scaled by one factor so that peak_factor·σ_lateral = pga (m/s²).

        σ_lateral is the standard deviation of the band-limited stationary lateral
        acceleration (ge = 1); ``peak_factor`` defaults to :meth:`peak_factor`. This is
        a **reading** of the paper's "basic design acceleration 0.15 g", which the paper
        does not link to S0h; the default model uses S0h as printed.
        """
        pga = check_number("target_pga", pga, minimum=0.0, include_minimum=False)
        factor = self.peak_factor() if peak_factor is None else check_number(
            "peak_factor", peak_factor, minimum=0.0, include_minimum=False
        )
        sigma = math.sqrt(self.lateral.variance(self.band))
        scale = (pga / (factor * sigma)) ** 2
        return replace(self, lateral=self.lateral.scaled(scale), vertical=self.vertical.scaled(scale))

    # -- PSD form (PEM) -----------------------------------------------------------------

    def psd_matrix(self, omega) -> np.ndarray:
        """``(nω, 2, 2)`` real symmetric two-sided PSD matrix [[Shh, Shv], [Svh, Svv]] (m²/s³).

        ``omega`` (rad/s) is flattened; the matrix is zero where |ω| is outside ``band``.
        """
        w = np.asarray(omega, dtype=float).ravel()
        inside = (np.abs(w) >= self.band[0]) & (np.abs(w) <= self.band[1])
        shh = np.where(inside, self.lateral.psd(w), 0.0)
        svv = np.where(inside, self.vertical.psd(w), 0.0)
        shv = self.coherence * np.sqrt(shh * svv)
        out = np.empty((w.size, 2, 2))
        out[:, 0, 0] = shh
        out[:, 1, 1] = svv
        out[:, 0, 1] = out[:, 1, 0] = shv
        return out

    def pseudo_factors(self, omega):
        """Eigen-decomposition of :meth:`psd_matrix` (Eq. 20): ``lam (nω, 2)``, ``vec (nω, 2, 2)``.

        ``vec[n, :, m]`` is the unit eigenvector m (components lateral, vertical) and
        ``lam[n, m] ≥ 0`` its eigenvalue (m²/s³; round-off negatives set to 0), so that
        ``Σ_m lam[n, m] vec[n, :, m] vec[n, :, m]ᵀ = psd_matrix(omega)[n]``.
        """
        lam, vec = np.linalg.eigh(self.psd_matrix(omega))
        return np.maximum(lam, 0.0), vec

    def lags(self, x_foundations) -> np.ndarray:
        """Wave-passage lags ``t_k = x_k / ve`` (s) of foundations at ``x_k`` (m); zeros if ve = inf."""
        x = np.asarray(x_foundations, dtype=float)
        if math.isinf(self.apparent_velocity):
            return np.zeros_like(x)
        return x / self.apparent_velocity

    # -- samples (Monte Carlo) ------------------------------------------------------

    def spectral_lines(self, n_frequencies: int = DEFAULT_EARTHQUAKE_LINES):
        """Lines of the sampled process: midpoints ``omega (n,)`` (rad/s) and the PSD matrix
        integrated over each cell ``(n, 2, 2)`` ((m/s²)², one side of the line): the samples'
        covariance is ``Σ_n 2·W_n cos(ω_n τ)``."""
        n = check_integer("n_frequencies", n_frequencies, 1)
        edges, omega = band_lines(self.band, n)
        cells = cell_integrals(lambda w: self.psd_matrix(w), edges)
        return omega, cells

    def stationary_series(
        self,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_EARTHQUAKE_LINES,
        tolerance: float = 1e-6,
        dtype=np.float64,
    ) -> HarmonicSeries:
        """The unmodulated accelerations x(τ) (m/s², τ in s) of the samples, before lags and ge.

        Rows ``2·s + c`` = sample ``first_sample + s``, component c (0 lateral, 1 vertical);
        orders −1 and −2 are the harmonic-wise velocity (m/s) and displacement (m); ``dtype``
        (float64 or float32) that of the tables and values.
        """
        n_samples, seed, first_sample, n_frequencies = check_sampling(n_samples, seed, first_sample, n_frequencies)
        tolerance = check_number("tolerance", tolerance, minimum=1e-14, maximum=1e-1)
        omega, cells = self.spectral_lines(n_frequencies)
        mu, u = np.linalg.eigh(cells)
        factor = u * np.sqrt(2.0 * np.maximum(mu, 0.0))[:, None, :]  # (nf, component, mode)
        normals = standard_normals(seed, first_sample, n_samples, EARTHQUAKE_STREAM, (2, 2, n_frequencies))
        cos_amplitude = np.einsum("ncm,smn->scn", factor, normals[:, 0]).reshape(2 * n_samples, n_frequencies)
        sin_amplitude = np.einsum("ncm,smn->scn", factor, normals[:, 1]).reshape(2 * n_samples, n_frequencies)
        return HarmonicSeries(omega, cos_amplitude, sin_amplitude, tolerance, dtype)

    def sample(
        self,
        t,
        x_foundations,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_EARTHQUAKE_LINES,
        quantities=QUANTITIES,
        tolerance: float = 1e-6,
        out: dict | None = None,
        dtype=np.float64,
    ) -> GroundMotionSamples:
        """Ground acceleration, velocity and displacement samples at every foundation.

        ``t`` (s, 1-D), ``x_foundations`` (m, 1-D). Foundation k receives exactly foundation 1's
        record delayed by t_k, modulation included (Eq. 19): ``a_k(t) = ge(t − t_k)·x(t − t_k)``,
        every foundation reading the same function x. ``x_foundations`` may also be
        ``(N, len(t))`` positions that move in time (ground under a moving wheelset, docs/model.md §3):
        then ``t_k = x_k(t)/ve`` per instant, and the quantities are the same functions read at
        the moving lag (the ẋ/ve terms of their time derivatives are not included).

        Velocity and displacement come from the same harmonic lines divided by iω and −ω²,
        with the same lagged modulation:
        ``v_k(t) = ge(t − t_k)·Σ x_n/(iω_n)``, ``d_k(t) = ge(t − t_k)·Σ x_n/(−ω_n²)`` — the
        PEM convention of Eq. (29), which neglects the derivatives of ge, so that Monte Carlo
        and PEM describe the same process (v is not exactly ∫a dt while ge varies).

        x is interpolated from an FFT table (:class:`HarmonicSeries`); relative to the sup of
        each stationary quantity the error is at most ``tolerance`` (default 1e-6).
        ``quantities`` selects the arrays computed (the others are None); ``out`` optionally
        maps them to preallocated C-contiguous ``(n_samples, N, 2, nt)`` arrays of ``dtype``
        (float64 or float32, the precision of the tables and values; for repeated calls). Sample s of the result is global sample ``first_sample + s`` (see
        :mod:`tbsym.solve.excitation.spectral_sampling` on seeds).
        """
        n_samples, seed, first_sample, n_frequencies = check_sampling(n_samples, seed, first_sample, n_frequencies)
        t = np.asarray(t, dtype=float)
        x = np.asarray(x_foundations, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InputError("t: expected a 1-D array of finite times (s)")
        if x.ndim not in (1, 2) or (x.ndim == 2 and x.shape[1] != t.size) or not np.all(np.isfinite(x)):
            raise InputError("x_foundations: expected finite positions (m), shape (N,) or (N, len(t))")
        quantities = tuple(quantities)
        unknown = [q for q in quantities if q not in QUANTITIES]
        if unknown or not quantities:
            raise InputError(f"quantities = {quantities!r}: expected a non-empty subset of {', '.join(QUANTITIES)}")
        quantities = tuple(q for q in QUANTITIES if q in quantities)
        orders = [{"acceleration": 0, "velocity": -1, "displacement": -2}[q] for q in quantities]

        lags = self.lags(x)
        tau = t[None, :] - (lags[:, None] if lags.ndim == 1 else lags)  # (N, nt) s
        envelope = self.modulation(tau)
        period = 2.0 * math.pi * n_frequencies / (self.band[1] - self.band[0])
        if tau.size and np.ptp(tau) > period:
            warnings.warn(
                f"earthquake samples repeat every {period:.3g} s but the lagged record spans "
                f"{np.ptp(tau):.3g} s: raise n_frequencies",
                RuntimeWarning,
                stacklevel=2,
            )
        n_found, nt = tau.shape
        shape = (n_samples, n_found, 2, nt)
        dtype = np.dtype(dtype)
        outputs = {}
        for q in quantities:
            given = None if out is None else out.get(q)
            bad = given is not None and (
                given.shape != shape or not given.flags.c_contiguous or given.dtype != dtype
            )
            if bad:
                raise InputError(f"out[{q!r}]: expected a C-contiguous {dtype} array of shape {shape}")
            outputs[q] = np.empty(shape, dtype) if given is None else given
        chunk = int(max(1, BYTES_PER_BLOCK // (8 * 2 * max(tau.size, 1))))
        buffers = [np.empty((2 * min(chunk, n_samples), tau.size), dtype) for _ in quantities]
        for s0 in range(0, n_samples, chunk):
            count = min(chunk, n_samples - s0)
            series = self.stationary_series(count, seed, first_sample + s0, n_frequencies, tolerance, dtype)
            if buffers[0].shape[0] != 2 * count:
                buffers = [np.empty((2 * count, tau.size), dtype) for _ in quantities]
            for q, values in zip(quantities, series.interpolate(tau, orders, out=buffers)):
                # values: (2·count, N·nt) -> (count, N, 2, nt), modulated with the lag
                lagged = values.reshape(count, 2, n_found, nt).transpose(0, 2, 1, 3)
                np.multiply(lagged, envelope[None, :, None, :], out=outputs[q][s0 : s0 + count])

        return GroundMotionSamples(
            t=t,
            x_foundations=x,
            lags=lags,
            seed=seed,
            first_sample=first_sample,
            n_frequencies=n_frequencies,
            **outputs,
        )
