"""The response spectrum a uniformly modulated random ground motion implies, time step by time step.

Conventions: SI; the PSD G(ω) is two-sided in ω (rad/s), (m/s²)²·s/rad; pseudo-spectral
accelerations Sa = ω_n²·E[max |u|] (m/s²) of oscillators of period T (s), damping ratio ζ, at
rest when the record starts.

Why not the stationary theory alone
-----------------------------------
:class:`~tbsym.solve.excitation.spectrum_compatible.OscillatorBank` treats the input as stationary
over a duration s, the oscillator's build-up by Vanmarcke's equivalent damping and its peak by a
stationary first-passage formula. That is accurate where an oscillator sees many cycles, and
wrong by up to 13 % where it sees two or three (a 4 s oscillator under a 10 s strong phase),
and it knows nothing of the rise and decay of Eq. (8) or of the free vibration after the shaking.
Here the input is what the samples and the PEM use: ``a(t) = ge(t)·x(t)``, x stationary with PSD
G, ge the modulation, followed by free vibration to the end of the record.

Method
------
For each frequency ω of a geometric quadrature grid over the band, the pseudo response ``y(t)``
of ``ÿ + 2ζω_n·ẏ + ω_n²·y = −ge(t)·e^{iωt}`` from rest is advanced exactly over steps of
``step`` s for ge linear in each step (the transition of the oscillator augmented with the
harmonic, one matrix exponential per oscillator and frequency). The evolutionary spectral
moments of the relative displacement are then

    λ0(t) = 2∫ G|y|² dω,   λ1(t) = 2∫ G·Im(ȳ·ẏ) dω,   λ2(t) = 2∫ G|ẏ|² dω

(for a stationary response λ1 is the usual first moment: y = H·e^{iωt} gives Im(ȳ·ẏ) = ω|H|²),
and the expected peak is the first-passage integral with Vanmarcke's (1975) hazard taken at each
instant (Corotis, Vanmarcke & Cornell 1972, "First passage of nonstationary random processes",
J. Eng. Mech. Div. ASCE 98, 401-414), from rest:

    P(max|u| ≤ r) = exp(−∫ α(r, t) dt),
    α = 2ν·e^{−r²/2λ0}·(1 − e^{−sqrt(π/2)·q_e·r/sqrt(λ0)}) / (1 − e^{−r²/2λ0}),
    ν = sqrt(λ2/λ0)/(2π),  q_e = (1 − λ1²/(λ0·λ2))^{0.6},   E[max|u|] = ∫ (1 − P) dr.

Measured (tests/test_spectrum_compatible.py; GB 50011 8-degree fortification, group 2, site II,
the PSD matched by the stationary theory, 10 s window): at 4 s the samples' mean is 12.5 % above
the target, this theory 5.6 % above it, the stationary one 0.6 %; between 0.1 and 3 s all three
agree within 4 %.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

from tbsym.solve.excitation.peak_factors import VANMARCKE_BANDWIDTH_EXPONENT

#: Time step (s) of the pseudo responses: exact for a modulation linear within a step, so it
#: needs to resolve only ge(t) and the moments' envelope, not the oscillations.
DEFAULT_STEP = 0.04
#: Quadrature frequencies per half-power half-width ζ·ω_n (geometric grid, so the same for all).
POINTS_PER_HALFWIDTH = 4
#: Peak levels over which the first-passage distribution is integrated, in units of the largest
#: standard deviation of the response over the record.
_LEVELS = np.linspace(0.0, 8.0, 161)


def _step_matrices(omega_n: np.ndarray, damping: float, omega: np.ndarray, step: float):
    """Transition of (y, ẏ) over one step and the responses to the two load shapes.

    Returns ``A (P, 2, 2)`` (real) and ``Ra, Rb (P, W, 2)`` (complex): the state at the end of a
    step from rest under the loads ``−e^{iωs}`` and ``−(s/step)·e^{iωs}``, 0 ≤ s ≤ step.
    """
    P, W = omega_n.size, omega.size
    free = np.zeros((P, 2, 2))
    free[:, 0, 1] = 1.0
    free[:, 1, 0] = -omega_n**2
    free[:, 1, 1] = -2.0 * damping * omega_n
    transition = expm(free * step)
    # the oscillator augmented with the load's shape, w1 = e^{iωs} and w2 = (s/step)·e^{iωs}
    # (ẇ1 = iω·w1, ẇ2 = w1/step + iω·w2): the response from rest is the column of w1
    with_w1 = np.zeros((P, W, 3, 3), dtype=complex)
    with_w1[:, :, :2, :2] = free[:, None]
    with_w1[:, :, 1, 2] = -1.0  # the load −w1 on ÿ
    with_w1[:, :, 2, 2] = 1j * omega[None, :]
    Ra = expm(with_w1 * step)[..., :2, 2]
    with_w2 = np.zeros((P, W, 4, 4), dtype=complex)
    with_w2[:, :, :2, :2] = free[:, None]
    with_w2[:, :, 1, 3] = -1.0  # the load −w2 on ÿ
    with_w2[:, :, 2, 2] = 1j * omega[None, :]
    with_w2[:, :, 3, 2] = 1.0 / step
    with_w2[:, :, 3, 3] = 1j * omega[None, :]
    Rb = expm(with_w2 * step)[..., :2, 2]
    return transition, Ra, Rb


class ModulatedOscillatorBank:
    """Oscillators of ``periods`` (s) and damping ζ under ``ge(t)·x(t)`` on ``band`` (rad/s).

    ``modulation``: a callable ge(t) (dimensionless, t in s), e.g.
    :class:`~tbsym.solve.excitation.modulation.Modulation` or
    :class:`~tbsym.solve.excitation.spectrum_compatible.StrongPhaseWindow`; ``record_length``
    (s): the end of the record (the response's free vibration after the shaking included);
    ``step`` (s) of the pseudo responses. :meth:`pseudo_acceleration` gives Sa (m/s²) for a PSD.
    """

    def __init__(self, periods, damping: float, modulation, record_length: float, band,
                 step: float = DEFAULT_STEP):
        self.periods = np.asarray(periods, dtype=float)
        self.damping = float(damping)
        self.omega_n = 2.0 * math.pi / self.periods
        low, high = float(band[0]), float(band[1])
        count = max(64, math.ceil(math.log(high / low) * POINTS_PER_HALFWIDTH / self.damping))
        self.omega = np.geomspace(low, high, count)
        weights = self.omega * math.log(high / low) / (count - 1)  # dω = ω·d(ln ω), trapezoid
        weights[[0, -1]] *= 0.5
        self._weights = 2.0 * weights  # λ = 2∫_0^∞ (…)·G dω for a two-sided G
        self.time = np.arange(int(math.ceil(record_length / step)) + 1) * step
        self.step = step
        self._ge = np.asarray(modulation(self.time), dtype=float)
        self._matrices = _step_matrices(self.omega_n, self.damping, self.omega, step)

    def moments(self, psd_on_grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """λ0 (m²), λ1 (m²/s), λ2 (m²/s²) of the relative displacement, each ``(P, n_times)``."""
        c = self._weights * np.asarray(psd_on_grid, dtype=float)  # (W,)
        A, Ra, Rb = self._matrices
        ge = self._ge
        # the load of step k: e^{iω·t_k}·(ge_k·Ra + (ge_{k+1} − ge_k)·Rb), as (W, n_steps) per state
        phase = np.exp(1j * np.outer(self.omega, self.time[:-1]))
        level, slope = ge[:-1], np.diff(ge)
        shape = (self.periods.size, self.time.size)
        l0, l1, l2 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        for p in range(self.periods.size):
            # the oscillator's two modes decouple the recursion z_{k+1} = A·z_k + load_k into two
            # first-order filters along time, run in C by lfilter
            eigenvalues, vectors = np.linalg.eig(A[p])
            to_modes = np.linalg.inv(vectors)
            load = [phase * (level * Ra[p, :, i, None] + slope * Rb[p, :, i, None]) for i in (0, 1)]
            modes = [lfilter([1.0], [1.0, -eigenvalues[m]],
                             to_modes[m, 0] * load[0] + to_modes[m, 1] * load[1], axis=1)
                     for m in (0, 1)]
            y = vectors[0, 0] * modes[0] + vectors[0, 1] * modes[1]  # (W, n_steps): y at t_1 … t_n
            v = vectors[1, 0] * modes[0] + vectors[1, 1] * modes[1]
            l0[p, 1:] = c @ (y.real**2 + y.imag**2)
            l2[p, 1:] = c @ (v.real**2 + v.imag**2)
            l1[p, 1:] = c @ (y.real * v.imag - y.imag * v.real)
        return l0, l1, l2

    def expected_peak(self, psd_on_grid) -> np.ndarray:
        """E[max_t |u(t)|] (m) per oscillator, by the non-stationary first passage (module notes)."""
        return self.peak_of_moments(*self.moments(psd_on_grid))

    def peak_of_moments(self, l0, l1, l2) -> np.ndarray:
        """E[max_t |u(t)|] (m) per oscillator from its moments ``(P, n_times)`` on :attr:`time`."""
        sigma_max = np.sqrt(l0.max(axis=1))  # (P,)
        live = l0 > 1e-12 * l0.max(axis=1, keepdims=True)
        safe = np.where(live, l0, 1.0)
        nu = np.where(live, np.sqrt(np.maximum(l2, 0.0) / safe), 0.0) / (2.0 * math.pi)
        q = np.sqrt(np.clip(1.0 - l1 * l1 / (safe * np.where(live, l2, 1.0)), 0.0, 1.0))
        q_e = np.where(live, q, 0.0) ** VANMARCKE_BANDWIDTH_EXPONENT
        # x = r/σ(t) at every level r (in units of σ_max) and time: (P, R, T)
        x = _LEVELS[None, 1:, None] * (sigma_max[:, None] / np.sqrt(safe))[:, None, :]
        with np.errstate(over="ignore", under="ignore"):
            hazard = (2.0 * nu[:, None, :] * np.exp(-0.5 * x * x)
                      * -np.expm1(-math.sqrt(0.5 * math.pi) * q_e[:, None, :] * x) / -np.expm1(-0.5 * x * x))
        exceed = -np.expm1(-np.trapezoid(hazard, self.time, axis=2))  # (P, R): 1 − P(max|u| ≤ r)
        exceed = np.concatenate([np.ones((self.periods.size, 1)), exceed], axis=1)
        return np.trapezoid(exceed, _LEVELS, axis=1) * sigma_max

    def pseudo_acceleration(self, psd_on_grid) -> np.ndarray:
        """Sa = ω_n²·E[max|u|] (m/s²) per oscillator for the PSD sampled on :attr:`omega`."""
        return self.omega_n**2 * self.expected_peak(psd_on_grid)
