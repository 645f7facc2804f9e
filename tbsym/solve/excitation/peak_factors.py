"""Expected peak factors of zero-mean Gaussian processes over a finite duration (first passage).

The peak factor p is the expected largest ``|x(t)|`` over a duration T divided by the standard
deviation σ of x. It is a function of T and of three spectral moments of x,

    λ_k = ∫_{−∞}^{∞} |ω|^k S(ω) dω = 2 ∫_0^∞ ω^k S(ω) dω        (S two-sided in ω rad/s),

through the number of zero crossings ``N_z = T·sqrt(λ2/λ0)/π`` (both directions: twice the
mean number of up-crossings ν0·T, ν0 = sqrt(λ2/λ0)/(2π) Hz) and Vanmarcke's bandwidth factor
``q = sqrt(1 − λ1²/(λ0·λ2))`` (0 narrow band, 1 broad band). Any common factor of the moments
cancels, so moments per Hz or per rad/s, one- or two-sided, give the same p.

- :func:`vanmarcke_peak_factor`: Vanmarcke (1975), "On the distribution of the first-passage
  time for normal stationary random processes", J. Appl. Mech. 42, 215-220, Eq. (29): the
  probability that |x| stays below r·σ over T is ``P0·exp(−N_z·(1 − exp(−sqrt(π/2)·q_e·r)) /
  (exp(r²/2) − 1))`` with q_e = q^1.2 (his empirical correction for clumped crossings) and the
  expected peak factor is ``∫_0^∞ (1 − P(r)) dr``. ``start="rest"`` takes P0 = 1 (a response
  that starts from rest, as an oscillator at the start of an earthquake); ``start="stationary"``
  P0 = 1 − exp(−r²/2) (the process already stationary at t = 0; Der Kiureghian 1980, Eq. 2, and
  pyRVT's ``Vanmarcke1975``). tbsym's first-passage module (``tbsym.solve.post.extremes``) uses
  the same hazard for the train's outputs.
- :func:`der_kiureghian_peak_factor`: Der Kiureghian (1980), "Structural response to stationary
  excitation", J. Eng. Mech. Div. ASCE 106, 1195-1213: Davenport's asymptotic mean
  ``sqrt(2 ln ν_e) + 0.5772/sqrt(2 ln ν_e)`` with the effective number of crossings
  ``ν_e = (1.63·q^0.45 − 0.38)·N_z`` for 0.1 < q ≤ 0.69, N_z above, ``max(2.1, 2q·N_z)`` for
  q ≤ 0.1, and at least 1.33 (the limits of Igusa & Der Kiureghian 1985 as pyRVT applies them).
- :func:`vanmarcke_equivalent_damping`: Vanmarcke (1976) "Structural response to earthquakes"
  (in Lomnitz & Rosenblueth, Seismic Risk and Engineering Decisions): an oscillator starting
  from rest under stationary input for a duration T responds about as a stationary oscillator
  of damping ``ζ_s = ζ/(1 − exp(−2ζω_n T))`` (its variance grows as white noise's would).

Both peak factors were compared with pyRVT 0.8.1 (``Vanmarcke1975``, ``DerKiureghian1985``) at
five oscillators (tests/test_spectrum_compatible.py holds its numbers). pyRVT is not a
dependency: see :mod:`tbsym.solve.excitation.spectrum_compatible`.

Units: moments in (unit)²·(rad/s)^k, durations in s, ω in rad/s; peak factors dimensionless.
"""

from __future__ import annotations

import math

import numpy as np

from tbsym.errors import InputError

#: Fewest zero crossings a peak factor is computed for (pyRVT's ``_MIN_ZERO_CROSSINGS``): below
#: about one crossing the asymptotic formulas lose meaning.
MIN_ZERO_CROSSINGS = 1.33
#: Vanmarcke's empirical exponent of the bandwidth, q_e = q^1.2.
VANMARCKE_BANDWIDTH_EXPONENT = 1.2
#: Peak levels r (in σ) over which Vanmarcke's complementary distribution is integrated: at
#: r = 10 it is below 1e-17 for up to 1e4 crossings. The trapezoid rule on 2001 points agrees
#: with adaptive quadrature to 1e-6 (tested).
_LEVELS = np.linspace(0.0, 10.0, 2001)
STARTS = ("rest", "stationary")


def zero_crossings(l0, l2, duration):
    """Mean number of zero crossings over ``duration`` (s): ``T·sqrt(λ2/λ0)/π``."""
    return duration * np.sqrt(np.asarray(l2, float) / np.asarray(l0, float)) / math.pi


def bandwidth_factor(l0, l1, l2):
    """Vanmarcke's ``q = sqrt(1 − λ1²/(λ0·λ2))``, clipped to [0, 1] against round-off."""
    l0, l1, l2 = (np.asarray(m, dtype=float) for m in (l0, l1, l2))
    return np.sqrt(np.clip(1.0 - l1 * l1 / (l0 * l2), 0.0, 1.0))


def vanmarcke_peak_factor(l0, l1, l2, duration, *, start: str = "rest",
                          bandwidth_exponent: float = VANMARCKE_BANDWIDTH_EXPONENT) -> np.ndarray:
    """Expected peak factor of Vanmarcke (1975) (module notes), element-wise over the moments.

    ``l0, l1, l2``: spectral moments (arrays of one shape); ``duration`` T > 0 (s); ``start``
    "rest" (P0 = 1) or "stationary" (P0 = 1 − exp(−r²/2)).
    """
    if start not in STARTS:
        raise InputError(f"start = {start!r}: expected one of {', '.join(STARTS)}")
    n_z = np.maximum(zero_crossings(l0, l2, duration), MIN_ZERO_CROSSINGS)
    q_e = bandwidth_factor(l0, l1, l2) ** bandwidth_exponent
    shape = n_z.shape
    n_z, q_e = n_z.reshape(-1, 1), q_e.reshape(-1, 1)
    r = _LEVELS[1:][None, :]
    inside = np.exp(-0.5 * r * r)  # exp(−r²/2)
    # N_z·e^{−r²/2}·(1 − e^{−sqrt(π/2)·q_e·r})/(1 − e^{−r²/2}), with expm1 for small r
    hazard = n_z * inside * (-np.expm1(-math.sqrt(0.5 * math.pi) * q_e * r)) / (-np.expm1(-0.5 * r * r))
    start_inside = 1.0 if start == "rest" else 1.0 - inside
    exceed = 1.0 - start_inside * np.exp(-hazard)
    exceed = np.concatenate([np.ones((exceed.shape[0], 1)), exceed], axis=1)  # P(peak > 0) = 1
    return np.trapezoid(exceed, _LEVELS, axis=1).reshape(shape)


def der_kiureghian_peak_factor(l0, l1, l2, duration) -> np.ndarray:
    """Expected peak factor of Der Kiureghian (1980) (module notes), element-wise."""
    n_z = zero_crossings(l0, l2, duration)
    q = bandwidth_factor(l0, l1, l2)
    effective = np.where(
        q <= 0.1, np.maximum(2.1, 2.0 * q * n_z),
        np.where(q <= 0.69, (1.63 * q**0.45 - 0.38) * n_z, n_z))
    x = np.sqrt(2.0 * np.log(np.maximum(effective, MIN_ZERO_CROSSINGS)))
    return x + 0.5772 / x


PEAK_FACTORS = {"vanmarcke": vanmarcke_peak_factor, "der_kiureghian": der_kiureghian_peak_factor}


def peak_factor(name: str, l0, l1, l2, duration) -> np.ndarray:
    """The peak factor called ``name`` ("vanmarcke": from rest; "der_kiureghian")."""
    if name not in PEAK_FACTORS:
        raise InputError(f"peak_factor = {name!r}: expected one of {', '.join(PEAK_FACTORS)}")
    return PEAK_FACTORS[name](l0, l1, l2, duration)


def vanmarcke_equivalent_damping(damping, omega_n, duration):
    """``ζ_s = ζ/(1 − exp(−2ζ·ω_n·T))`` (module notes): ω_n in rad/s, T in s; ζ_s ≥ ζ."""
    return damping / -np.expm1(-2.0 * damping * np.asarray(omega_n, dtype=float) * duration)
