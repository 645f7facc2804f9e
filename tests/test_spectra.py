"""Spectral models and conventions: closed forms, independent implementations, bad input."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from tbsym.errors import InputError
from tbsym.solve.excitation.spectra import (
    DEFAULT_TRACK_BAND,
    GERMAN_HIGH,
    GERMAN_LOW,
    TRACK_SPECTRA,
    CloughPenzien,
    cell_integrals,
    one_sided_to_two_sided,
    per_hertz_to_per_radian,
    per_radian_to_per_hertz,
    track_spectrum,
    two_sided_to_one_sided,
)
from tbsym.validation import check_band, check_keys, check_number

# ---------------------------------------------------------------------------------------
# Conventions
# ---------------------------------------------------------------------------------------


def test_welch_of_white_noise_converts_to_two_sided_density_per_radian():
    """Discrete white noise of variance σ² at step dt has two-sided PSD σ²·dt/(2π) per rad/s."""
    rng = np.random.default_rng(1)
    sigma, dt = 0.7, 0.01
    samples = rng.normal(0.0, sigma, size=(64, 4096))
    _, one_sided_per_hz = welch(samples, fs=1.0 / dt, nperseg=256, detrend=False)
    estimate = per_hertz_to_per_radian(one_sided_to_two_sided(one_sided_per_hz[:, 1:-1]))
    per_sample = estimate.mean(axis=1)  # independent estimates, one per record
    mean = per_sample.mean()
    standard_error = per_sample.std(ddof=1) / math.sqrt(per_sample.size)
    assert abs(mean - sigma**2 * dt / (2 * math.pi)) < 5 * standard_error


def test_conversions_are_inverse_pairs():
    values = np.array([0.0, 1.5, 3.25])
    np.testing.assert_allclose(two_sided_to_one_sided(one_sided_to_two_sided(values)), values)
    np.testing.assert_allclose(per_radian_to_per_hertz(per_hertz_to_per_radian(values)), values)


def test_cell_integrals_are_exact_for_polynomials_of_degree_15():
    edges = np.array([0.0, 0.3, 1.0, 2.5])
    values = cell_integrals(lambda x: np.stack([x**15, 3 * x**2], axis=-1), edges)
    exact = np.stack([np.diff(edges**16) / 16, np.diff(edges**3)], axis=-1)
    np.testing.assert_allclose(values, exact, rtol=1e-13)


# ---------------------------------------------------------------------------------------
# Kanai–Tajimi and Clough–Penzien
# ---------------------------------------------------------------------------------------

KT_CASES = [(3.64e-4, 17.95, 0.72), (1e-3, 10.0, 0.1), (2.0, 5.0, 1.0)]


@pytest.mark.parametrize("S0, omega_g, zeta_g", KT_CASES)
def test_kanai_tajimi_variance_closed_form(S0, omega_g, zeta_g):
    kt = CloughPenzien.kanai_tajimi(S0, omega_g, zeta_g)
    analytic = math.pi * S0 * omega_g * (1 + 4 * zeta_g**2) / (2 * zeta_g)
    assert kt.stationary_variance() == pytest.approx(analytic, rel=1e-10)  # Lyapunov route
    assert kt.variance((0.0, math.inf)) == pytest.approx(analytic, rel=1e-8)  # quadrature of Eq. 43
    assert kt.variance() == pytest.approx(analytic, rel=1e-10)


@pytest.mark.parametrize("S0, omega_g, zeta_g", KT_CASES)
def test_kanai_tajimi_point_values(S0, omega_g, zeta_g):
    kt = CloughPenzien.kanai_tajimi(S0, omega_g, zeta_g)
    assert kt.psd(0.0) == pytest.approx(S0)
    assert kt.psd(omega_g) == pytest.approx(S0 * (1 + 4 * zeta_g**2) / (4 * zeta_g**2))
    w = np.linspace(0.1, 100, 50)
    np.testing.assert_allclose(kt.psd(-w), kt.psd(w))


PAPER_LATERAL = CloughPenzien(3.64e-4, 17.95, 0.72, 1.795, 0.72)


@pytest.mark.parametrize(
    "spectrum",
    [PAPER_LATERAL, CloughPenzien(1e-3, 12.0, 0.3, 2.4, 0.6), CloughPenzien(1e-3, 12.0, 0.3, 6.0, 0.05)],
)
@pytest.mark.parametrize("quantity, power", [("acceleration", 0), ("velocity", -2), ("displacement", -4)])
def test_clough_penzien_state_space_variance_matches_quadrature_of_eq43(spectrum, quantity, power):
    """Two independent routes: Lyapunov equation of the filter chain, and quadrature of the formula."""
    by_quadrature = 2 * quad(
        lambda w: float(spectrum.psd(w)) * w**power, 0, math.inf, limit=800, epsabs=0, epsrel=1e-11
    )[0]
    assert spectrum.stationary_variance(quantity) == pytest.approx(by_quadrature, rel=1e-7)


def test_clough_penzien_asymptotes():
    cp = CloughPenzien(2e-3, 15.0, 0.6, 3.0, 0.4)
    small = 1e-3
    assert cp.psd(small) / small**4 == pytest.approx(cp.S0 / cp.omega_f**4, rel=1e-5)
    large = 1e5
    assert cp.psd(large) * large**2 == pytest.approx(cp.S0 * 4 * cp.zeta_g**2 * cp.omega_g**2, rel=1e-5)


def test_band_variance_agrees_between_adaptive_and_gauss_quadrature():
    band = (1.0, 80.0)
    edges = np.linspace(*band, 301)
    by_cells = 2 * cell_integrals(PAPER_LATERAL.psd, edges).sum()
    assert PAPER_LATERAL.variance(band) == pytest.approx(by_cells, rel=1e-10)
    assert PAPER_LATERAL.variance(band, "displacement") == pytest.approx(
        2 * cell_integrals(lambda w: PAPER_LATERAL.psd(w) / w**4, edges).sum(), rel=1e-9
    )


def test_kanai_tajimi_has_no_finite_displacement_variance():
    with pytest.raises(InputError, match="Kanai"):
        CloughPenzien.kanai_tajimi(1e-3, 10.0, 0.5).stationary_variance("displacement")


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(S0=0.0), "S0"),
        (dict(S0=-1e-4), "S0"),
        (dict(zeta_g=0.0), "zeta_g"),
        (dict(zeta_g=1.2), "zeta_g"),
        (dict(zeta_f=-0.1), "zeta_f"),
        (dict(omega_f=17.95), "omega_f"),
        (dict(omega_f=20.0), "omega_f"),
        (dict(omega_g=-1.0), "omega_g"),
        (dict(S0=float("nan")), "S0"),
        (dict(S0="big"), "S0"),
    ],
)
def test_clough_penzien_bad_input_names_the_field(kwargs, field):
    args = dict(S0=3.64e-4, omega_g=17.95, zeta_g=0.72, omega_f=1.795, zeta_f=0.72) | kwargs
    with pytest.raises(InputError) as error:
        CloughPenzien(**args)
    message = str(error.value)
    assert message.startswith(f"{field} = ") and "expected" in message and "\n" not in message


def test_clough_penzien_from_dict():
    cp = CloughPenzien.from_dict({"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5, "omega_f": 1.0})
    assert (cp.zeta_f, cp.omega_f) == (0.5, 1.0)
    with pytest.raises(InputError, match=r"^lateral\.zeta: unknown key; allowed S0, omega_g"):
        CloughPenzien.from_dict({"S0": 1e-3, "omega_g": 10.0, "zeta": 0.5}, "lateral")
    with pytest.raises(InputError, match=r"^zeta_g: missing key"):
        CloughPenzien.from_dict({"S0": 1e-3, "omega_g": 10.0})
    with pytest.raises(InputError, match=r"^lateral\.omega_f = 12.0: expected a number in \[0, 10\)"):
        CloughPenzien.from_dict({"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5, "omega_f": 12.0}, "lateral")


# ---------------------------------------------------------------------------------------
# Track spectra
# ---------------------------------------------------------------------------------------


def _partial_fraction_integral(m, poles, low, high):
    """∫_low^high Ω^{2m}/Π_j(Ω² + p_j²) dΩ for distinct p_j and m < len(poles), in closed form."""
    total = 0.0
    for j, p in enumerate(poles):
        coefficient = (-(p**2)) ** m / math.prod(q**2 - p**2 for k, q in enumerate(poles) if k != j)
        total += coefficient * (math.atan(high / p) - math.atan(low / p)) / p
    return total


@pytest.mark.parametrize("spectrum", [GERMAN_HIGH, GERMAN_LOW])
@pytest.mark.parametrize("derivative", [0, 1])
def test_german_band_integrals_match_partial_fractions(spectrum, derivative):
    low, high = DEFAULT_TRACK_BAND
    c, r, s = spectrum.Omega_c, spectrum.Omega_r, spectrum.Omega_s
    expected = np.array(
        [
            spectrum.A_a * c**2 * _partial_fraction_integral(derivative, (r, c), low, high),
            spectrum.A_v / spectrum.b**2 * c**2 * _partial_fraction_integral(derivative + 1, (r, c, s), low, high),
            spectrum.A_v * c**2 * _partial_fraction_integral(derivative, (r, c), low, high),
        ]
    )
    edges = np.linspace(low, high, 2001)
    integrand = lambda o: spectrum.one_sided(o) * (o**2)[:, None] ** derivative  # noqa: E731
    np.testing.assert_allclose(cell_integrals(integrand, edges).sum(axis=0), expected, rtol=1e-10)


def test_german_two_sided_is_half_the_published_one_sided_and_even():
    omega = np.linspace(0.05, 3.0, 40)
    np.testing.assert_allclose(GERMAN_HIGH.psd(omega), 0.5 * GERMAN_HIGH.one_sided(omega))
    np.testing.assert_allclose(GERMAN_HIGH.psd(-omega), GERMAN_HIGH.psd(omega))


def test_german_constants_are_those_of_the_model_sheet():
    assert (GERMAN_HIGH.A_a, GERMAN_HIGH.A_v) == (6.125e-7, 1.080e-6)
    assert (GERMAN_LOW.A_a, GERMAN_LOW.A_v) == (2.119e-7, 4.032e-7)
    cut_offs = (GERMAN_HIGH.Omega_c, GERMAN_HIGH.Omega_r, GERMAN_HIGH.Omega_s, GERMAN_HIGH.b)
    assert cut_offs == (0.8246, 0.0206, 0.4380, 0.75)
    assert DEFAULT_TRACK_BAND == pytest.approx((0.02 * math.pi, 0.8 * math.pi))


def test_track_spectrum_registry():
    assert track_spectrum("german_high") is GERMAN_HIGH
    assert set(TRACK_SPECTRA) >= {"german_high", "german_low"}
    with pytest.raises(InputError, match=r"^kind = 'fra_6': expected one of german_high, german_low"):
        track_spectrum("fra_6")


# ---------------------------------------------------------------------------------------
# Parameter checks
# ---------------------------------------------------------------------------------------


def test_check_number_and_band_messages():
    assert check_number("ve", "inf", "earthquake", minimum=0, include_minimum=False, allow_infinite=True) == math.inf
    with pytest.raises(InputError, match=r"^earthquake: ve = 0.0: expected a number > 0 or inf$"):
        check_number("ve", 0.0, "earthquake", minimum=0, include_minimum=False, allow_infinite=True)
    with pytest.raises(InputError, match=r"coherence = 1.5: expected a number in \[-1, 1\]"):
        check_number("coherence", 1.5, minimum=-1, maximum=1)
    with pytest.raises(InputError, match="x = True"):
        check_number("x", True)
    with pytest.raises(InputError, match="x = '3'"):
        check_number("x", "3")
    assert check_band([1, 80]) == (1.0, 80.0)
    for bad in ([80, 1], [5, 5], [1], [-1, 2], [1, math.inf], "1,80"):
        with pytest.raises(InputError, match=r"^band = .*: expected \[low, high\] with 0 <= low < high"):
            check_band(bad)
    with pytest.raises(InputError, match=r"^case\.b: unknown key; allowed a$"):
        check_keys({"a": 1, "b": 2}, ("a",), "case")
    with pytest.raises(InputError, match=r"^case\.b: unknown key; allowed a; case\.c: unknown key; allowed a$"):
        check_keys({"a": 1, "b": 2, "c": 3}, ("a",), "case")
    with pytest.raises(InputError, match=r"^case = 3: expected a table$"):
        check_keys(3, ("a",), "case")
    with pytest.raises(InputError, match=r"^S0 = 0: expected a finite number > 0$"):
        check_number("S0", 0, minimum=0, include_minimum=False)
    with pytest.raises(InputError, match=r"^c = -1: expected a finite number >= 0$"):
        check_number("c", -1, minimum=0)
