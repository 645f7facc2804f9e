"""A stationary ground-acceleration PSD compatible with a target response spectrum, and its samples.

Conventions: SI; the PSD G(ω) is **two-sided** in ω (rad/s), in (m/s²)²·s/rad = m²/s³, so that
the variance is ``∫_{−∞}^{∞} G dω = 2∫_0^∞ G dω`` (docs/model.md §7, as every PSD in tbsym);
spectra are pseudo-spectral accelerations Sa (m/s²) of oscillators of period T (s) and damping
ratio ζ (a fraction).

The spectrum a PSD implies
--------------------------
For an oscillator of frequency ω_n = 2π/T at rest when a stationary input of PSD G and
duration ``s`` (the strong-motion duration) starts, :func:`implied_spectrum` gives the expected
peak pseudo-acceleration ``Sa = ω_n²·p·sqrt(λ0)``, with the relative-displacement moments
``λ_k = 2∫_0^∞ ω^k·|H(ω)|²·G(ω) dω``, ``|H|² = 1/((ω_n² − ω²)² + (2ζ_s·ω_n·ω)²)``, and:

- Vanmarcke's equivalent damping ``ζ_s = ζ/(1 − exp(−2ζω_n s))`` for the response's growth from
  rest (Vanmarcke 1976; :mod:`tbsym.solve.excitation.peak_factors`): at T = 4 s, ζ = 5 % and
  s = 10 s the variance is 79 % of the stationary one;
- the expected peak factor p over s: by default Vanmarcke's (1975) first-passage distribution
  with the response starting from rest; ``peak_factor="der_kiureghian"`` Der Kiureghian's (1980)
  formula.

The moments are integrated on a geometric grid over the band (trapezoid in ln ω), fine enough
to put 20 or more points in every oscillator's half-power half-width.

The iteration (Gasparini & Vanmarcke 1976, SIMQKE)
--------------------------------------------------
:func:`spectrum_compatible_psd` starts from the resonance approximation
``G(ω_n) ≈ 2ζ_s·Sa²/(π·ω_n·p²)`` (p = 2.5; Kaul's 1978 inversion without its low-frequency
term: the oscillator's variance from the PSD at its own frequency alone) and repeats
``G ← G·(Sa_target/Sa_implied)²`` at every node until ``|Sa_implied/Sa_target − 1|`` is below
``tolerance`` at every oscillator period. The PSD is a table at nodes ``omega`` (rad/s),
log-log linear between them and zero outside [omega[0], omega[-1]]; nodes outside the matched
periods take the correction of the nearest matched one. A target no PSD on the band can meet
(a notch or spike narrower than an oscillator's bandwidth, a spectrum the band cannot reach)
leaves an error above tolerance after ``max_iterations``: an InputError names the period.

The stationary theory above is fast but knows only a duration. By default (``theory =
"modulated"``) the match is then corrected for the records the PSD will really drive: the
spectrum implied under the modulation (a window of the duration, or the case's Eq. (8) rise,
strong phase and decay) with the oscillators' free vibration to the end of the record, from the
exact evolutionary moments and a non-stationary first passage
(:mod:`tbsym.solve.excitation.modulated_oscillators`), at :data:`CORRECTION_PERIODS` periods;
its ratio to the target rescales the stationary goal until the modulated spectrum is within
``tolerance`` (accepting up to :data:`MODULATED_ACCEPTED` where a steeply falling spectrum cannot
be met closer, and raising beyond).

Measured (5 %, 0.1-4 s, the worst period; two sets of 1000 samples, seed 1 and seeds
100-103; standard error of the mean 0.4-1.3 %): for EC8 Type 1 ground C, a_g = 0.15 g, a 10 s
window, the samples' mean is within 6.1-7.8 % of the target with the modulated match (about 5 %
above it near 0.6-0.9 s, 5-8 % below at 3-4 s), 6.0-6.3 % with the stationary one; for GB 50011
8 degrees (0.20 g) fortification, group 2, site II, whose spectrum stays high to 6 s, within
4.8-5.2 % with the modulated match and 10.8-11.2 % with the stationary one (whose long-period
oscillators see too few cycles for its build-up and peak factor). Under the paper's Eq. (8)
envelope (6.2 s strong phase) the modulated match keeps EC8's samples within 7 % (400 samples),
where a PSD matched for a 10 s stationary input puts them 15 % below at long
periods. Der Kiureghian's peak factor (``peak_factor``) changes the stationary first step only.

Why not pyRVT
-------------
pyRVT 0.8.1 (the maintained random-vibration library of this field) installs on Python 3.11
with numpy 2.4, but it brings numba and llvmlite (about 210 MB) and spreadsheet readers
(pyexcel) for a few dozen lines of peak-factor formulas; it works on Fourier amplitude spectra
in Hz with its own duration conventions, one oscillator per call. The two peak factors used here
are written in :mod:`tbsym.solve.excitation.peak_factors` and agree with pyRVT's to 1e-13 (tested
against numbers computed with pyRVT 0.8.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.excitation.design_spectra import DesignSpectrum, tabulated
from tbsym.solve.excitation.modulated_oscillators import ModulatedOscillatorBank
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.excitation.peak_factors import PEAK_FACTORS, peak_factor, vanmarcke_equivalent_damping
from tbsym.solve.excitation.spectra import cell_integrals
from tbsym.solve.excitation.tabulated_psd import log_log_psd
from tbsym.validation import check_band, check_number
from tbsym.solve.excitation.spectral_sampling import (
    EARTHQUAKE_STREAM,
    HarmonicSeries,
    band_lines,
    check_integer,
    standard_normals,
)
from tbsym.solve.model.defaults import EARTHQUAKE as _EARTHQUAKE

#: Band of the PSD (rad/s): the paper's earthquake band, [1, 80] rad/s (tbsym.solve.model.defaults).
DEFAULT_BAND = tuple(_EARTHQUAKE["band"])
#: Nodes of the PSD table over the band (geometric).
DEFAULT_NODES = 300
#: Oscillators closer to a band edge than this factor in frequency are not matched: half of
#: their resonance would lie outside the band.
EDGE_MARGIN = 1.25
#: Rise and decay of :meth:`SpectrumCompatiblePSD.eq8_modulation` (Eq. 8 defaults, tbsym.solve.model.defaults).
SAMPLE_RISE = _EARTHQUAKE["modulation"]["tb"]  # s
SAMPLE_DECAY = _EARTHQUAKE["modulation"]["c"]  # 1/s
_QUADRATURE_POINTS_PER_HALFWIDTH = 20
_MIN_QUADRATURE_POINTS = 4000
_START_PEAK_FACTOR = 2.5
#: How the implied spectrum is computed (spectrum_compatible_psd's ``theory``).
THEORIES = ("modulated", "stationary")
#: Periods at which the modulated theory corrects the stationary match, and the rounds allowed.
CORRECTION_PERIODS = 16
MAX_CORRECTIONS = 8
#: The modulated match aims at ``tolerance`` but accepts up to this: a modulated record excites a
#: long-period oscillator through its rise and decay even where the PSD has little energy, so a
#: spectrum that falls steeply there (EC8's vertical one beyond 1 s) is met only to a few percent.
#: The error reached is in the result (``relative_error``) and in `tbsym ground-motion`'s output.
MODULATED_ACCEPTED = 0.05


def as_target_spectrum(target) -> DesignSpectrum:
    if isinstance(target, DesignSpectrum):
        return target
    if isinstance(target, tuple) and len(target) == 2:
        return tabulated(*target)
    raise InputError(f"target = {target!r}: expected a DesignSpectrum (design_spectra) or a "
                     "(periods s, Sa m/s²) table")


def quadrature_grid(band, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """Geometric frequencies over ``band`` (rad/s) and their trapezoid weights dω (rad/s)."""
    low, high = band
    count = max(_MIN_QUADRATURE_POINTS,
                math.ceil(math.log(high / low) * _QUADRATURE_POINTS_PER_HALFWIDTH / damping))
    omega = np.geomspace(low, high, count)
    log_step = math.log(high / low) / (count - 1)
    weights = omega * log_step  # dω = ω·d(ln ω)
    weights[[0, -1]] *= 0.5
    return omega, weights


class OscillatorBank:
    """Oscillators of periods ``periods`` (s) and damping ζ, at rest when a stationary input of
    ``duration`` s starts, on the quadrature grid of ``band``: :meth:`pseudo_acceleration` gives
    the spectrum (m/s²) a two-sided PSD implies (module notes)."""

    def __init__(self, periods, damping: float, duration: float, band=DEFAULT_BAND,
                 peak_factor_name: str = "vanmarcke"):
        self.periods = np.asarray(periods, dtype=float)
        self.damping, self.duration, self.band = damping, duration, band
        if peak_factor_name not in PEAK_FACTORS:
            raise InputError(f"peak_factor = {peak_factor_name!r}: expected one of {', '.join(PEAK_FACTORS)}")
        self.peak_factor_name = peak_factor_name
        self.omega_n = 2.0 * math.pi / self.periods
        self.equivalent_damping = vanmarcke_equivalent_damping(damping, self.omega_n, duration)
        self.omega, weights = quadrature_grid(band, damping)
        wn, w = self.omega_n[:, None], self.omega[None, :]
        h2 = 1.0 / ((wn * wn - w * w) ** 2 + (2.0 * self.equivalent_damping[:, None] * wn * w) ** 2)
        self._moment_weights = 2.0 * h2 * weights[None, :]  # λ0 = this @ G (one-sided integral × 2)

    def moments(self, psd_on_grid):
        """(λ0, λ1, λ2) of the relative displacement per oscillator: m², m²/s, m²/s²."""
        g = np.asarray(psd_on_grid, dtype=float)
        return (self._moment_weights @ g, self._moment_weights @ (g * self.omega),
                self._moment_weights @ (g * self.omega**2))

    def pseudo_acceleration(self, psd_on_grid) -> np.ndarray:
        """Expected peak ω_n²·|u| (m/s²) per oscillator for the PSD sampled on :attr:`omega`."""
        l0, l1, l2 = self.moments(psd_on_grid)
        return self.omega_n**2 * peak_factor(self.peak_factor_name, l0, l1, l2, self.duration) * np.sqrt(l0)


def implied_spectrum(psd, periods, damping: float, duration: float, *, band=DEFAULT_BAND,
                     peak_factor: str = "vanmarcke", modulation=None) -> np.ndarray:
    """The pseudo-acceleration spectrum (m/s²) a two-sided PSD implies (module notes).

    ``psd``: a function of ω (rad/s, array) giving the PSD ((m/s²)²·s/rad), e.g. the ``psd``
    method of a :class:`~tbsym.solve.excitation.spectra.CloughPenzien` or of a
    :class:`SpectrumCompatiblePSD`; it is taken as zero outside ``band`` (rad/s).
    ``periods`` (s), ``damping`` ζ, ``duration`` s (s) of the stationary input. With a
    ``modulation`` (an envelope that ends, as :func:`spectrum_compatible_psd` takes) the spectrum
    is that of the modulated record to its end (the "modulated" theory); without, of a stationary
    input of the duration with ``peak_factor``.
    """
    damping, duration, band = check_match_inputs(damping, duration, band)
    periods = _check_periods(periods)
    if modulation is not None:
        modulation = _check_envelope(modulation)
        bank = ModulatedOscillatorBank(periods, damping, modulation,
                                       default_record_length(modulation, duration, band), band)
        return bank.pseudo_acceleration(np.asarray(psd(bank.omega), dtype=float))
    bank = OscillatorBank(periods, damping, duration, band, peak_factor)
    return bank.pseudo_acceleration(np.asarray(psd(bank.omega), dtype=float))


def _check_envelope(modulation):
    if isinstance(modulation, StrongPhaseWindow) or (isinstance(modulation, Modulation) and modulation.ends):
        return modulation
    raise InputError(f"modulation = {modulation!r}: expected an Eq. (8) modulation with a finite tc and "
                     "a decay c > 0, or a StrongPhaseWindow: a record that never ends has no peak")


def check_match_inputs(damping, duration, band):
    damping = check_number("damping", damping, minimum=0.0, maximum=1.0, include_minimum=False,
                           include_maximum=False)
    duration = check_number("duration", duration, minimum=0.0, include_minimum=False)
    band = check_band(band, "band")
    if band[0] <= 0.0:
        raise InputError(f"band = {list(band)!r}: expected 0 < low < high (rad/s)")
    return damping, duration, band


def _check_periods(periods) -> np.ndarray:
    T = np.atleast_1d(np.asarray(periods, dtype=float))
    if T.ndim != 1 or T.size == 0 or not np.all(np.isfinite(T)) or np.any(T <= 0.0):
        raise InputError(f"periods = {np.asarray(periods).tolist()!r}: expected periods > 0 s (1-D)")
    if np.any(np.diff(T) <= 0.0):
        i = int(np.flatnonzero(np.diff(T) <= 0.0)[0]) + 1
        raise InputError(f"periods[{i}] = {float(T[i])!r}: expected periods strictly increasing")
    return T


@dataclass(frozen=True)
class SpectrumCompatiblePSD:
    """A two-sided ground-acceleration PSD table compatible with a target spectrum.

    ``omega`` (rad/s) nodes and ``density`` ((m/s²)²·s/rad) the PSD there, log-log linear
    between nodes and zero outside (:meth:`psd`); ``damping``, ``duration`` (s),
    ``peak_factor`` and ``band`` (rad/s) of the match; ``periods`` (s, increasing) the matched
    oscillators with the ``target`` and ``implied`` Sa (m/s²) there; ``iterations`` used;
    ``target_label`` and ``unverified`` from the target spectrum.
    """

    omega: np.ndarray
    density: np.ndarray
    damping: float
    duration: float
    peak_factor: str
    band: tuple[float, float]
    periods: np.ndarray
    target: np.ndarray
    implied: np.ndarray
    iterations: int
    target_label: str = ""
    unverified: tuple[str, ...] = field(default=())
    theory: str = "modulated"
    modulation: object = None
    record_length: float | None = None

    def psd(self, omega) -> np.ndarray:
        """Two-sided PSD ((m/s²)²·s/rad) at ``omega`` (rad/s, any shape, even in ω)."""
        return log_log_psd(self.omega, self.density, omega)

    def variance(self) -> float:
        """Variance of the stationary acceleration (m²/s⁴): ``2∫ G dω`` over the nodes' range."""
        from scipy.integrate import quad

        total = 0.0
        for low, high in zip(self.omega[:-1], self.omega[1:]):  # exact enough per log-log piece
            total += quad(lambda w: float(self.psd(w)), low, high, epsrel=1e-10)[0]
        return 2.0 * total

    def relative_error(self, period_range=(0.1, 4.0)) -> float:
        """Largest ``|implied/target − 1|`` over the matched periods inside ``period_range`` (s)."""
        inside = (self.periods >= period_range[0] - 1e-12) & (self.periods <= period_range[1] + 1e-12)
        return float(np.max(np.abs(self.implied[inside] / self.target[inside] - 1.0)))

    def implied_spectrum(self, periods) -> np.ndarray:
        """Sa (m/s²) this PSD implies at ``periods`` (s) by the theory it was matched with: under
        its modulation to the end of its record ("modulated"), or stationary over its duration."""
        return implied_spectrum(self.psd, periods, self.damping, self.duration, band=self.band,
                                peak_factor=self.peak_factor,
                                modulation=self.modulation if self.theory == "modulated" else None)

    def eq8_modulation(self) -> Modulation:
        """Eq. (8) with the paper's rise and decay and a strong phase tc − tb equal to the duration."""
        return Modulation(SAMPLE_RISE, SAMPLE_RISE + self.duration, SAMPLE_DECAY)

    def samples(self, n_samples: int, seed: int, *, dt: float = 0.005, modulation=None,
                record_length: float | None = None, first_sample: int = 0,
                n_frequencies: int = 1024) -> tuple[np.ndarray, np.ndarray]:
        """Seeded acceleration samples ``(t (nt,) s, a (n_samples, nt) m/s²)`` (module notes).

        ``modulation``: a callable ge(t), default the one the PSD was matched for (a
        :class:`StrongPhaseWindow` of the duration unless another was given); a
        :class:`~tbsym.solve.excitation.modulation.Modulation` such as :meth:`eq8_modulation` also
        fits. ``record_length`` (s): default the modulation's end (the duration, or tc + ln(100)/c
        where the Eq. (8) envelope is below 1 %) plus 2π/ω_low of free vibration. Sample i depends on (seed, i, n_frequencies) only, as the earthquake
        samples of ``GroundMotion``.
        """
        n_samples = check_integer("n_samples", n_samples, 1)
        seed = check_integer("seed", seed, 0)
        first_sample = check_integer("first_sample", first_sample, 0)
        n_frequencies = check_integer("n_frequencies", n_frequencies, 2)
        dt = check_number("dt", dt, minimum=0.0, include_minimum=False)
        if modulation is None:
            modulation = self.modulation if self.modulation is not None else StrongPhaseWindow(self.duration)
        if not callable(modulation):
            raise InputError(f"modulation = {modulation!r}: expected a function of time (a Modulation)")
        length = default_record_length(modulation, self.duration, self.band)
        if record_length is not None:
            length = check_number("record_length", record_length, minimum=0.0, include_minimum=False)
        edges, lines = band_lines(self.band, n_frequencies)
        if length > 2.0 * math.pi / (edges[1] - edges[0]):
            raise InputError(f"record_length = {length!r}: expected at most the samples' period "
                             f"{2.0 * math.pi / (edges[1] - edges[0]):.3g} s; raise n_frequencies")
        weights = cell_integrals(self.psd, edges)  # (m/s²)² per line, one side
        amplitude = np.sqrt(2.0 * weights)
        normals = standard_normals(seed, first_sample, n_samples, EARTHQUAKE_STREAM, (2, n_frequencies))
        series = HarmonicSeries(lines, normals[:, 0] * amplitude, normals[:, 1] * amplitude)
        t = np.arange(int(math.floor(length / dt + 1e-9)) + 1) * dt
        return t, series.interpolate(t)[0] * modulation(t)[None, :]


@dataclass(frozen=True)
class StrongPhaseWindow:
    """ge(t) = 1 for 0 ≤ t ≤ duration (s), else 0: a stationary record of that duration."""

    duration: float

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return ((t >= 0.0) & (t <= self.duration)).astype(float)


def default_record_length(modulation, duration: float, band) -> float:
    """The end (s) of a record under ``modulation``: where the shaking ends (``duration`` s for a
    window, tc + ln(100)/c for Eq. (8), where its envelope is below 1 %) plus 2π/ω_low (s) of free
    vibration, the longest period the band (rad/s) drives."""
    end = duration
    if isinstance(modulation, Modulation) and modulation.ends:
        end = modulation.end()
    return end + 2.0 * math.pi / band[0]


def default_nodes(band=DEFAULT_BAND, count: int = DEFAULT_NODES) -> np.ndarray:
    """Geometric PSD nodes over ``band`` (rad/s)."""
    return np.geomspace(band[0], band[1], count)


def _matched_periods(target: DesignSpectrum, nodes: np.ndarray, band) -> np.ndarray:
    """Oscillator periods (s, increasing), geometric over the target's range kept
    :data:`EDGE_MARGIN` away from the band edges (both ends included), as dense as the nodes."""
    low = max(target.period_range[0], EDGE_MARGIN * 2.0 * math.pi / band[1])
    high = min(target.period_range[1], 2.0 * math.pi / (EDGE_MARGIN * band[0]))
    if not low < high:
        raise InputError(f"target = {target.label!r}: its periods [{target.period_range[0]:g}, "
                         f"{target.period_range[1]:g}] s: expected periods the band "
                         f"[{band[0]:g}, {band[1]:g}] rad/s reaches")
    node_periods = 2.0 * math.pi / nodes
    count = max(2, int(np.count_nonzero((node_periods >= low) & (node_periods <= high))))
    return np.geomspace(low, high, count)


def spectrum_compatible_psd(target, duration: float, damping: float | None = None, *,
                            modulation=None, theory: str = "modulated", omega=None, periods=None,
                            band=DEFAULT_BAND, peak_factor: str = "vanmarcke", tolerance: float = 0.01,
                            max_iterations: int = 60) -> SpectrumCompatiblePSD:
    """The stationary two-sided PSD whose implied spectrum matches ``target`` (module notes).

    ``target``: a :class:`~tbsym.solve.excitation.design_spectra.DesignSpectrum` or a
    (periods s, Sa m/s²) table; ``duration`` s > 0 (s) the strong-motion duration;
    ``damping``: the oscillators' ζ, default (and if given, equal to) the target's;
    ``modulation``: the envelope ge(t) the PSD will be used with (a
    :class:`~tbsym.solve.excitation.modulation.Modulation` with a finite strong phase and decay,
    or default a :class:`StrongPhaseWindow` of the duration); ``theory``: "modulated" (default:
    the spectrum implied under that modulation, :mod:`~tbsym.solve.excitation.modulated_oscillators`)
    or "stationary" (a stationary input of the duration, :class:`OscillatorBank`);
    ``omega``: PSD nodes (rad/s, increasing, inside ``band``; default 300 geometric over the
    band); ``periods``: matched oscillator periods (s, increasing; default the nodes' periods
    geometric over the target's range, :data:`EDGE_MARGIN` from the band edges, as dense as the
    nodes); ``tolerance`` on ``|implied/target − 1|``; ``peak_factor`` "vanmarcke" or
    "der_kiureghian" (of the stationary theory, the modulated one's first step).
    """
    target = as_target_spectrum(target)
    if damping is None:
        damping = target.damping
    elif abs(float(check_number("damping", damping)) - target.damping) > 1e-12:
        raise InputError(f"damping = {damping!r}: expected the target spectrum's damping {target.damping:g}")
    damping, duration, band = check_match_inputs(damping, duration, band)
    if theory not in THEORIES:
        raise InputError(f"theory = {theory!r}: expected one of {', '.join(THEORIES)}")
    modulation = StrongPhaseWindow(duration) if modulation is None else _check_envelope(modulation)
    tolerance = check_number("tolerance", tolerance, minimum=1e-6, maximum=0.5)
    max_iterations = check_integer("max_iterations", max_iterations, 1)
    nodes = default_nodes(band) if omega is None else np.asarray(omega, dtype=float)
    if nodes.ndim != 1 or nodes.size < 3 or not np.all(np.isfinite(nodes)) or np.any(np.diff(nodes) <= 0) \
            or nodes[0] < band[0] or nodes[-1] > band[1]:
        raise InputError(f"omega: {nodes.size} nodes: expected at least 3 increasing frequencies (rad/s) "
                         f"inside the band [{band[0]:g}, {band[1]:g}]")
    periods = _matched_periods(target, nodes, band) if periods is None else _check_periods(periods)
    goal = target.pseudo_acceleration(periods)
    if np.any(goal <= 0.0):
        i = int(np.flatnonzero(goal <= 0.0)[0])
        raise InputError(f"target at T = {periods[i]:.4g} s = {float(goal[i])!r} m/s²: expected a spectral "
                         "acceleration > 0 at every matched period")
    node_band = (float(nodes[0]), float(nodes[-1]))
    bank = OscillatorBank(periods, damping, duration, node_band, peak_factor)
    density, implied, iterations = _stationary_match(bank, nodes, periods, goal, tolerance, max_iterations)
    record_length = default_record_length(modulation, duration, node_band)
    if theory == "modulated":
        density, periods, goal, implied, iterations = _modulated_match(
            bank, nodes, periods, goal, density, damping, modulation, record_length, tolerance, max_iterations)
    return SpectrumCompatiblePSD(nodes.copy(), density, damping, duration, peak_factor, node_band, periods, goal,
                                 implied, iterations, target.label, target.unverified, theory, modulation,
                                 record_length)


def _stationary_match(bank: OscillatorBank, nodes, periods, goal, tolerance, max_iterations, density=None,
                      strict: bool = True):
    """Gasparini & Vanmarcke's iteration on the stationary theory (module notes): the PSD at the
    nodes, the implied Sa (m/s²) at ``periods`` and the iterations used; InputError if it fails
    (``strict``) or else the last PSD that was finite."""
    # nodes and oscillators in increasing frequency, for the interpolations below
    order = np.argsort(bank.omega_n)
    log_wn, log_nodes = np.log(bank.omega_n[order]), np.log(nodes)
    if density is None:
        start = 2.0 * bank.equivalent_damping * goal**2 / (math.pi * bank.omega_n * _START_PEAK_FACTOR**2)
        density = np.exp(np.interp(log_nodes, log_wn, np.log(start[order])))
    log_grid = np.log(bank.omega)
    for iteration in range(1, max_iterations + 1):
        on_grid = np.exp(np.interp(log_grid, log_nodes, np.log(density)))
        implied = bank.pseudo_acceleration(on_grid)
        ratio = goal / implied
        error = np.abs(1.0 / ratio - 1.0)
        if not np.all(np.isfinite(error)):
            break
        if error.max() <= tolerance:
            return density, implied, iteration
        updated = density * np.interp(log_nodes, log_wn, ratio[order]) ** 2
        if not np.all(np.isfinite(updated) & (updated > 0.0)):
            break
        density = updated
    if strict:
        raise _unmet(periods, goal, implied, error, nodes, iteration, tolerance)
    return density, implied, iteration


def _modulated_match(bank, nodes, periods, goal, density, damping, modulation, record_length, tolerance,
                     max_iterations):
    """Correct the stationary match until the spectrum implied under ``modulation`` meets the goal.

    The modulated theory is checked at :data:`CORRECTION_PERIODS` periods over the matched range;
    its ratio to the goal, interpolated in ln T, rescales the stationary theory's goal, which the
    stationary iteration then meets again (the correction varies slowly with the PSD, so a few
    rounds suffice). Returns the PSD at the nodes, the check periods (s), the goal and implied Sa
    (m/s²) there and the total number of stationary iterations."""
    check = np.geomspace(periods[0], periods[-1], min(CORRECTION_PERIODS, periods.size))
    checked_goal = np.interp(np.log(check), np.log(periods), goal)
    modulated = ModulatedOscillatorBank(check, damping, modulation, record_length, (nodes[0], nodes[-1]))
    log_grid, log_nodes = np.log(modulated.omega), np.log(nodes)
    stationary_goal, total, best = goal.copy(), 0, None
    for _ in range(MAX_CORRECTIONS):
        implied = modulated.pseudo_acceleration(np.exp(np.interp(log_grid, log_nodes, np.log(density))))
        error = np.abs(implied / checked_goal - 1.0)
        if best is None or error.max() < best[0].max():
            best = (error, density, implied)
        if error.max() <= tolerance:
            break
        correction = np.interp(np.log(periods), np.log(check), checked_goal / implied)
        stationary_goal = stationary_goal * correction
        density = density * np.interp(log_nodes, np.log(bank.omega_n[::-1]), correction[::-1]) ** 2
        # the modulated check decides: the stationary goal is only a means to it
        density, _, used = _stationary_match(bank, nodes, periods, stationary_goal, tolerance, max_iterations,
                                             density, strict=False)
        total += used
    error, density, implied = best
    if error.max() > max(tolerance, MODULATED_ACCEPTED):
        raise _unmet(check, checked_goal, implied, error, nodes, MAX_CORRECTIONS, tolerance, "modulated ")
    return density, check, checked_goal, implied, total


def _unmet(periods, goal, implied, error, nodes, iterations, tolerance, which="") -> InputError:
    worst = int(np.nanargmax(np.where(np.isfinite(error), error, np.inf)))
    return InputError(
        f"target at T = {periods[worst]:.4g} s = {goal[worst]:.4g} m/s²: expected a spectrum a PSD on "
        f"[{nodes[0]:g}, {nodes[-1]:g}] rad/s can meet; after {iterations} {which}iterations the implied "
        f"spectrum is {implied[worst]:.4g} m/s² there ({100 * error[worst]:.1f} % off, tolerance "
        f"{100 * tolerance:g} %): a notch or peak narrower than an oscillator's bandwidth?")
