"""Spectrum-compatible PSDs, their samples, the SDOF response spectrum, peak factors, the Clough–Penzien fit.

Acceptance (issue 18, items 2 and 3): the spectrum implied by the PSD within 5 % of the target
over 0.1-4 s (EC8 Type 1 ground C, a_g = 0.15 g, 5 %, 10 s; GB 50011 8 degrees fortification);
the mean 5 % spectrum of 200 seeded samples within 10 % over 0.1-4 s for both (and, slow, of
1000 samples within 10 %, where the stationary theory leaves GB 50011 11 % above
at 4 s); a Clough–Penzien fit recovering known parameters and meeting the EC8
target within 15 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from tbsym.errors import InputError
from tbsym.solve.excitation.design_spectra import GRAVITY, eurocode8, gb50011, tabulated
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.modulation import Modulation, Unmodulated
from tbsym.solve.excitation.peak_factors import (
    der_kiureghian_peak_factor,
    vanmarcke_equivalent_damping,
    vanmarcke_peak_factor,
)
from tbsym.solve.excitation.psd_fit import fit_clough_penzien, fit_clough_penzien_to_record
from tbsym.solve.excitation.sdof_response import response_spectrum, strong_motion_duration
from tbsym.solve.excitation.spectra import CloughPenzien
from tbsym.solve.excitation.spectrum_compatible import implied_spectrum, spectrum_compatible_psd

DURATION = 10.0
CHECK_PERIODS = np.geomspace(0.1, 4.0, 30)
PAPER_LATERAL = CloughPenzien(3.64e-4, 17.95, 0.72, 1.795, 0.72)  # Sect. 6, filter ratio 0.1


@pytest.fixture(scope="module")
def ec8():
    target = eurocode8(0.15 * GRAVITY, "C", 1)
    return target, spectrum_compatible_psd(target, DURATION)


@pytest.fixture(scope="module")
def gb():
    target = gb50011(site_class="II", group=2, intensity=8, level="fortification")
    return target, spectrum_compatible_psd(target, DURATION)


def one_line(error) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


# ------------------------------------------------------------------------------------------
# Peak factors: pyRVT 0.8.1's numbers, and the quadrature
# ------------------------------------------------------------------------------------------

# (m0, m1, m2, duration s, pyRVT Vanmarcke1975, pyRVT DerKiureghian1985), computed with pyRVT 0.8.1
# for oscillators under white noise: (fn Hz, zeta) = (0.25, 0.05), (1, 0.05), (5, 0.05), (10, 0.02), (2, 0.2)
PYRVT = [
    (2005.493849460321, 3061.3661791524437, 4959.41835329427, 10.0, 1.804941924483621, 1.757894429813377),
    (31.395919872816688, 191.34247074251965, 1238.6714850302565, 10.0, 2.344187829582594, 2.3987847002949696),
    (0.2512900145053173, 7.651285001474886, 246.46050737945728, 10.0, 2.9584633223110024, 2.9803783452756765),
    (0.07853221578927419, 4.8703228765454645, 308.439980890868, 5.0, 2.7876881186457387, 2.830320190580808),
    (0.9804923423056722, 10.974774965303085, 153.45069346118015, 20.0, 3.0418508301618146, 3.0636181463768293),
]


def test_peak_factors_agree_with_pyrvt():
    m0, m1, m2, duration, vanmarcke, der_kiureghian = (np.array(c) for c in zip(*PYRVT))
    # pyRVT's Vanmarcke1975 starts stationary: P0 = 1 − exp(−r²/2)
    np.testing.assert_allclose(vanmarcke_peak_factor(m0, m1, m2, duration, start="stationary"), vanmarcke,
                               rtol=1e-12)
    np.testing.assert_allclose(der_kiureghian_peak_factor(m0, m1, m2, duration), der_kiureghian, rtol=1e-12)
    # from rest the process cannot start above a level: a smaller expected peak
    assert np.all(vanmarcke_peak_factor(m0, m1, m2, duration) < vanmarcke)


@pytest.mark.parametrize("crossings, q", [(2.0, 0.2), (20.0, 0.3), (500.0, 0.9), (5e3, 0.05)])
def test_vanmarcke_quadrature_matches_adaptive_integration(crossings, q):
    # moments giving N_z = crossings over 1 s and bandwidth q: λ0 = 1, λ2 = (π N_z)², λ1² = (1 − q²)·λ2
    l2 = (math.pi * crossings) ** 2
    l1 = math.sqrt((1.0 - q * q) * l2)

    def exceed(r):
        inside = math.exp(-0.5 * r * r)
        hazard = crossings * inside * (1 - math.exp(-math.sqrt(math.pi / 2) * q**1.2 * r)) / (1 - inside)
        return 1.0 - math.exp(-hazard)

    expected = quad(exceed, 1e-12, 12.0, limit=400)[0]
    assert vanmarcke_peak_factor(1.0, l1, l2, 1.0) == pytest.approx(expected, rel=1e-6)


def test_equivalent_damping():
    assert vanmarcke_equivalent_damping(0.05, 2 * math.pi / 4.0, 10.0) == pytest.approx(
        0.05 / (1 - math.exp(-2 * 0.05 * 2 * math.pi / 4.0 * 10.0)))
    assert vanmarcke_equivalent_damping(0.05, 100.0, 100.0) == pytest.approx(0.05)


# ------------------------------------------------------------------------------------------
# The SDOF response spectrum (Nigam–Jennings) against closed forms and pyRotd
# ------------------------------------------------------------------------------------------


def test_step_response_closed_forms():
    dt = 0.01
    a0 = 2.0
    step = np.full(2001, a0)  # a constant acceleration from t = 0, oscillators at rest
    periods = np.array([0.3, 1.0, 3.0])
    # undamped: u = −(a0/ω²)(1 − cos ωt), peak 2a0/ω², Sa = 2·a0; the peak at t = T/2 is a sample for T = 1 s
    assert response_spectrum(step, dt, [1.0], 0.0)[0] == pytest.approx(2 * a0, rel=1e-12)
    np.testing.assert_allclose(response_spectrum(step, dt, periods, 0.0), 2 * a0, rtol=1e-3)
    # damped: overshoot 1 + exp(−ζπ/sqrt(1 − ζ²)) at t = π/ω_d (between samples: within the 0.3 % bound)
    zeta = 0.05
    np.testing.assert_allclose(response_spectrum(step, dt, periods, zeta),
                               a0 * (1 + math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))), rtol=2e-4)


def test_harmonic_response_matches_the_exact_solution():
    zeta, period, forcing = 0.05, 0.8, 2 * math.pi / 1.1  # oscillator 0.8 s, load at 1.1 s period
    omega = 2 * math.pi / period
    wd = omega * math.sqrt(1 - zeta**2)
    dt = 0.002
    t = np.arange(0.0, 12.0, dt)
    amplitude = 1.5
    record = amplitude * np.sin(forcing * t)
    # exact: u = particular + homogeneous with u(0) = u̇(0) = 0 for ü + 2ζωu̇ + ω²u = −A sin Ωt
    fine = np.arange(0.0, t[-1], 1e-4)
    denominator = (omega**2 - forcing**2) ** 2 + (2 * zeta * omega * forcing) ** 2
    c_sin = -amplitude * (omega**2 - forcing**2) / denominator
    c_cos = amplitude * 2 * zeta * omega * forcing / denominator
    particular = c_sin * np.sin(forcing * fine) + c_cos * np.cos(forcing * fine)
    u0, v0 = -c_cos, -c_sin * forcing  # cancel the particular solution's initial state
    homogeneous = np.exp(-zeta * omega * fine) * (
        u0 * np.cos(wd * fine) + (v0 + zeta * omega * u0) / wd * np.sin(wd * fine))
    exact = omega**2 * np.max(np.abs(particular + homogeneous))
    assert response_spectrum(record, dt, [period], zeta)[0] == pytest.approx(exact, rel=1e-3)


def test_many_records_substeps_and_shapes():
    rng = np.random.default_rng(0)
    records = rng.standard_normal((3, 200))
    periods = [0.05, 0.5, 2.0]
    coarse = response_spectrum(records, 0.02, periods, 0.05)  # 40 points per 0.05 s: 16 substeps of 0.02 s
    assert coarse.shape == (3, 3)
    np.testing.assert_array_equal(coarse[1], response_spectrum(records[1], 0.02, periods, 0.05))
    # refining the step by hand (the load linear between samples) gives the same peaks
    fine_t = np.arange(199 * 16 + 1) * (0.02 / 16)
    refined = np.interp(fine_t, np.arange(200) * 0.02, records[0])
    np.testing.assert_allclose(coarse[0], response_spectrum(refined, 0.02 / 16, periods, 0.05), rtol=1e-9)


def test_response_spectrum_agrees_with_pyrotd():
    dt = 0.005
    t = np.arange(0.0, 40.0 + dt / 2, dt)
    # a chirp 0.2 + 0.2t Hz under a rising and decaying envelope, negligible after 20 s
    record = 3.0 * np.sin(2 * np.pi * (0.2 + 0.1 * t) * t) * (t / 4) ** 2 * np.exp(-t / 2)
    periods = np.array([0.1, 0.2, 0.5, 1.0, 2.0, 4.0])
    # pyRotd 0.6.1, calc_spec_accels(dt, record zero-padded to 80 s, 1/periods, 0.05) (frequency domain)
    pyrotd = [0.40926899, 0.42245388, 1.16869135, 2.03080764, 0.6855077, 0.12358613]
    np.testing.assert_allclose(response_spectrum(record, dt, periods, 0.05), pyrotd, rtol=1.5e-3)


def test_strong_motion_duration():
    dt = 0.01
    t = np.arange(0, 20.0 + dt / 2, dt)
    steady = np.sin(2 * np.pi * 5.0 * t)  # Arias intensity grows linearly: 5 %…95 % is 90 % of the record
    assert strong_motion_duration(steady, dt) == pytest.approx(0.9 * 20.0, rel=2e-3)
    burst = np.where((t >= 5.0) & (t <= 7.0), steady, 0.0)
    assert strong_motion_duration(burst, dt) == pytest.approx(0.9 * 2.0, rel=1e-2)
    with pytest.raises(InputError, match="zero everywhere") as error:
        strong_motion_duration(np.zeros(10), dt)
    one_line(error)


# ------------------------------------------------------------------------------------------
# Spectrum-compatible PSD
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["ec8", "gb"])
def test_implied_spectrum_matches_the_target(case, request):
    target, psd = request.getfixturevalue(case)
    assert psd.relative_error((0.1, 4.0)) <= 0.01  # the iteration's tolerance, at the matched periods
    assert psd.periods[0] <= 0.1 and psd.periods[-1] >= 4.0 - 1e-9
    # and between them, recomputed from the PSD alone: within 5 % over 0.1-4 s
    implied = psd.implied_spectrum(CHECK_PERIODS)
    assert np.max(np.abs(implied / target(CHECK_PERIODS) - 1)) < 0.05
    # the PSD is two-sided: the variance is 2∫G dω, and zero outside its nodes
    assert psd.variance() == pytest.approx(2 * np.trapezoid(psd.psd(psd.omega), psd.omega), rel=1e-3)
    assert psd.psd([0.5, 81.0]).tolist() == [0.0, 0.0] and psd.psd(-20.0) == psd.psd(20.0)
    assert psd.unverified == target.unverified and psd.target_label == target.label


def sampled_mean_spectrum(psd, n_samples):
    t, a = psd.samples(n_samples, seed=1)
    spectra = response_spectrum(a, t[1] - t[0], CHECK_PERIODS, psd.damping)
    return spectra.mean(axis=0), spectra.std(axis=0, ddof=1) / math.sqrt(n_samples)


@pytest.mark.parametrize("case", ["ec8", "gb"])
def test_mean_spectrum_of_200_samples(case, request):
    target, psd = request.getfixturevalue(case)
    mean, _ = sampled_mean_spectrum(psd, 200)
    assert np.max(np.abs(mean / target(CHECK_PERIODS) - 1)) < 0.10


@pytest.mark.slow
@pytest.mark.parametrize("case", ["ec8", "gb"])
def test_1000_samples_meet_the_target_within_10_percent(case, request):
    # 1000 samples put the standard error of the mean below 1.5 %: what is left is the theory's
    # bias (seed 1: EC8 7.8 % below at 3.5 s, GB 50011 5.2 % above at 4 s). The stationary theory
    # puts GB 50011's long-period oscillators 11 % above: too few cycles for its build-up and peak.
    target, psd = request.getfixturevalue(case)
    mean, standard_error = sampled_mean_spectrum(psd, 1000)
    assert np.all(standard_error / mean < 0.015)
    assert np.max(np.abs(mean / target(CHECK_PERIODS) - 1)) < 0.10
    if case == "gb":
        stationary = spectrum_compatible_psd(target, DURATION, theory="stationary")
        stationary_mean, _ = sampled_mean_spectrum(stationary, 1000)
        assert stationary_mean[-1] / target(CHECK_PERIODS[-1]) - 1 > 0.10
        assert abs(mean[-1] / target(CHECK_PERIODS[-1]) - 1) < 0.07


def test_the_match_follows_the_case_modulation(ec8):
    # matched for the paper's Eq. (8) envelope (6.2 s strong phase and a decay), the PSD is
    # stronger than for a 10 s window, and the spectrum it implies under that envelope meets the target
    target, window = ec8
    eq8 = spectrum_compatible_psd(target, 6.2, modulation=Modulation(0.8, 7.0, 0.35))
    assert eq8.relative_error() <= 0.05 and eq8.variance() > window.variance()
    implied = eq8.implied_spectrum(CHECK_PERIODS)
    assert np.max(np.abs(implied / target(CHECK_PERIODS) - 1)) < 0.05
    t, a = eq8.samples(2, seed=2)
    assert t[-1] > 7.0 + math.log(100) / 0.35  # the samples take the matched modulation


def test_samples_are_reproducible_one_by_one_and_have_the_psd_variance(ec8):
    _, psd = ec8
    t, batch = psd.samples(3, seed=7)
    _, third = psd.samples(1, seed=7, first_sample=2)
    np.testing.assert_array_equal(batch[2], third[0])
    assert t[-1] == pytest.approx(DURATION + 2 * math.pi / psd.band[0], abs=0.005)
    assert np.all(batch[:, t > DURATION + 1e-9] == 0.0)  # stationary over the duration, then quiet
    _, stationary = psd.samples(20, seed=3, modulation=Unmodulated(), record_length=60.0)
    assert np.var(stationary) == pytest.approx(psd.variance(), rel=0.1)
    _, modulated = psd.samples(2, seed=3, modulation=psd.eq8_modulation())
    assert modulated.shape[1] > batch.shape[1]  # runs on until the Eq. (8) envelope is below 1 %


def test_der_kiureghian_peak_factor_option(ec8):
    target, _ = ec8
    psd = spectrum_compatible_psd(target, DURATION, peak_factor="der_kiureghian")
    assert psd.relative_error() <= 0.01 and psd.peak_factor == "der_kiureghian"


@pytest.mark.parametrize("call, pattern", [
    (lambda t: spectrum_compatible_psd(t, 0.0), r"duration = 0\.0: expected a finite number > 0"),
    (lambda t: spectrum_compatible_psd(t, -5.0), r"duration = -5\.0: expected a finite number > 0"),
    (lambda t: spectrum_compatible_psd(t, 10.0, damping=0.02),
     r"damping = 0\.02: expected the target spectrum's damping 0\.05"),
    (lambda t: spectrum_compatible_psd("EC8", 10.0), r"target = 'EC8': expected a DesignSpectrum"),
    (lambda t: spectrum_compatible_psd(t, 10.0, peak_factor="rice"),
     r"peak_factor = 'rice': expected one of vanmarcke, der_kiureghian"),
    (lambda t: spectrum_compatible_psd(t, 10.0, omega=[5.0, 3.0, 9.0]), r"omega: 3 nodes: expected at least 3 increasing"),
    (lambda t: implied_spectrum(PAPER_LATERAL.psd, [1.0, 0.5], 0.05, 10.0),
     r"periods\[1\] = 0\.5: expected periods strictly increasing"),
    (lambda t: spectrum_compatible_psd(t, 10.0, theory="exact"),
     r"theory = 'exact': expected one of modulated, stationary"),
    (lambda t: spectrum_compatible_psd(t, 10.0, modulation=Modulation(0.8, math.inf, 0.35)),
     r"modulation = .*: expected an Eq\. \(8\) modulation with a finite tc"),
])
def test_bad_input(call, pattern, ec8):
    target, _ = ec8
    with pytest.raises(InputError, match=pattern) as error:
        call(target)
    one_line(error)


def test_a_target_no_psd_can_meet_names_the_period():
    # a flat spectrum with a notch to 5 % of its level around 0.5 s, narrower than a 5 % oscillator's bandwidth
    periods = [0.1, 0.49, 0.5, 0.51, 4.0]
    notched = tabulated(periods, [4.0, 4.0, 0.2, 4.0, 4.0], interpolation="linear")
    pattern = r"target at T = 0\.(49|50|51)\d* s = .* expected a spectrum a PSD on"
    with pytest.raises(InputError, match=pattern) as error:
        spectrum_compatible_psd(notched, DURATION, max_iterations=30)
    message = one_line(error)
    assert "% off" in message


# ------------------------------------------------------------------------------------------
# Clough–Penzien fit
# ------------------------------------------------------------------------------------------


def test_fit_recovers_a_known_clough_penzien():
    periods = np.geomspace(0.1, 4.0, 40)
    known = implied_spectrum(PAPER_LATERAL.psd, periods, 0.05, DURATION)
    fit = fit_clough_penzien(tabulated(periods, known), DURATION)
    for name in ("S0", "omega_g", "zeta_g", "omega_f", "zeta_f"):
        assert getattr(fit.spectrum, name) == pytest.approx(getattr(PAPER_LATERAL, name), rel=0.02), name
    assert fit.relative_error() < 1e-3
    stored = fit.to_dict()
    assert stored["S0"] == {"value": fit.spectrum.S0, "unit": "m^2/s^3"} and stored["duration_s"] == DURATION
    # a parameter held fixed stays at its value
    held = fit_clough_penzien(tabulated(periods, known), DURATION, fixed={"zeta_f": 0.72})
    assert held.spectrum.zeta_f == 0.72 and held.spectrum.omega_g == pytest.approx(17.95, rel=0.02)
    held = fit_clough_penzien(tabulated(periods, known), DURATION, fixed={"omega_f": 1.795, "zeta_g": 0.72})
    assert held.spectrum.omega_f == 1.795 and held.spectrum.zeta_g == 0.72
    assert held.spectrum.omega_g == pytest.approx(17.95, rel=0.02)
    with pytest.raises(InputError, match=r"fixed\.omega_f = 5\.0: expected at most 0\.95·omega_g = 3\.8") as error:
        fit_clough_penzien(tabulated(periods, known), DURATION, fixed={"omega_f": 5.0, "omega_g": 4.0})
    one_line(error)
    with pytest.raises(InputError, match=r"fixed = \{'S0': 1\.0\}: expected keys among omega_g") as error:
        fit_clough_penzien(tabulated(periods, known), DURATION, fixed={"S0": 1.0})
    one_line(error)


def test_fit_to_the_ec8_target():
    target = eurocode8(0.15 * GRAVITY, "C", 1)
    fit = fit_clough_penzien(target, DURATION)
    assert fit.relative_error() < 0.15  # achieved: 8.4 % over 0.1-4 s
    assert fit.periods[0] == pytest.approx(0.1) and fit.periods[-1] == pytest.approx(4.0)
    assert fit.unverified == target.unverified


def test_fit_to_recorded_motions():
    # 40 "records": stationary 10 s samples of the paper's lateral PSD, then 6 s of quiet
    motion = GroundMotion(PAPER_LATERAL, PAPER_LATERAL, coherence=0.0, modulation=Unmodulated())
    dt = 0.005
    t = np.arange(0.0, 16.0, dt)
    records = motion.stationary_series(40, seed=3).interpolate(t)[0][0::2]  # the lateral rows
    records[:, t > DURATION] = 0.0
    fit = fit_clough_penzien_to_record(records, dt, duration=DURATION)
    assert fit.spectrum.omega_g == pytest.approx(PAPER_LATERAL.omega_g, rel=0.15)
    assert fit.spectrum.zeta_g == pytest.approx(PAPER_LATERAL.zeta_g, rel=0.15)
    band = (1.0, 80.0)
    assert fit.spectrum.variance(band) == pytest.approx(PAPER_LATERAL.variance(band), rel=0.25)
    assert fit.relative_error() < 0.10 and fit.target_label.startswith("mean of 40 recorded motions")
    # by default the duration is the records' 5-95 % Arias duration
    single = fit_clough_penzien_to_record(records[0], dt)
    assert single.duration == pytest.approx(strong_motion_duration(records[0], dt))
