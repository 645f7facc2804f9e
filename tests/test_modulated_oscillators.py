"""Issue 18 item 2: the response spectrum of a modulated random ground motion, step by step.

The pseudo responses, the evolutionary moments and the first-passage peak of
tbsym/solve/excitation/modulated_oscillators.py against closed forms: the transient variance of an
oscillator from rest under white noise (Caughey & Stumpf 1961), its stationary moments, and the
stationary first-passage peak factor the same hazard gives for a long record.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbsym.solve.excitation.modulated_oscillators import ModulatedOscillatorBank
from tbsym.solve.excitation.peak_factors import vanmarcke_peak_factor
from tbsym.solve.excitation.spectrum_compatible import StrongPhaseWindow

S0 = 0.01  # two-sided white-noise density, m²/s³
ZETA = 0.05
# oscillators well inside a wide band, so that the band's ends cut off < 0.1 % of the variance
PERIODS = np.array([0.3, 0.6, 1.0])
BAND = (0.05, 400.0)


def white(omega):
    return np.full_like(np.asarray(omega, dtype=float), S0)


def caughey_stumpf_variance(t, omega_n, zeta):
    """σ²(t) (m²) of an oscillator from rest under two-sided white noise S0 switched on at t = 0."""
    stationary = math.pi * S0 / (2.0 * zeta * omega_n**3)
    wd = omega_n * math.sqrt(1.0 - zeta**2)
    a = zeta * omega_n
    return stationary * (1.0 - np.exp(-2.0 * a * t) / wd**2
                         * (wd**2 + 2.0 * a**2 * np.sin(wd * t) ** 2 + a * wd * np.sin(2.0 * wd * t)))


@pytest.fixture(scope="module")
def long_record():
    bank = ModulatedOscillatorBank(PERIODS, ZETA, StrongPhaseWindow(60.0), 60.0, BAND)
    return bank, bank.moments(white(bank.omega))


def test_the_variance_builds_up_as_caughey_and_stumpf_say(long_record):
    bank, (l0, _, _) = long_record
    for p, period in enumerate(PERIODS):
        omega_n = 2.0 * math.pi / period
        exact = caughey_stumpf_variance(bank.time, omega_n, ZETA)
        # the quadrature over the band is the only approximation: within 1 % of the stationary variance
        assert np.max(np.abs(l0[p] - exact)) < 0.01 * exact[-1]


def test_late_moments_are_the_stationary_ones(long_record):
    bank, (l0, l1, l2) = long_record
    late = bank.time > 50.0
    for p, period in enumerate(PERIODS):
        wn = 2.0 * math.pi / period
        # white noise: λ0 = πS0/(2ζω³), λ2 = πS0/(2ζω); λ1 from the same |H|² by adaptive quadrature
        from scipy.integrate import quad

        h2 = lambda w: 1.0 / ((wn * wn - w * w) ** 2 + (2 * ZETA * wn * w) ** 2)  # noqa: E731
        m1 = 2.0 * S0 * sum(quad(lambda w: w * h2(w), a, b, limit=400)[0]
                            for a, b in ((BAND[0], wn), (wn, BAND[1])))
        np.testing.assert_allclose(l0[p, late].mean(), math.pi * S0 / (2 * ZETA * wn**3), rtol=0.01)
        np.testing.assert_allclose(l2[p, late].mean(), math.pi * S0 / (2 * ZETA * wn), rtol=0.01)
        np.testing.assert_allclose(l1[p, late].mean(), m1, rtol=0.01)


def test_a_long_record_peaks_as_the_stationary_first_passage_from_rest():
    # 100 s of white noise: the build-up is a few percent of the record, so the peak is Vanmarcke's
    # stationary one from rest (with the late moments) within 2 %
    duration = 100.0
    bank = ModulatedOscillatorBank(PERIODS[1:], ZETA, StrongPhaseWindow(duration), duration, (0.5, 150.0))
    moments = bank.moments(white(bank.omega))
    peaks = bank.peak_of_moments(*moments)
    late = [m[:, -1] for m in moments]
    stationary = vanmarcke_peak_factor(*late, duration, start="rest") * np.sqrt(late[0])
    np.testing.assert_allclose(peaks, stationary, rtol=0.02)
    assert np.all(peaks < stationary)  # the build-up from rest only lowers the peak


def test_steps_converge():
    # the step is exact for an envelope linear within it; halving it changes the peaks by < 0.2 %
    window = StrongPhaseWindow(8.0)
    coarse = ModulatedOscillatorBank(PERIODS, ZETA, window, 12.0, BAND, step=0.04)
    fine = ModulatedOscillatorBank(PERIODS, ZETA, window, 12.0, BAND, step=0.01)
    np.testing.assert_allclose(coarse.expected_peak(white(coarse.omega)), fine.expected_peak(white(fine.omega)),
                               rtol=0.002)


def test_nothing_before_the_shaking_and_free_vibration_after_it():
    # a record that starts at 5 s: the response is zero before it; after a 5 s window the
    # variance decays as exp(−2ζω_n·t) (free vibration, the envelope of the two modes)
    def delayed(t):
        t = np.asarray(t, dtype=float)
        return ((t >= 5.0) & (t <= 10.0)).astype(float)

    bank = ModulatedOscillatorBank(PERIODS[:1], ZETA, delayed, 30.0, BAND, step=0.02)
    l0, _, _ = bank.moments(white(bank.omega))
    assert np.all(l0[0, bank.time < 5.0 - 1e-9] == 0.0)
    wn = 2.0 * math.pi / PERIODS[0]
    after = (bank.time > 12.0) & (bank.time < 25.0)
    slope = np.polyfit(bank.time[after], np.log(l0[0, after]), 1)[0]
    assert slope == pytest.approx(-2.0 * ZETA * wn, rel=0.02)
