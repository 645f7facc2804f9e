"""Extreme values of a non-stationary Gaussian output from its time-dependent PSD.

For an output ``y(t) = μ(t) + x(t)`` with a deterministic mean μ (e.g. the gravity response) and
a zero-mean Gaussian random part x of time-dependent two-sided PSD ``S(ω, t)`` (the PEM result,
docs/model.md §7–8), this module gives up-crossing rates, the probability that y leaves a safe
domain during [t_0, T] and the distribution and expected value of the maximum.

Spectral moments (one-sided moments of the two-sided PSD, on a :class:`FrequencyGrid`):

    λ_j(t) = 2·Σ_k w_k·ω_k^j·S(ω_k, t)        (unit²·(rad/s)^j).

For a non-stationary process λ_2 of the evolutionary PSD is not exactly the variance of ẏ;
PEM gives the derivative's own variance directly (the velocity of a displacement output),
which is then the better λ_2 (:meth:`SpectralMoments.from_psd` with ``derivative_psd``, or
:meth:`SpectralMoments.from_variances`). ν0 = sqrt(λ2/λ0)/(2π) (Hz) is the mean rate of zero
up-crossings, ``q = sqrt(1 − λ1²/(λ0·λ2))`` Vanmarcke's bandwidth factor (0 narrow, 1 broad band;
clipped to [0, 1]; q = 1 when λ1 is not given, which is conservative: it gives the largest rate).

Rice: the mean rate of up-crossings of a level b is ``ν⁺(b, t) = ν0·exp(−(b − μ)²/(2λ0))``
(the correlation of x and ẋ of a non-stationary process, ½dλ0/dt, is neglected).

First passage (Vanmarcke 1975, "On the distribution of the first-passage time for normal
stationary random processes", J. Appl. Mech. 42, 215–220; applied with the instantaneous
moments as for non-stationary responses by Corotis, Vanmarcke and Cornell, J. Eng. Mech. Div.
ASCE 98, 1972). With the distances ``r_i = (gap to barrier i)/σ`` of the barriers of the safe
domain, their Poisson rates ``ν_i = ν0·exp(−r_i²/2)``, ``ν_P = Σ ν_i``, the nearest barrier
``r = min r_i`` and the rate of envelope up-crossings of that level
``ν_E = sqrt(2π)·q_e·r·ν0·exp(−r²/2)`` (q_e = q^1.2, Vanmarcke's empirically modified
bandwidth; ``bandwidth_exponent`` = 1 gives the original q), the decay rate of the
survival probability is

    α(t) = ν_P·(1 − exp(−ν_E/ν_P)) / (1 − exp(−r²/2)).

This is exactly Vanmarcke's double-barrier form for ``|y| > b`` with μ = 0
(``α = 2ν0·(1 − exp(−sqrt(π/2)·q_e·r))/(exp(r²/2) − 1)``) and his single-barrier form for one
barrier (``α = ν0·(1 − exp(−sqrt(2π)·q_e·r))/(exp(r²/2) − 1)``); with a non-zero mean and two
barriers it passes continuously from the first to the second as one barrier comes closer (our
generalisation). ``method="poisson"`` gives α = ν_P (independent crossings, Rice/Poisson).

The probability of leaving the safe domain during [t_0, T] is

    P(T) = 1 − P_0·exp(−∫_{t_0}^{T} α(t) dt),

P_0 the probability that y(t_0) is inside (1 for a response starting from rest). Where the
mean itself reaches a barrier (r ≤ 0) the exceedance is taken as certain (α = ∞, P = 1).

Barriers: ``"double"`` — leaving ``|y| ≤ b`` (b > 0); ``"upper"`` — ``y > b``; ``"lower"`` —
``y < b``. The maximum ``M`` (of |y|, y, or the minimum of y) has ``P(M > b) = P(b)``; its
expected value is integrated from that distribution (:func:`expected_maximum`).

Units: t in s, ω in rad/s, levels and means in the output's unit, rates in 1/s (Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from tbsym.validation import InputError, check_choice, check_integer, check_number, check_values
from tbsym.solve.engine.frequency import FrequencyGrid

__all__ = [
    "SpectralMoments",
    "spectral_moment",
    "BARRIERS",
    "upcrossing_rate",
    "first_passage_rate",
    "exceedance_probability",
    "expected_maximum",
    "maximum_quantile",
    "check_threshold",
]

BARRIERS = ("double", "upper", "lower")
METHODS = ("vanmarcke", "poisson")
#: Vanmarcke's empirical correction of the bandwidth factor: q_e = q**1.2.
VANMARCKE_BANDWIDTH_EXPONENT = 1.2


@dataclass(frozen=True)
class SpectralMoments:
    """Spectral moments of a zero-mean Gaussian output, each ``(..., nt)`` (time last).

    ``lambda0`` (unit², the variance), ``lambda2`` (unit²·(rad/s)², the derivative's variance),
    ``lambda1`` (unit²·rad/s) or None (then q = 1).
    """

    lambda0: np.ndarray
    lambda2: np.ndarray
    lambda1: np.ndarray | None = None

    def __post_init__(self):
        l0 = np.asarray(self.lambda0, dtype=float)
        l2 = np.asarray(self.lambda2, dtype=float)
        if l0.ndim < 1 or l2.shape != l0.shape:
            raise InputError(
                f"spectral moments: lambda0 shape {l0.shape}, lambda2 shape {l2.shape}: expected equal shapes (..., nt)"
            )
        l1 = None if self.lambda1 is None else np.asarray(self.lambda1, dtype=float)
        if l1 is not None and l1.shape != l0.shape:
            raise InputError(f"spectral moments: lambda1 shape {l1.shape}: expected {l0.shape}")
        for name, value in (("lambda0", l0), ("lambda2", l2), ("lambda1", l1)):
            if value is not None and not np.all(np.isfinite(value)):
                raise InputError(f"spectral moments: {name} contains NaN or inf: expected finite values")
        for value in (l0, l2):  # round-off negatives of a PEM sum are clipped, real ones rejected
            if np.min(value, initial=0.0) < -1e-12 * max(float(np.max(np.abs(value), initial=0.0)), 1e-300):
                raise InputError("spectral moments: lambda0 and lambda2 must be ≥ 0 (variances)")
        object.__setattr__(self, "lambda0", np.clip(l0, 0.0, None))
        object.__setattr__(self, "lambda2", np.clip(l2, 0.0, None))
        object.__setattr__(self, "lambda1", l1)

    @classmethod
    def from_psd(cls, grid: FrequencyGrid, psd, derivative_psd=None, frequency_axis: int = -2) -> "SpectralMoments":
        """Moments of the two-sided PSD ``psd`` (unit²·s/rad) on ``grid`` along ``frequency_axis``.

        The remaining axes keep their order and must end with time, e.g. ``(n_out, nω, nt)`` with
        the default axis. ``derivative_psd``: the PSD of the derivative (same shape) when known
        (PEM velocity output): then λ2 is its variance instead of ``2Σ w ω² S``.
        """
        psd = np.moveaxis(np.asarray(psd, dtype=float), frequency_axis, -1)
        lambda0 = spectral_moment(grid, psd, 0)
        lambda1 = spectral_moment(grid, psd, 1)
        if derivative_psd is None:
            lambda2 = spectral_moment(grid, psd, 2)
        else:
            derivative = np.moveaxis(np.asarray(derivative_psd, dtype=float), frequency_axis, -1)
            if derivative.shape != psd.shape:
                raise InputError(f"derivative_psd shape {derivative.shape}: expected the shape of psd {psd.shape}")
            lambda2 = spectral_moment(grid, derivative, 0)
        return cls(lambda0, lambda2, lambda1)

    @classmethod
    def from_variances(cls, variance, derivative_variance, lambda1=None) -> "SpectralMoments":
        """From σ²(t) (unit²) and the derivative's σ²(t) (unit²/s²), optionally λ1 (unit²·rad/s)."""
        return cls(variance, derivative_variance, lambda1)

    @property
    def shape(self) -> tuple:
        return np.shape(self.lambda0)

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviation σ(t), output unit."""
        return np.sqrt(self.lambda0)

    @property
    def zero_upcrossing_rate(self) -> np.ndarray:
        """ν0(t) = sqrt(λ2/λ0)/(2π), Hz (0 where λ0 = 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.sqrt(self.lambda2 / self.lambda0) / (2.0 * math.pi)
        return np.where(self.lambda0 > 0.0, rate, 0.0)

    @property
    def bandwidth(self) -> np.ndarray:
        """Vanmarcke's q(t) = sqrt(1 − λ1²/(λ0λ2)) in [0, 1]; 1 without λ1 or where λ0λ2 = 0."""
        if self.lambda1 is None:
            return np.ones(self.shape)
        product = self.lambda0 * self.lambda2
        with np.errstate(divide="ignore", invalid="ignore"):
            q2 = 1.0 - self.lambda1**2 / product
        return np.where(product > 0.0, np.sqrt(np.clip(q2, 0.0, 1.0)), 1.0)


def spectral_moment(grid: FrequencyGrid, psd, order: int, axis: int = -1) -> np.ndarray:
    """One-sided moment ``λ_j = 2·Σ_k w_k·ω_k^j·S[..., k]`` (unit²·(rad/s)^j) of two-sided PSD values
    (unit²·s/rad) on the grid's nodes, along ``axis``."""
    order = check_integer("order", order, 0, "spectral moment", accept_float=True)
    values = np.moveaxis(np.asarray(psd, dtype=float), axis, -1)
    if values.shape[-1] != grid.size:
        raise InputError(f"psd has {values.shape[-1]} values along axis {axis}, the grid has {grid.size}")
    return 2.0 * values @ (grid.weights * grid.omega**order)


# ---------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------


def check_threshold(threshold, barrier: str = "double", name: str = "threshold") -> np.ndarray:
    """``threshold`` (output unit) as a float array: finite, and > 0 for a double barrier; else InputError."""
    check_choice("barrier", barrier, BARRIERS)
    if barrier == "double":
        return check_values(name, threshold, minimum=0.0, include_minimum=False, why="for a double barrier |y| > b")
    return check_values(name, threshold)


def _check_time(t, moments: SpectralMoments) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    nt = moments.shape[-1]
    if t.ndim != 1 or t.size != nt or nt < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise InputError(f"t: expected {nt} finite, strictly increasing times (s), one per moment value")
    return t


def _mean(mean, moments: SpectralMoments) -> np.ndarray:
    if mean is None:
        return np.zeros(1)
    value = np.asarray(mean, dtype=float)
    if not np.all(np.isfinite(value)):
        raise InputError("mean: expected finite values (output unit)")
    try:
        np.broadcast_shapes(value.shape, moments.shape)
    except ValueError:
        raise InputError(f"mean shape {value.shape}: expected a shape broadcastable to {moments.shape}") from None
    return value


def _check_method(method: str, bandwidth_exponent: float) -> float:
    check_choice("method", method, METHODS)
    return check_number("bandwidth_exponent", bandwidth_exponent, minimum=0.0, include_minimum=False)


# ---------------------------------------------------------------------------------------
# Rates
# ---------------------------------------------------------------------------------------


def upcrossing_rate(moments: SpectralMoments, level, mean=None) -> np.ndarray:
    """Rice's mean rate of up-crossings of ``level`` by y = μ + x: ``ν0·exp(−(b − μ)²/(2λ0))`` (Hz).

    ``level`` (output unit) broadcasts against the leading axes of the moments; the result has
    the broadcast shape with time last. Where λ0 = 0 the rate is 0.
    """
    level = check_threshold(level, "upper", "level")[..., None]
    gap = level - _mean(mean, moments)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(moments.lambda0 > 0.0, gap**2 / moments.lambda0, np.inf)
    return moments.zero_upcrossing_rate * np.exp(-0.5 * r2)


def _gaps(threshold: np.ndarray, mean: np.ndarray, barrier: str) -> list[np.ndarray]:
    """Distances from the mean to each barrier (output unit; > 0 inside the safe domain)."""
    b = threshold[..., None]
    if barrier == "upper":
        return [b - mean]
    if barrier == "lower":
        return [mean - b]
    return [b - mean, b + mean]


def _distances(gaps: list[np.ndarray], sigma: np.ndarray) -> list[np.ndarray]:
    """Gaps in standard deviations; ±inf where σ = 0 (inside or beyond the barrier)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return [np.where(sigma > 0.0, g / sigma, np.where(g > 0.0, np.inf, -np.inf)) for g in gaps]


def first_passage_rate(
    moments: SpectralMoments,
    threshold,
    barrier: str = "double",
    mean=None,
    method: str = "vanmarcke",
    bandwidth_exponent: float = VANMARCKE_BANDWIDTH_EXPONENT,
) -> np.ndarray:
    """Decay rate α(t) (1/s) of the probability of staying in the safe domain (module notes).

    ``threshold`` (output unit) broadcasts against the leading axes of the moments; ``mean``
    μ(t) broadcasts against ``(..., nt)``. The result has the broadcast shape with time last;
    it is ``inf`` where the mean reaches the barrier.
    """
    threshold = check_threshold(threshold, barrier)
    exponent = _check_method(method, bandwidth_exponent)
    mean = _mean(mean, moments)
    nu0 = moments.zero_upcrossing_rate
    r = _distances(_gaps(threshold, mean, barrier), moments.sigma)
    r_min = r[0] if len(r) == 1 else np.minimum(r[0], r[1])
    beyond = r_min <= 0.0
    unreachable = np.isinf(r_min) & ~beyond
    r_safe = np.where(beyond | unreachable, 1.0, r_min)
    with np.errstate(over="ignore", invalid="ignore"):
        # Poisson rates relative to the nearest barrier's: no underflow of their ratio
        relative = sum(np.exp(-0.5 * (np.where(beyond | unreachable, 1.0, ri) ** 2 - r_safe**2)) for ri in r)
        poisson = nu0 * np.exp(-0.5 * r_safe**2) * relative
        if method == "poisson":
            rate = poisson
        else:
            q_e = moments.bandwidth**exponent
            ratio = math.sqrt(2.0 * math.pi) * q_e * r_safe / relative  # ν_E / ν_P
            rate = np.where(poisson > 0.0, poisson * -np.expm1(-ratio) / -np.expm1(-0.5 * r_safe**2), 0.0)
    rate = np.where(unreachable, 0.0, rate)
    return np.where(beyond, np.inf, rate)


def _inside_probability(moments: SpectralMoments, threshold, barrier: str, mean) -> np.ndarray:
    """P(y(t) inside the safe domain) at every t (Gaussian), the broadcast shape with time last."""
    probabilities = [ndtr(r) for r in _distances(_gaps(threshold, mean, barrier), moments.sigma)]
    if len(probabilities) == 1:
        return probabilities[0]
    return np.clip(probabilities[0] + probabilities[1] - 1.0, 0.0, 1.0)


def exceedance_probability(
    t,
    moments: SpectralMoments,
    threshold,
    barrier: str = "double",
    mean=None,
    method: str = "vanmarcke",
    bandwidth_exponent: float = VANMARCKE_BANDWIDTH_EXPONENT,
    initial: bool = True,
) -> np.ndarray:
    """Probability that y leaves the safe domain at least once during [t[0], t[-1]] (module notes).

    ``t`` (s): the times of the moments (last axis, increasing; uniform or not, trapezoidal
    integration of α). ``threshold`` (output unit; finite, > 0 for "double") broadcasts against
    the leading axes of the moments, the result has that broadcast shape. ``initial``: include
    the probability of starting outside at t[0] (nil for a response from rest).
    """
    t = _check_time(t, moments)
    threshold = check_threshold(threshold, barrier)
    mean_values = _mean(mean, moments)
    rate = first_passage_rate(moments, threshold, barrier, mean_values, method, bandwidth_exponent)
    certain = np.any(np.isinf(rate), axis=-1)
    integral = np.trapezoid(np.where(np.isinf(rate), 0.0, rate), t, axis=-1)
    survival = np.exp(-integral)
    if initial:
        survival = survival * _inside_probability(moments, threshold, barrier, mean_values)[..., 0]
    return np.where(certain, 1.0, 1.0 - survival)


# ---------------------------------------------------------------------------------------
# Distribution of the maximum
# ---------------------------------------------------------------------------------------


def _maximum_distribution(t, moments, barrier, mean, method, bandwidth_exponent, initial, n_levels):
    """Levels (n_levels, *lead) and P(M > level) of the maximum (minimum for "lower")."""
    check_choice("barrier", barrier, BARRIERS)
    n_levels = check_integer("n_levels", n_levels, 16, accept_float=True)
    t = _check_time(t, moments)
    mean_values = np.broadcast_to(_mean(mean, moments), moments.shape)
    sigma_max = np.max(moments.sigma, axis=-1)
    lead = moments.shape[:-1]
    if barrier == "double":
        start = np.max(np.abs(mean_values), axis=-1)
    elif barrier == "upper":
        start = np.max(mean_values, axis=-1)
    else:
        start = np.min(mean_values, axis=-1)
    direction = -1.0 if barrier == "lower" else 1.0
    span = 8.0
    while True:
        offsets = np.linspace(0.0, span, int(n_levels))
        # the first level sits just beyond the mean path, where P = 1
        levels = start[None] + direction * np.maximum(offsets[(slice(None),) + (None,) * len(lead)], 1e-9) * np.where(
            sigma_max > 0.0, sigma_max, 1.0
        )[None]
        if barrier == "double":
            levels = np.maximum(levels, 1e-300)
        p = exceedance_probability(t, moments, levels, barrier, mean_values, method, bandwidth_exponent, initial)
        if np.all(p[-1] < 1e-10) or span > 64.0:
            break
        span *= 2.0
    return levels, np.where(sigma_max[None] > 0.0, p, 0.0), start


def expected_maximum(
    t,
    moments: SpectralMoments,
    barrier: str = "double",
    mean=None,
    method: str = "vanmarcke",
    bandwidth_exponent: float = VANMARCKE_BANDWIDTH_EXPONENT,
    initial: bool = True,
    n_levels: int = 801,
) -> np.ndarray:
    """Expected extreme over [t[0], t[-1]], output unit, shape of the moments' leading axes.

    "double": E[max |y|]; "upper": E[max y]; "lower": E[min y]. From the distribution
    ``P(M > b)`` of :func:`exceedance_probability`: ``E[M] = b_0 + ∫_{b_0}^∞ P(M > b) db`` with b_0
    the extreme of the mean path (below which exceedance is certain), by the trapezoidal rule
    on ``n_levels`` levels reaching out to where P < 1e-10.
    """
    levels, p, start = _maximum_distribution(t, moments, barrier, mean, method, bandwidth_exponent, initial, n_levels)
    area = np.trapezoid(p, levels, axis=0)
    return start + area


def maximum_quantile(
    t,
    moments: SpectralMoments,
    probability: float,
    barrier: str = "double",
    mean=None,
    method: str = "vanmarcke",
    bandwidth_exponent: float = VANMARCKE_BANDWIDTH_EXPONENT,
    initial: bool = True,
    n_levels: int = 801,
) -> np.ndarray:
    """The level (output unit) exceeded with ``probability`` in (0, 1) during the run:
    ``P(M > b) = probability`` (e.g. 0.05 for the 95 % fractile of the maximum)."""
    p_target = check_number("probability", probability, minimum=0.0, maximum=1.0, include_minimum=False,
                            include_maximum=False)
    levels, p, start = _maximum_distribution(t, moments, barrier, mean, method, bandwidth_exponent, initial, n_levels)
    flat_levels = levels.reshape(levels.shape[0], -1)
    flat_p = p.reshape(p.shape[0], -1)
    out = np.empty(flat_p.shape[1])
    for j in range(flat_p.shape[1]):
        # P decreases along the levels; interpolate on the reversed (increasing) arrays
        out[j] = np.interp(p_target, flat_p[::-1, j], flat_levels[::-1, j])
    return out.reshape(np.shape(start))
