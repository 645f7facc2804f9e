"""Extreme values from time-dependent PSDs: spectral moments, Rice rates, Vanmarcke's first
passage, and the distribution of maxima against Monte Carlo on an SDOF oscillator.
"""

import math

import numpy as np
import pytest
from scipy.special import ndtr

from tbsym.errors import InputError
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import ConstantSystem, FactoredLoad, OutputMatrices
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.post.extremes import (
    SpectralMoments,
    exceedance_probability,
    expected_maximum,
    first_passage_rate,
    maximum_quantile,
    spectral_moment,
    upcrossing_rate,
)
from tbsym.solve.engine.frequency import refined_grid, uniform_grid
from tbsym.solve.methods.pem import pem_modulated
from tbsym.solve.excitation.spectra import CloughPenzien


def sdof_psd(omega, natural, zeta, S0=1.0):
    """Two-sided displacement PSD of ẍ + 2ζω_n ẋ + ω_n² x = w, w white of two-sided PSD S0."""
    return S0 / ((natural**2 - omega**2) ** 2 + (2.0 * zeta * natural * omega) ** 2)


# ---------------------------------------------------------------------------------------
# Spectral moments: closed forms of the SDOF response to white noise
# ---------------------------------------------------------------------------------------


def test_moments_of_the_sdof_white_noise_response_match_the_closed_forms():
    natural, zeta = 6.0, 0.05
    grid = refined_grid((0.0, 3.0e4), [natural], [zeta], n_base=20000, points_per_halfwidth=6)
    psd = sdof_psd(grid.omega, natural, zeta)[:, None] * np.ones(3)  # three equal "times"
    moments = SpectralMoments.from_psd(grid, psd[None], frequency_axis=1)
    lambda0 = math.pi / (2.0 * zeta * natural**3)
    lambda2 = math.pi / (2.0 * zeta * natural)
    root = math.sqrt(1.0 - zeta**2)
    lambda1 = lambda0 * natural / root * (1.0 - 2.0 / math.pi * math.atan(zeta / root))
    # the quadrature's own error (at the band's ends), 1.5e-6 here and falling as the grid is refined
    np.testing.assert_allclose(moments.lambda0, lambda0, rtol=3e-6)
    np.testing.assert_allclose(moments.lambda1, lambda1, rtol=3e-6)
    np.testing.assert_allclose(moments.lambda2, lambda2, rtol=2e-4)  # the ω⁻² tail beyond 3e4 rad/s
    q = math.sqrt(1.0 - lambda1**2 / (lambda0 * lambda2))
    np.testing.assert_allclose(moments.bandwidth, q, rtol=2e-3)
    assert q == pytest.approx(math.sqrt(4 * zeta / math.pi), rel=0.05)  # narrow band: q² ≈ 4ζ/π
    np.testing.assert_allclose(moments.zero_upcrossing_rate, natural / (2 * math.pi), rtol=1e-4)
    # from variances: same λ0, λ2; q = 1 without λ1
    plain = SpectralMoments.from_variances(moments.lambda0, moments.lambda2)
    np.testing.assert_array_equal(plain.bandwidth, 1.0)


# ---------------------------------------------------------------------------------------
# Stationary closed forms (Rice, Poisson, Vanmarcke)
# ---------------------------------------------------------------------------------------


def stationary(nt=201, T=20.0, sigma=2.0, nu0=1.5, q=0.3):
    t = np.linspace(0.0, T, nt)
    lambda0 = sigma**2
    lambda2 = lambda0 * (2 * math.pi * nu0) ** 2
    lambda1 = math.sqrt(lambda0 * lambda2 * (1.0 - q * q))
    ones = np.ones((1, nt))
    return t, SpectralMoments(lambda0 * ones, lambda2 * ones, lambda1 * ones)


def test_stationary_rates_and_probabilities_are_the_published_closed_forms():
    T, sigma, nu0, q = 20.0, 2.0, 1.5, 0.3
    t, moments = stationary(T=T, sigma=sigma, nu0=nu0, q=q)
    for r in (1.0, 2.5, 4.0):
        b = r * sigma
        np.testing.assert_allclose(upcrossing_rate(moments, b), nu0 * math.exp(-r * r / 2), rtol=1e-13)
        # Vanmarcke (1975), double barrier, modified bandwidth q^1.2
        alpha = 2 * nu0 * (1 - math.exp(-math.sqrt(math.pi / 2) * q**1.2 * r)) / (math.exp(r * r / 2) - 1)
        np.testing.assert_allclose(first_passage_rate(moments, b), alpha, rtol=1e-12)
        inside = 2 * ndtr(r) - 1
        np.testing.assert_allclose(exceedance_probability(t, moments, b), 1 - inside * math.exp(-alpha * T), rtol=1e-12)
        # single barrier
        alpha_b = nu0 * (1 - math.exp(-math.sqrt(2 * math.pi) * q * r)) / (math.exp(r * r / 2) - 1)
        np.testing.assert_allclose(
            first_passage_rate(moments, b, "upper", bandwidth_exponent=1.0), alpha_b, rtol=1e-12
        )
        # Poisson: independent crossings of both barriers
        poisson = exceedance_probability(t, moments, b, method="poisson", initial=False)
        np.testing.assert_allclose(poisson, 1 - math.exp(-2 * nu0 * math.exp(-r * r / 2) * T), rtol=1e-12)
    # high barriers: Vanmarcke tends to Poisson for a broad band
    _, broad = stationary(q=1.0)
    for r, gap in ((6.0, 1e-3), (10.0, 1e-5)):
        ratio = first_passage_rate(broad, r * sigma) / first_passage_rate(broad, r * sigma, method="poisson")
        assert np.all(np.abs(ratio - 1.0) < gap)


def test_barriers_with_a_mean():
    t, moments = stationary()
    b, mu = 5.0, 1.5
    shifted = exceedance_probability(t, moments, b, "upper", mean=mu)
    assert shifted == pytest.approx(exceedance_probability(t, moments, b - mu, "upper")[0], rel=1e-13)
    lower = exceedance_probability(t, moments, -b, "lower", mean=-mu)
    assert lower == pytest.approx(shifted[0], rel=1e-13)
    # a distant second barrier no longer matters: the double barrier becomes the single one
    far = exceedance_probability(t, moments, 30.0, "double", mean=25.0)
    assert far == pytest.approx(exceedance_probability(t, moments, 5.0, "upper")[0], rel=1e-9)
    # the mean reaching the barrier somewhere: certain exceedance
    mean = np.where(t > 10.0, 6.0, 0.0)
    assert exceedance_probability(t, moments, 5.0, "upper", mean=mean) == 1.0
    # a response at rest (σ = 0) inside the domain never leaves it
    still = SpectralMoments(np.zeros((1, t.size)), np.zeros((1, t.size)))
    assert exceedance_probability(t, still, 1.0) == 0.0


def test_rice_rate_matches_counted_upcrossings_of_a_stationary_narrow_band_process():
    """A Gaussian process with lines at multiples of Δω (periodic, stationary), SDOF-shaped PSD."""
    natural, zeta = 6.0, 0.02
    n_time, period = 2**17, 2000.0
    d_omega = 2 * math.pi / period
    k = np.arange(1, 6001)  # lines up to 18.8 rad/s
    omega = k * d_omega
    weight = sdof_psd(omega, natural, zeta) * d_omega  # two-sided PSD × Δω, one side
    rng = np.random.default_rng(7)
    n_samples = 40
    coefficients = np.zeros((n_samples, n_time // 2 + 1), dtype=complex)
    # x(t) = Σ sqrt(2W)(A cos ωt + B sin ωt) = Re Σ sqrt(2W)(A − iB) e^{iωt}
    normals = rng.standard_normal((2, n_samples, k.size))
    coefficients[:, k] = np.sqrt(2 * weight) * (normals[0] - 1j * normals[1])
    x = np.fft.irfft(coefficients, n=n_time, axis=1) * n_time / 2  # irfft = (2/n)·Re Σ c_k e^{iω_k t}
    moments = SpectralMoments(
        np.array([[2 * weight.sum()] * 2]), np.array([[2 * (weight * omega**2).sum()] * 2])
    )
    sigma = float(moments.sigma[0, 0])
    np.testing.assert_allclose(x.var(axis=1).mean(), sigma**2, rtol=0.05)
    for r in (0.0, 1.0, 2.0, 3.0):
        level = r * sigma
        counts = np.sum((x[:, :-1] < level) & (x[:, 1:] >= level), axis=1) / period  # rate per sample, Hz
        rate = upcrossing_rate(moments, level)[0, 0]
        error = counts.std(ddof=1) / math.sqrt(n_samples)
        assert abs(counts.mean() - rate) < 5 * error, f"r = {r}: {counts.mean():.4f} vs Rice {rate:.4f}"


# ---------------------------------------------------------------------------------------
# Non-stationary: an SDOF oscillator under the modulated Kanai–Tajimi earthquake
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def modulated_sdof():
    """PEM moments and Monte Carlo peaks of x for ẍ + 2ζω ẋ + ω² x = −a_g, a_g = g_e(t)·KT."""
    natural, zeta = 2 * math.pi * 1.5, 0.02
    band = (0.3, 60.0)
    kt = CloughPenzien.kanai_tajimi(3.64e-4, 17.95, 0.72)
    motion = GroundMotion(kt, kt, 0.0, Modulation(), math.inf, band)
    dt = 0.01
    t = np.arange(0.0, 14.0 + dt / 2, dt)
    M, C, K = np.array([[1.0]]), np.array([[2 * zeta * natural]]), np.array([[natural**2]])
    grid = refined_grid(band, [natural], [zeta], n_base=150, points_per_halfwidth=4)
    displacement_and_velocity = OutputMatrices(u_rows=np.array([[1.0], [0.0]]), v_rows=np.array([[0.0], [1.0]]))
    result = pem_modulated(
        ConstantSystem(M, C, K), np.array([[-1.0]]), lambda w: motion.psd_matrix(w)[:, :1, :1],
        motion.modulation, grid, t, displacement_and_velocity, psd_times=t,
    )
    psd = result.total_psd()  # (n_out, nω, nt)
    moments = SpectralMoments.from_psd(grid, psd[:1], derivative_psd=psd[1:], frequency_axis=1)
    np.testing.assert_allclose(moments.lambda0, result.total_variance()[:1], rtol=1e-12)

    n = 2000
    ground = motion.sample(t, np.array([0.0]), n, seed=3, quantities=("acceleration",)).acceleration[:, 0, 0]
    record = {"max": np.full(n, -np.inf), "abs": np.zeros(n)}

    def loads(time):
        return FactoredLoad(np.array([[-1.0]]), ground[:, int(round(time / dt))][None, :])

    def observe(step, time, y):
        np.maximum(record["max"], y[0], out=record["max"])
        np.maximum(record["abs"], np.abs(y[0]), out=record["abs"])

    displacement = OutputMatrices(u_rows=np.array([[1.0]]))
    newmark(ConstantSystem(M, C, K, loads), t, outputs=displacement, observe_outputs=observe)
    return t, moments, record


def test_exceedance_probabilities_agree_with_monte_carlo_maxima(modulated_sdof):
    t, moments, record = modulated_sdof
    n = record["abs"].size
    sigma = float(moments.sigma.max())
    for r in (2.0, 2.5, 3.0):
        b = r * sigma
        for barrier, mean, peaks, level in (
            ("double", None, record["abs"], b),
            ("upper", 0.5 * sigma, record["max"] + 0.5 * sigma, b),  # y = μ + x, μ constant
        ):
            p_mc = float(np.mean(peaks > level))
            error = math.sqrt(p_mc * (1 - p_mc) / n)
            p = float(exceedance_probability(t, moments, level, barrier, mean=mean)[0])
            assert abs(p - p_mc) < 3.5 * error, f"{barrier} r = {r}: Vanmarcke {p:.4f}, MC {p_mc:.4f} ± {error:.4f}"
            # the clumping correction matters: independent (Poisson) crossings are far off
            poisson = float(exceedance_probability(t, moments, level, barrier, mean=mean, method="poisson")[0])
            assert poisson - p_mc > 8 * error


def test_expected_maximum_and_quantile_agree_with_monte_carlo(modulated_sdof):
    t, moments, record = modulated_sdof
    peaks = record["abs"]
    # Vanmarcke's approximation: the mean peak within 3 % (the MC standard error is 0.5 %)
    assert expected_maximum(t, moments)[0] == pytest.approx(peaks.mean(), rel=0.03)
    assert expected_maximum(t, moments, "upper")[0] == pytest.approx(record["max"].mean(), rel=0.04)
    fractile = maximum_quantile(t, moments, 0.1)[0]
    assert np.mean(peaks > fractile) == pytest.approx(0.1, abs=0.02)
    # consistency of the distribution: the quantile's exceedance probability is the one asked
    assert exceedance_probability(t, moments, fractile)[0] == pytest.approx(0.1, abs=2e-3)


def test_expected_maximum_of_a_stationary_process_and_the_lower_extreme():
    t, moments = stationary()
    grid_levels = np.linspace(1e-6, 14 * 2.0, 4001)
    p = exceedance_probability(t, moments, grid_levels[:, None])[:, 0]
    by_hand = np.trapezoid(p, grid_levels)
    assert expected_maximum(t, moments)[0] == pytest.approx(by_hand, rel=1e-4)
    high = expected_maximum(t, moments, "upper", mean=3.0)[0]
    low = expected_maximum(t, moments, "lower", mean=-3.0)[0]
    assert low == pytest.approx(-high, rel=1e-9)
    assert high > 3.0 + 2.0 * 2.0


# ---------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"threshold": float("nan")}, "threshold = nan: expected a finite number"),
        ({"threshold": float("inf")}, "threshold = inf: expected a finite number"),
        ({"threshold": -1.0}, "threshold = -1.0: expected a finite number > 0 for a double barrier"),
        ({"threshold": 1.0, "barrier": "both"}, "barrier = 'both'"),
        ({"threshold": 1.0, "method": "rice"}, "method = 'rice'"),
        ({"threshold": "high"}, "threshold = 'high'"),
    ],
)
def test_bad_thresholds_and_options(kwargs, pattern):
    t, moments = stationary()
    with pytest.raises(InputError, match=pattern):
        exceedance_probability(t, moments, **kwargs)


def test_bad_moments_and_times():
    t, moments = stationary()
    with pytest.raises(InputError, match="strictly increasing"):
        exceedance_probability(t[::-1], moments, 1.0)
    with pytest.raises(InputError, match="expected 201"):
        exceedance_probability(t[:-1], moments, 1.0)
    with pytest.raises(InputError, match="NaN or inf"):
        SpectralMoments(np.array([1.0, np.nan]), np.array([1.0, 1.0]))
    with pytest.raises(InputError, match="≥ 0"):
        SpectralMoments(np.array([1.0, -1.0]), np.array([1.0, 1.0]))
    with pytest.raises(InputError, match="order"):
        spectral_moment(uniform_grid((0.0, 1.0), 5), np.ones(5), -1)
    with pytest.raises(InputError, match="the grid has 5"):
        spectral_moment(uniform_grid((0.0, 1.0), 5), np.ones(6), 0)
