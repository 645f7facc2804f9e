"""Clough–Penzien parameters fitted to a target response spectrum or to recorded motions.

So that a user can keep the paper's model family (Eq. 43) with parameters that fit their site:
:func:`fit_clough_penzien` finds ``S0, ω_g, ζ_g, ω_f, ζ_f`` of a
:class:`~tbsym.solve.excitation.spectra.CloughPenzien` PSD whose implied spectrum
(:func:`tbsym.solve.excitation.spectrum_compatible.implied_spectrum`: expected peak responses of
oscillators at rest under the stationary PSD for the strong-motion duration) is closest to the
target in the least-squares sense on ``ln Sa`` at periods over ``period_range``;
:func:`fit_clough_penzien_to_record` does the same for the response spectrum of one record, or
the mean response spectrum of several (:func:`tbsym.solve.excitation.sdof_response.response_spectrum`),
with their strong-motion duration (5-95 % Arias, Trifunac & Brady 1975) unless one is given.

How: the implied Sa is proportional to sqrt(S0) for a fixed shape (the peak factor depends on
the shape only), so S0 is solved in closed form for each shape and the search
(``scipy.optimize.least_squares``, trust-region reflective, bounded) runs over the shape
``(ln ω_g, ζ_g, ω_f/ω_g, ζ_f)`` alone, from a few starting points (ζ_g = 0.3, 0.6, 0.9; ω_g at
the period of the target's largest ordinate; ω_f/ω_g = 0.1, ζ_f = 0.6), keeping the best.
Bounds: ω_g inside the band, ζ_g and ζ_f in [0.02, 1], 0 ≤ ω_f/ω_g ≤ 0.95 (ω_f = 0 is
Kanai–Tajimi). Parameters can be held fixed (``fixed``), e.g. ``{"zeta_f": 0.72}``.

Conventions: SI; the PSD is two-sided in ω (rad/s), S0 in m²/s³ ((m/s²)²·s/rad), as
:class:`~tbsym.solve.excitation.spectra.CloughPenzien`; periods in s, Sa in m/s².
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.excitation.design_spectra import DesignSpectrum, tabulated
from tbsym.solve.excitation.sdof_response import response_spectrum, strong_motion_duration
from tbsym.solve.excitation.spectra import CloughPenzien
from tbsym.validation import check_band, check_number
from tbsym.solve.excitation.spectrum_compatible import (
    DEFAULT_BAND,
    OscillatorBank,
    as_target_spectrum,
    check_match_inputs,
)

#: Shape parameters searched (S0 follows in closed form) and their bounds.
SHAPE_PARAMETERS = ("omega_g", "zeta_g", "omega_f", "zeta_f")
DAMPING_BOUNDS = (0.02, 1.0)
MAX_FILTER_RATIO = 0.95  # ω_f/ω_g: the filter stays below the soil frequency
DEFAULT_PERIOD_RANGE = (0.1, 4.0)
DEFAULT_FIT_PERIODS = 40
_STARTING_SOIL_DAMPING = (0.3, 0.6, 0.9)


@dataclass(frozen=True)
class CloughPenzienFit:
    """A fitted Clough–Penzien PSD and how well its implied spectrum meets the target.

    ``spectrum`` the :class:`CloughPenzien` (two-sided, S0 m²/s³, frequencies rad/s); ``periods``
    (s), ``target`` and ``implied`` Sa (m/s²) there; ``damping``, ``duration`` (s), ``band``
    (rad/s) and ``peak_factor`` of the implied spectrum; ``fixed`` the parameters held;
    ``target_label`` and ``unverified`` from the target.
    """

    spectrum: CloughPenzien
    periods: np.ndarray
    target: np.ndarray
    implied: np.ndarray
    damping: float
    duration: float
    band: tuple[float, float]
    peak_factor: str
    fixed: dict = field(default_factory=dict)
    target_label: str = ""
    unverified: tuple[str, ...] = ()

    def relative_error(self) -> float:
        """Largest ``|implied/target − 1|`` over the fitted periods."""
        return float(np.max(np.abs(self.implied / self.target - 1.0)))

    def rms_log_error(self) -> float:
        """Root mean square of ``ln(implied/target)``: the fit's objective."""
        return float(np.sqrt(np.mean(np.log(self.implied / self.target) ** 2)))

    def to_dict(self) -> dict:
        """Parameters (SI, with units) and fit quality, for printing and storing as JSON."""
        s = self.spectrum
        return {
            "model": "Clough-Penzien (Eq. 43), two-sided PSD in omega",
            "S0": {"value": s.S0, "unit": "m^2/s^3"},
            "omega_g": {"value": s.omega_g, "unit": "rad/s"},
            "zeta_g": {"value": s.zeta_g, "unit": "-"},
            "omega_f": {"value": s.omega_f, "unit": "rad/s"},
            "zeta_f": {"value": s.zeta_f, "unit": "-"},
            "fixed": sorted(self.fixed),
            "target": self.target_label,
            "damping": self.damping,
            "duration_s": self.duration,
            "band_rad_s": list(self.band),
            "peak_factor": self.peak_factor,
            "period_range_s": [float(self.periods[0]), float(self.periods[-1])],
            "max_relative_error": self.relative_error(),
            "rms_log_error": self.rms_log_error(),
            "unverified": list(self.unverified),
        }


def _shape_vector(omega_g, zeta_g, omega_f, zeta_f):
    return np.array([math.log(omega_g), zeta_g, omega_f / omega_g, zeta_f])


def _check_fixed(fixed, band) -> dict:
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in SHAPE_PARAMETERS]
    if unknown:
        raise InputError(f"fixed = {fixed!r}: expected keys among {', '.join(SHAPE_PARAMETERS)}")
    limits = {"omega_g": dict(minimum=band[0], maximum=band[1]),
              "zeta_g": dict(minimum=DAMPING_BOUNDS[0], maximum=DAMPING_BOUNDS[1]),
              "omega_f": dict(minimum=0.0), "zeta_f": dict(minimum=DAMPING_BOUNDS[0], maximum=DAMPING_BOUNDS[1])}
    return {k: check_number(f"fixed.{k}", v, **limits[k]) for k, v in fixed.items()}


def fit_clough_penzien(target, duration: float, damping: float | None = None, *, periods=None,
                       period_range=DEFAULT_PERIOD_RANGE, band=DEFAULT_BAND, peak_factor: str = "vanmarcke",
                       fixed=None) -> CloughPenzienFit:
    """Least-squares Clough–Penzien fit to ``target`` (module notes).

    ``target``: a :class:`~tbsym.solve.excitation.design_spectra.DesignSpectrum` or a (periods s,
    Sa m/s²) table; ``duration`` (s) the strong-motion duration of the implied spectrum;
    ``damping`` default the target's; ``periods`` (s, increasing) default 40 geometric over
    ``period_range``; ``band`` (rad/s) of the PSD; ``fixed``: shape parameters held at values.
    """
    from scipy.optimize import least_squares

    target = as_target_spectrum(target)
    damping = target.damping if damping is None else damping
    damping, duration, band = check_match_inputs(damping, duration, band)
    if periods is None:
        low, high = check_band(period_range, "period_range")
        if low <= 0.0:
            raise InputError(f"period_range = {list(period_range)!r}: expected 0 < low < high (s)")
        periods = np.geomspace(low, high, DEFAULT_FIT_PERIODS)
    periods = np.asarray(periods, dtype=float)
    goal = target.pseudo_acceleration(periods)
    if np.any(goal <= 0.0):
        i = int(np.flatnonzero(goal <= 0.0)[0])
        raise InputError(f"target at T = {periods[i]:.4g} s = {float(goal[i])!r} m/s²: expected > 0 to fit ln Sa")
    fixed = _check_fixed(fixed, band)
    bank = OscillatorBank(periods, damping, duration, band, peak_factor)
    log_goal = np.log(goal)

    lower = np.array([math.log(band[0]), DAMPING_BOUNDS[0], 0.0, DAMPING_BOUNDS[0]])
    upper = np.array([math.log(band[1]), DAMPING_BOUNDS[1], MAX_FILTER_RATIO, DAMPING_BOUNDS[1]])

    def complete(free_values, free_names):
        values = dict(zip(free_names, free_values))
        omega_g = fixed.get("omega_g", math.exp(values.get("omega_g", 0.0)))
        ratio = fixed["omega_f"] / omega_g if "omega_f" in fixed else values.get("omega_f", 0.0)
        return (omega_g, fixed.get("zeta_g", values.get("zeta_g")), min(ratio, MAX_FILTER_RATIO) * omega_g,
                fixed.get("zeta_f", values.get("zeta_f")))

    def residual_and_scale(shape):
        unit = CloughPenzien(1.0, *shape)
        log_implied = np.log(bank.pseudo_acceleration(unit.psd(bank.omega)))
        log_sqrt_s0 = np.mean(log_goal - log_implied)  # Sa ∝ sqrt(S0): the best S0 in closed form
        return log_implied + log_sqrt_s0 - log_goal, 2.0 * log_sqrt_s0

    if "omega_f" in fixed:  # the filter stays below the soil frequency: bound ω_g from below
        if "omega_g" in fixed and not fixed["omega_f"] <= MAX_FILTER_RATIO * fixed["omega_g"]:
            raise InputError(f"fixed.omega_f = {fixed['omega_f']!r}: expected at most {MAX_FILTER_RATIO:g}·omega_g "
                             f"= {MAX_FILTER_RATIO * fixed['omega_g']:g} rad/s")
        lower[0] = max(lower[0], math.log(max(fixed["omega_f"], 1e-12) / MAX_FILTER_RATIO))
        if lower[0] >= upper[0]:
            raise InputError(f"fixed.omega_f = {fixed['omega_f']!r}: expected below {MAX_FILTER_RATIO:g}·{band[1]:g} "
                             "rad/s, the top of the band")
    free_names = [k for k in SHAPE_PARAMETERS if k not in fixed]
    index = [SHAPE_PARAMETERS.index(k) for k in free_names]
    peak_period = periods[int(np.argmax(goal))]
    omega_start = min(max(2.0 * math.pi / peak_period, band[0] * 1.01), band[1] * 0.99)
    best = None
    for zeta_start in _STARTING_SOIL_DAMPING:
        if not free_names:
            break
        start = _shape_vector(omega_start, zeta_start, 0.1 * omega_start, 0.6)[index]
        span = upper[index] - lower[index]
        start = np.clip(start, lower[index] + 1e-6 * span, upper[index] - 1e-6 * span)  # strictly inside
        result = least_squares(lambda x: residual_and_scale(complete(x, free_names))[0], start,
                               bounds=(lower[index], upper[index]), method="trf", x_scale="jac")
        if best is None or result.cost < best.cost:
            best = result
    shape = complete(best.x if best is not None else [], free_names)
    residual, log_s0 = residual_and_scale(shape)
    spectrum = CloughPenzien(math.exp(log_s0), *shape)
    implied = np.exp(residual + log_goal)
    return CloughPenzienFit(spectrum, periods, goal, implied, damping, duration, band, peak_factor,
                            fixed, target.label, target.unverified)


def fit_clough_penzien_to_record(acceleration, dt: float, *, damping: float = 0.05, duration: float | None = None,
                                 periods=None, period_range=DEFAULT_PERIOD_RANGE, band=DEFAULT_BAND,
                                 peak_factor: str = "vanmarcke", fixed=None,
                                 label: str = "recorded motion") -> CloughPenzienFit:
    """Clough–Penzien fit to the response spectrum of a record (m/s², ``(n_times,)``), or to the
    mean spectrum of several (``(n_records, n_times)``), sampled every ``dt`` s.

    ``duration`` (s): default the (mean) 5-95 % Arias duration of the record(s); ``damping`` of
    the spectrum; the rest as :func:`fit_clough_penzien`.
    """
    records = np.atleast_2d(np.asarray(acceleration, dtype=float))
    if periods is None:
        low, high = check_band(period_range, "period_range")
        if low <= 0.0:
            raise InputError(f"period_range = {list(period_range)!r}: expected 0 < low < high (s)")
        periods = np.geomspace(low, high, DEFAULT_FIT_PERIODS)
    spectra = response_spectrum(records, dt, periods, damping)
    if duration is None:
        duration = float(np.mean([strong_motion_duration(record, dt) for record in records]))
    count = records.shape[0]
    name = label if count == 1 else f"mean of {count} {label}s"
    target: DesignSpectrum = tabulated(periods, spectra.mean(axis=0), damping=damping, label=name)
    return fit_clough_penzien(target, duration, damping, periods=periods, band=band,
                              peak_factor=peak_factor, fixed=fixed)
