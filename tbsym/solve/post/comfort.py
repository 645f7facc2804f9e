"""Ride comfort of the car bodies from their acceleration PSDs (two-sided in ω, docs/model.md §7).

ISO 2631-1:1997 frequency-weighted RMS (the primary measure)
------------------------------------------------------------
ISO 2631-1:1997, *Mechanical vibration and shock — Evaluation of human exposure to whole-body
vibration — Part 1: General requirements*, Annex A, defines each weighting as the product of

- band limiting, a second-order Butterworth high pass at f1 and low pass at f2 (Q = 1/√2):
  ``H_h = 1/(1 + √2·ω1/s + (ω1/s)²)``, ``H_l = 1/(1 + √2·s/ω2 + (s/ω2)²)``;
- the acceleration–velocity transition ``H_t = (1 + s/ω3)/(1 + s/(Q4·ω4) + (s/ω4)²)``;
- the upward step ``H_s = (1 + s/(Q5·ω5) + (s/ω5)²)/(1 + s/(Q6·ω6) + (s/ω6)²)·(ω5/ω6)²``;

with ``s = i·2πf`` and ``ω_j = 2πf_j``. Parameters (Table A.2): **Wk** (vertical z, seated,
standing, recumbent): f1 = 0.4 Hz, f2 = 100 Hz, f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz,
Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91; **Wd** (horizontal x, y): f1 = 0.4 Hz, f2 = 100 Hz,
f3 = f4 = 2.0 Hz, Q4 = 0.63, no upward step. The weighted RMS of an acceleration of two-sided
PSD S(ω) ((m/s²)²·s/rad) is

    a_w = sqrt(2·∫_0^∞ |W(ω)|²·S(ω) dω)        (m/s²),

per time for an evolutionary PSD, and over an exposure ``a_w = sqrt((1/T)∫ a_w(t)² dt)``
(Eq. 1 of the standard, in expectation). For comfort the vibration total value of the three
translational axes on a seat is ``a_v = sqrt(kx²a_wx² + ky²a_wy² + kz²a_wz²)`` with
kx = ky = kz = 1 (clause 8.2). Annex C.2.3 gives the likely reactions in public transport
(:data:`ISO_2631_COMFORT_REACTIONS`; the ranges overlap on purpose).

Sperling's ride index (Wz)
--------------------------
As standardised in GB 5599-85 (Chinese national standard for the dynamic performance of
railway vehicles; UIC 513 does not use Sperling's index but the comfort index N_MV of EN 12299),
after Sperling and Betzhold (1956): a harmonic car-body acceleration of peak amplitude a and
frequency f (Hz) rates

    W = 0.896·(a³·F(f)/f)^(1/10)   (a in cm/s²)   = 3.57·(a³F/f)^(1/10) (a in m/s²)
      = 7.08·(a³F/f)^(1/10) (a in g),

with the frequency correction F of the direction (:func:`sperling_weighting`):
vertical ``0.325·f²`` (0.5–5.9 Hz), ``400/f²`` (5.9–20 Hz), ``1`` (> 20 Hz); lateral
``0.8·f²`` (0.5–5.4 Hz), ``650/f²`` (5.4–26 Hz), ``1`` (> 26 Hz); lines below 0.5 Hz, where F
is not defined, do not count. Several lines combine as ``W = (Σ W_i^10)^(1/10)``.
GB 5599-85 grades passenger coaches: W < 2.5 excellent, 2.5–2.75 good, 2.75–3.0 acceptable
(:data:`GB5599_PASSENGER_GRADES`).

The index is defined on a line spectrum (the amplitude spectrum of a record), not on a PSD: for
a PSD it depends on the line spacing Δf = 1/T of the record analysed (W ∝ T^(−1/20) for a
smooth spectrum). :func:`sperling_index` therefore takes the record length T and uses the
RMS amplitude of each DFT line of a record of that length, ``a_i² = E|a_i|² = 4·S(ω_i)·2πΔf``
(two-sided S); using E[a_i³] of the Rayleigh-distributed amplitudes instead would raise W by
Γ(5/2)^(1/10) − 1 ≈ 2.9 %. This convention is ours; prefer the ISO measure for random input.

Units: frequencies in Hz (f) or rad/s (ω), accelerations in m/s², PSDs (m/s²)²·s/rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tbsym.validation import InputError, check_choice, check_number
from tbsym.solve.engine.frequency import FrequencyGrid

__all__ = [
    "IsoWeighting",
    "ISO_2631_WEIGHTINGS",
    "ISO_2631_COMFORT_REACTIONS",
    "GB5599_PASSENGER_GRADES",
    "iso_weighting",
    "weighted_rms",
    "exposure_rms",
    "vibration_total_value",
    "comfort_reaction",
    "sperling_weighting",
    "sperling_index_lines",
    "sperling_index",
    "sperling_grade",
]


@dataclass(frozen=True)
class IsoWeighting:
    """Parameters of an ISO 2631-1 Annex A weighting (Hz; None: that stage is absent)."""

    name: str
    f1: float
    f2: float
    f3: float | None
    f4: float
    Q4: float
    f5: float | None = None
    Q5: float | None = None
    f6: float | None = None
    Q6: float | None = None

    def response(self, frequency_hz) -> np.ndarray:
        """Complex transfer function W(i·2πf) at frequencies f (Hz, any shape; W(0) = 0)."""
        shape = np.shape(frequency_hz)
        f = np.abs(np.asarray(frequency_hz, dtype=float)).ravel()
        s = 2j * math.pi * np.where(f > 0.0, f, 1.0)
        w1, w2, w4 = (2.0 * math.pi * x for x in (self.f1, self.f2, self.f4))
        high_pass = np.where(f > 0.0, 1.0 / (1.0 + math.sqrt(2.0) * w1 / s + (w1 / s) ** 2), 0.0)
        low_pass = 1.0 / (1.0 + math.sqrt(2.0) * s / w2 + (s / w2) ** 2)
        numerator = 1.0 if self.f3 is None else 1.0 + s / (2.0 * math.pi * self.f3)
        transition = numerator / (1.0 + s / (self.Q4 * w4) + (s / w4) ** 2)
        step = 1.0
        if self.f5 is not None:
            w5, w6 = 2.0 * math.pi * self.f5, 2.0 * math.pi * self.f6
            step = (1.0 + s / (self.Q5 * w5) + (s / w5) ** 2) / (1.0 + s / (self.Q6 * w6) + (s / w6) ** 2)
            step = step * (w5 / w6) ** 2
        return (high_pass * low_pass * transition * step).reshape(shape)


#: ISO 2631-1:1997 Table A.2: Wk (vertical) and Wd (horizontal).
ISO_2631_WEIGHTINGS = {
    "Wk": IsoWeighting("Wk", f1=0.4, f2=100.0, f3=12.5, f4=12.5, Q4=0.63, f5=2.37, Q5=0.91, f6=3.35, Q6=0.91),
    "Wd": IsoWeighting("Wd", f1=0.4, f2=100.0, f3=2.0, f4=2.0, Q4=0.63),
}

#: ISO 2631-1:1997 Annex C.2.3, likely reactions in public transport: (low, high) in m/s² of a_v.
ISO_2631_COMFORT_REACTIONS = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)

#: GB 5599-85 ride quality grades of passenger coaches by Sperling's index: (upper limit, grade).
GB5599_PASSENGER_GRADES = ((2.5, "excellent"), (2.75, "good"), (3.0, "acceptable"))

_SPERLING_DIRECTIONS = ("vertical", "lateral")


def _weighting(name) -> IsoWeighting:
    if isinstance(name, IsoWeighting):
        return name
    return ISO_2631_WEIGHTINGS[check_choice("weighting", name, ISO_2631_WEIGHTINGS)]


def iso_weighting(omega, name: str = "Wk") -> np.ndarray:
    """``|W(ω)|`` (dimensionless) of weighting ``name`` ("Wk" vertical, "Wd" lateral) at ω (rad/s, even)."""
    return np.abs(_weighting(name).response(np.asarray(omega, dtype=float) / (2.0 * math.pi)))


def _finite_psd(psd) -> np.ndarray:
    values = np.asarray(psd, dtype=float)
    if not np.all(np.isfinite(values)):
        raise InputError("psd contains NaN or inf: expected finite two-sided PSD values ((m/s²)²·s/rad)")
    if np.min(values, initial=0.0) < 0.0:
        raise InputError("psd has negative values: expected a PSD ≥ 0 ((m/s²)²·s/rad)")
    return values


def weighted_rms(grid: FrequencyGrid, psd, weighting: str = "Wk", axis: int = -1) -> np.ndarray:
    """ISO 2631-1 weighted RMS ``sqrt(2·Σ_k w_k·|W(ω_k)|²·S[..., k])`` (m/s²) along ``axis``.

    ``psd``: two-sided acceleration PSD on the grid's nodes ((m/s²)²·s/rad), e.g. one value per
    (output, node, time); the result drops ``axis``.
    """
    values = np.moveaxis(_finite_psd(psd), axis, -1)
    return np.sqrt(grid.variance(values * iso_weighting(grid.omega, weighting) ** 2))


def exposure_rms(t, weighted_variance, axis: int = -1) -> np.ndarray:
    """``sqrt((1/T)·∫ a_w(t)² dt)`` (m/s²) over the times ``t`` (s) from a_w² histories (m²/s⁴)."""
    t = np.asarray(t, dtype=float)
    values = np.moveaxis(np.asarray(weighted_variance, dtype=float), axis, -1)
    if t.ndim != 1 or t.size < 2 or values.shape[-1] != t.size or np.any(np.diff(t) <= 0.0):
        raise InputError(f"t: expected {values.shape[-1]} increasing times (s), one per variance value")
    return np.sqrt(np.trapezoid(values, t, axis=-1) / (t[-1] - t[0]))


def vibration_total_value(a_wx, a_wy, a_wz, k=(1.0, 1.0, 1.0)) -> np.ndarray:
    """ISO 2631-1 ``a_v = sqrt(Σ k_i²·a_wi²)`` (m/s²); k = 1 for comfort on a seat (clause 8.2)."""
    kx, ky, kz = (float(v) for v in k)
    return np.sqrt((kx * np.asarray(a_wx)) ** 2 + (ky * np.asarray(a_wy)) ** 2 + (kz * np.asarray(a_wz)) ** 2)


def comfort_reaction(a_v: float) -> str:
    """Likely reaction(s) of ISO 2631-1 Annex C.2.3 for a total value a_v (m/s²), joined by " / "."""
    value = check_number("a_v", a_v, minimum=0.0, why="(m/s²)")
    return " / ".join(label for low, high, label in ISO_2631_COMFORT_REACTIONS if low <= value < high)


# ---------------------------------------------------------------------------------------
# Sperling
# ---------------------------------------------------------------------------------------


def _direction(direction: str) -> str:
    return check_choice("direction", direction, _SPERLING_DIRECTIONS)


def sperling_weighting(frequency_hz, direction: str = "vertical") -> np.ndarray:
    """Sperling's frequency correction F(f) (dimensionless) of GB 5599-85; 0 below 0.5 Hz (undefined)."""
    f = np.abs(np.asarray(frequency_hz, dtype=float))
    if _direction(direction) == "vertical":
        corner, high, factor, numerator = 5.9, 20.0, 0.325, 400.0
    else:
        corner, high, factor, numerator = 5.4, 26.0, 0.8, 650.0
    with np.errstate(divide="ignore"):
        return np.select(
            [f < 0.5, f < corner, f < high], [0.0, factor * f * f, numerator / np.maximum(f, 1e-300) ** 2], 1.0
        )


def sperling_index_lines(frequency_hz, amplitude, direction: str = "vertical", axis: int = -1) -> np.ndarray:
    """Sperling's W of harmonic lines: peak amplitudes ``amplitude`` (m/s²) at ``frequency_hz`` (Hz).

    ``W = 3.57·(Σ_i a_i³·F(f_i)/f_i)^(1/10)`` along ``axis`` (a in m/s²; = 0.896 with a in cm/s²).
    """
    f = np.asarray(frequency_hz, dtype=float)
    a = np.moveaxis(np.abs(np.asarray(amplitude, dtype=float)), axis, -1)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(f)) and np.all(f > 0.0)):
        raise InputError("sperling_index_lines: expected finite amplitudes (m/s²) and frequencies > 0 (Hz)")
    a_cm = 100.0 * a  # the index is defined with a in cm/s²
    return 0.896 * np.sum(a_cm**3 * (sperling_weighting(f, direction) / f), axis=-1) ** 0.1


def sperling_index(grid: FrequencyGrid, psd, direction: str = "vertical", record_length: float = 5.0, axis: int = -1):
    """Sperling's W of an acceleration with two-sided PSD ``psd`` ((m/s²)²·s/rad) on ``grid``.

    The PSD is read as the expected line spectrum of a record of ``record_length`` T (s): lines at
    f_i = i/T (Hz) within the grid's band, RMS amplitudes ``a_i = sqrt(4·S(2πf_i)·2π/T)`` (m/s²,
    S linearly interpolated on the grid), then :func:`sperling_index_lines` (module notes: the
    value depends on T; give the length of the records the rating is meant for).
    """
    T = check_number("record_length", record_length, minimum=0.0, include_minimum=False, why="(s)")
    values = np.moveaxis(_finite_psd(psd), axis, -1)
    if values.shape[-1] != grid.size:
        raise InputError(f"psd has {values.shape[-1]} values along axis {axis}, the grid has {grid.size}")
    low, high = grid.band
    first = max(1, math.ceil(low / (2.0 * math.pi) * T))
    lines = np.arange(first, math.floor(high / (2.0 * math.pi) * T) + 1) / T  # Hz
    if lines.size == 0:
        raise InputError(f"record_length = {T!r} s: no DFT line 1/T falls inside the grid's band")
    flat = values.reshape(-1, grid.size)
    at_lines = np.stack([np.interp(2.0 * math.pi * lines, grid.omega, row) for row in flat]).reshape(
        values.shape[:-1] + lines.shape
    )
    amplitude = np.sqrt(4.0 * at_lines * 2.0 * math.pi / T)
    return sperling_index_lines(lines, amplitude, direction)


def sperling_grade(index: float) -> str:
    """GB 5599-85 grade of a passenger coach for Sperling's index: excellent, good, acceptable or
    "not acceptable"."""
    value = check_number("Sperling index", index, minimum=0.0)
    for limit, grade in GB5599_PASSENGER_GRADES:
        if value < limit:
            return grade
    return "not acceptable"
