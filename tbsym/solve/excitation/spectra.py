"""Power spectral densities of the random inputs, in the project's single convention.

Convention (docs/model.md §7): every PSD in tbsym is **two-sided** in angular frequency,
even in its argument, so that a process with PSD ``S`` has

    σ² = ∫_{−∞}^{∞} S(ω) dω = 2 ∫_0^∞ S(ω) dω.

Spectra published one-sided (the German track spectra) are converted on entry with
:func:`one_sided_to_two_sided`. The Clough–Penzien intensity ``S0`` is taken as
two-sided (a **reading** of the paper, docs/model.md §7). Estimates per hertz (for example
``scipy.signal.welch``) are turned into densities per rad/s with
:func:`per_hertz_to_per_radian`.

Contents:

- conversions between conventions (the parameter checks the excitation models share are
  :mod:`tbsym.validation`'s, imported from here by some of them);
- :class:`CloughPenzien` (Eq. 43; Kanai–Tajimi is its special case without the filter);
- track-irregularity spectra behind one interface (``one_sided(Ω)`` and ``psd(Ω)``, both
  ``(nΩ, 3)`` in the component order of :data:`TRACK_COMPONENTS`): the German high-speed
  spectra of low and high irregularity (docs/model.md §6). Other spectra (FRA classes, the
  Chinese high-speed spectrum) plug in by adding an object with the same two methods to
  :data:`TRACK_SPECTRA`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tbsym.validation import Errors, InputError, check_choice, check_number, check_table, key_path

# ---------------------------------------------------------------------------------------
# Conventions
# ---------------------------------------------------------------------------------------


def one_sided_to_two_sided(psd):
    """Two-sided PSD from a one-sided one (same units, same frequency variable): halve it.

    Works for complex cross-PSDs too (as do the other conversions).
    """
    return 0.5 * np.asarray(psd)


def two_sided_to_one_sided(psd):
    """One-sided PSD (defined for frequency ≥ 0) from a two-sided one: double it."""
    return 2.0 * np.asarray(psd)


def per_hertz_to_per_radian(psd):
    """Density per Hz (or per cycle/m) → density per rad/s (or per rad/m): divide by 2π."""
    return np.asarray(psd) / (2.0 * math.pi)


def per_radian_to_per_hertz(psd):
    """Density per rad/s (or per rad/m) → density per Hz (or per cycle/m): multiply by 2π."""
    return np.asarray(psd) * (2.0 * math.pi)


# ---------------------------------------------------------------------------------------
# Quadrature helpers
# ---------------------------------------------------------------------------------------


def cell_integrals(density: Callable[[np.ndarray], np.ndarray], edges, nodes: int = 8) -> np.ndarray:
    """∫ density over each cell [edges[i], edges[i+1]] by Gauss–Legendre with ``nodes`` points.

    ``density`` maps a 1-D array of frequencies to an array whose first axis runs over them;
    the result has shape ``(len(edges) − 1, *trailing)``. Units: density × frequency.
    """
    edges = np.asarray(edges, dtype=float)
    x, w = np.polynomial.legendre.leggauss(nodes)
    half = 0.5 * np.diff(edges)
    centre = 0.5 * (edges[1:] + edges[:-1])
    points = centre[:, None] + half[:, None] * x[None, :]  # (ncell, nodes)
    values = np.asarray(density(points.ravel()), dtype=float)
    values = values.reshape(points.shape + values.shape[1:])
    weights = (half[:, None] * w[None, :]).reshape(points.shape + (1,) * (values.ndim - 2))
    return np.sum(values * weights, axis=1)


def two_sided_band_integral(density: Callable[[float], float], band, power: int = 0) -> float:
    """``2 ∫_band density(ω)·ω^power dω`` by adaptive quadrature (band may extend to inf)."""
    from scipy.integrate import quad

    low, high = band
    value, _ = quad(lambda w: float(density(w)) * w**power, low, high, limit=400, epsabs=0.0, epsrel=1e-11)
    return 2.0 * value


# ---------------------------------------------------------------------------------------
# Earthquake: Clough–Penzien (Eq. 43) and Kanai–Tajimi
# ---------------------------------------------------------------------------------------

_QUANTITY_POWER = {"acceleration": 0, "velocity": -2, "displacement": -4}


#: Ranges of the Clough–Penzien parameters (omega_f also stays below omega_g).
CLOUGH_PENZIEN_LIMITS = {
    "S0": dict(minimum=0.0, include_minimum=False),
    "omega_g": dict(minimum=0.0, include_minimum=False),
    "zeta_g": dict(minimum=0.0, maximum=1.0, include_minimum=False),
    "omega_f": dict(minimum=0.0),
    "zeta_f": dict(minimum=0.0, maximum=1.0, include_minimum=False),
}


@dataclass(frozen=True)
class CloughPenzien:
    """Clough–Penzien ground-acceleration PSD (Eq. 43), two-sided in ω.

    ``S(ω) = S0 · (ωg⁴ + 4ζg²ωg²ω²)/((ωg² − ω²)² + 4ζg²ωg²ω²) · ω⁴/((ωf² − ω²)² + 4ζf²ωf²ω²)``

    Parameters (SI): ``S0`` two-sided intensity of the bedrock white noise, m²/s³
    (= (m/s²)² per rad/s); ``omega_g`` soil frequency, rad/s; ``zeta_g`` soil damping
    ratio; ``omega_f`` filter frequency, rad/s (0 → no filter: Kanai–Tajimi); ``zeta_f``
    filter damping ratio. Allowed: S0 > 0, ωg > 0, 0 ≤ ωf < ωg, ζg and ζf in (0, 1].
    """

    S0: float
    omega_g: float
    zeta_g: float
    omega_f: float = 0.0
    zeta_f: float = 1.0

    def __post_init__(self):
        for field, limits in CLOUGH_PENZIEN_LIMITS.items():
            object.__setattr__(self, field, check_number(field, getattr(self, field), **limits))
        check_number("omega_f", self.omega_f, minimum=0.0, maximum=self.omega_g, include_maximum=False)

    @classmethod
    def kanai_tajimi(cls, S0: float, omega_g: float, zeta_g: float) -> "CloughPenzien":
        """Kanai–Tajimi PSD: Clough–Penzien without the high-pass filter (ωf = 0)."""
        return cls(S0, omega_g, zeta_g, 0.0, zeta_g)

    @classmethod
    def from_dict(cls, d, where: str = "") -> "CloughPenzien":
        """From a table with keys S0 (m²/s³), omega_g (rad/s), zeta_g, omega_f (rad/s, default 0),
        zeta_f (default zeta_g); every bad key is named by its path ``where.key``."""
        check_table(d, where)
        problems = Errors()
        problems.keys(d, tuple(CLOUGH_PENZIEN_LIMITS), where)
        for key in ("S0", "omega_g", "zeta_g"):
            if key not in d:
                problems.add(f"{key_path(where, key)}: missing key; expected S0 (m²/s³), omega_g (rad/s) and zeta_g")
        values = {key: problems.number(d, key, where, None, **limits) for key, limits in CLOUGH_PENZIEN_LIMITS.items()}
        omega_g, omega_f = values["omega_g"], values["omega_f"]
        if omega_g is not None and omega_f is not None and not omega_f < omega_g:
            problems.add(f"{key_path(where, 'omega_f')} = {d['omega_f']!r}: expected a number in [0, {omega_g:g}), "
                         "below omega_g")
        problems.raise_if_any()
        return cls(values["S0"], omega_g, values["zeta_g"], 0.0 if omega_f is None else omega_f,
                   values["zeta_g"] if values["zeta_f"] is None else values["zeta_f"])

    @property
    def has_filter(self) -> bool:
        return self.omega_f > 0.0

    def scaled(self, factor: float) -> "CloughPenzien":
        """Same shape, intensity ``S0·factor`` (factor > 0, dimensionless)."""
        return CloughPenzien(self.S0 * factor, self.omega_g, self.zeta_g, self.omega_f, self.zeta_f)

    def psd(self, omega) -> np.ndarray:
        """Two-sided PSD (m²/s³ = (m/s²)²/(rad/s)) at ``omega`` (rad/s, any shape, even in ω)."""
        w2 = np.square(np.asarray(omega, dtype=float))
        g2 = self.omega_g**2
        four_zg2_g2 = 4.0 * self.zeta_g**2 * g2
        soil = (g2 * g2 + four_zg2_g2 * w2) / ((g2 - w2) ** 2 + four_zg2_g2 * w2)
        if not self.has_filter:
            return self.S0 * soil
        f2 = self.omega_f**2
        high_pass = w2 * w2 / ((f2 - w2) ** 2 + 4.0 * self.zeta_f**2 * f2 * w2)
        return self.S0 * soil * high_pass

    def variance(self, band=None, quantity: str = "acceleration") -> float:
        """Variance of the band-limited process, two-sided: ``2∫_band S(ω)·ω^p dω``.

        ``quantity``: "acceleration" (p = 0, m²/s⁴), "velocity" (p = −2, m²/s²) or
        "displacement" (p = −4, m²), harmonic-wise integrals of the acceleration.
        ``band`` = (low, high) in rad/s; None → the whole line (exact, from the
        state-space form; displacement and velocity need the filter to be finite).
        """
        power = _quantity_power(quantity)
        if band is None:
            return self.stationary_variance(quantity)
        low, high = band
        return two_sided_band_integral(self.psd, (float(low), float(high)), power)

    def state_space(self):
        """Linear filter (A, B, C) driven by white noise of two-sided PSD ``S0``.

        State ``z = [xs, ẋs, xf, ẋf]``: soil oscillator ``ẍs + 2ζgωgẋs + ωg²xs = −w``,
        ground acceleration of Kanai–Tajimi ``a = −(2ζgωgẋs + ωg²xs)``, filter
        ``ẍf + 2ζfωfẋf + ωf²xf = a``. Rows of ``C`` give (acceleration ``ẍf`` in m/s²,
        velocity ``ẋf`` in m/s, displacement ``xf`` in m); without the filter the state is
        ``[xs, ẋs]`` and ``C`` has the acceleration row only. ``ż = A z + B w``, ``y = C z``.
        """
        wg, zg = self.omega_g, self.zeta_g
        soil = np.array([[0.0, 1.0], [-(wg**2), -2.0 * zg * wg]])
        soil_out = np.array([[-(wg**2), -2.0 * zg * wg]])
        if not self.has_filter:
            return soil, np.array([[0.0], [-1.0]]), soil_out
        wf, zf = self.omega_f, self.zeta_f
        a = np.zeros((4, 4))
        a[:2, :2] = soil
        a[2, 3] = 1.0
        a[3, :2] = soil_out[0]
        a[3, 2:] = [-(wf**2), -2.0 * zf * wf]
        b = np.array([[0.0], [-1.0], [0.0], [0.0]])
        c = np.array(
            [
                [-(wg**2), -2.0 * zg * wg, -(wf**2), -2.0 * zf * wf],  # acceleration = ẍf
                [0.0, 0.0, 0.0, 1.0],  # velocity = ẋf
                [0.0, 0.0, 1.0, 0.0],  # displacement = xf
            ]
        )
        return a, b, c

    def stationary_variance(self, quantity: str = "acceleration") -> float:
        """Variance over the whole frequency line from the Lyapunov equation of :meth:`state_space`.

        Units: m²/s⁴, m²/s² or m². Raises InputError for velocity or displacement of
        Kanai–Tajimi (infinite: its PSD does not vanish at ω = 0).
        """
        from scipy.linalg import solve_continuous_lyapunov

        row = {"acceleration": 0, "velocity": 1, "displacement": 2}[_check_quantity(quantity)]
        a, b, c = self.state_space()
        if row >= c.shape[0]:
            raise InputError(f"quantity = {quantity!r}: infinite for Kanai–Tajimi (omega_f = 0); give a band")
        # white noise of two-sided PSD S0 has intensity 2π·S0
        p = solve_continuous_lyapunov(a, -2.0 * math.pi * self.S0 * (b @ b.T))
        return float(c[row] @ p @ c[row])


def _check_quantity(quantity: str) -> str:
    return check_choice("quantity", quantity, _QUANTITY_POWER)


def _quantity_power(quantity: str) -> int:
    return _QUANTITY_POWER[_check_quantity(quantity)]


# ---------------------------------------------------------------------------------------
# Track irregularities
# ---------------------------------------------------------------------------------------

#: Component order of every track-irregularity array: alignment ry (m, lateral),
#: cross level rθ (rad, roll), vertical profile rz (m, along +z = down).
TRACK_COMPONENTS = ("alignment", "cross_level", "vertical_profile")
TRACK_UNITS = ("m", "rad", "m")


@dataclass(frozen=True)
class GermanTrackSpectrum:
    """German high-speed track spectra (docs/model.md §6), one-sided in Ω (rad/m) as published.

    ``A_a``, ``A_v`` roughness constants (m·rad); ``Omega_c``, ``Omega_r``, ``Omega_s``
    cut-off frequencies (rad/m); ``b`` half distance of the wheel–rail contact points (m).
    """

    name: str
    A_a: float
    A_v: float
    Omega_c: float = 0.8246
    Omega_r: float = 0.0206
    Omega_s: float = 0.4380
    b: float = 0.75

    def one_sided(self, Omega) -> np.ndarray:
        """One-sided PSDs ``(nΩ, 3)`` at Ω ≥ 0 (rad/m): m²/(rad/m), rad²/(rad/m), m²/(rad/m)."""
        o2 = np.square(np.asarray(Omega, dtype=float).ravel())
        c2, r2, s2 = self.Omega_c**2, self.Omega_r**2, self.Omega_s**2
        base = c2 / ((o2 + r2) * (o2 + c2))
        alignment = self.A_a * base
        vertical = self.A_v * base
        cross = (self.A_v / self.b**2) * base * o2 / (o2 + s2)
        return np.stack([alignment, cross, vertical], axis=-1)

    def psd(self, Omega) -> np.ndarray:
        """Two-sided PSDs ``(nΩ, 3)``, even in Ω (rad/m), not band-limited."""
        return one_sided_to_two_sided(self.one_sided(np.abs(np.asarray(Omega, dtype=float))))


GERMAN_HIGH = GermanTrackSpectrum("german_high", A_a=6.125e-7, A_v=1.080e-6)
GERMAN_LOW = GermanTrackSpectrum("german_low", A_a=2.119e-7, A_v=4.032e-7)

#: Registry of track spectra by name. Any object with ``name``, ``one_sided(Ω)`` and
#: ``psd(Ω)`` (both ``(nΩ, 3)`` in TRACK_COMPONENTS order) can be added here.
TRACK_SPECTRA = {GERMAN_HIGH.name: GERMAN_HIGH, GERMAN_LOW.name: GERMAN_LOW}

#: The band of the paper's irregularities, rad/m.
DEFAULT_TRACK_BAND = (0.01 * 2.0 * math.pi, 0.4 * 2.0 * math.pi)


def track_spectrum(kind: str, where: str = ""):
    """The registered track spectrum called ``kind``, else InputError listing the names."""
    return TRACK_SPECTRA[check_choice("kind", kind, sorted(TRACK_SPECTRA), where)]
