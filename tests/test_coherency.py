"""Spatially varying ground motion: coherency models, the 2N × 2N cross-PSD, its truncated
pseudo factors and Monte Carlo samples of the same matrix.

Statistical checks compare a seeded batch with the target within 5 standard errors.
"""

import math

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.excitation.coherency import Site, SpatialGroundMotion
from tbsym.solve.excitation.coherency_models import HarichandranVanmarcke, LucoWong, WavePassage, coherency_from_dict
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.modulation import Unmodulated
from tbsym.solve.excitation.pseudo_inputs import PseudoEarthquake
from tbsym.solve.excitation.spectra import CloughPenzien

FOUNDATIONS = np.array([0.0, 40.0, 104.0, 168.0, 232.0, 296.0, 360.0, 400.0])  # m, the paper's bridge
# a soft site: lower soil frequency, more damping, 1.5 times the bedrock intensity (m²/s³, rad/s)
SOFT = Site(
    CloughPenzien(3.64e-4 * 1.5, 9.0, 0.8, 0.9, 0.8), CloughPenzien(0.218 * 3.64e-4 * 1.5, 14.2, 0.8, 1.42, 0.8)
)


def hermitian_gram(amplitudes):
    """Σ_m a_m a_mᴴ over the last axis of (nω, N, 2, m) -> (nω, 2N, 2N)."""
    a = amplitudes.reshape(amplitudes.shape[0], -1, amplitudes.shape[-1])
    return np.einsum("kim,kjm->kij", a, a.conj())


# ---------------------------------------------------------------------------------------
# Full coherence is the paper's wave-passage model
# ---------------------------------------------------------------------------------------


def test_full_coherence_reproduces_the_wave_passage_ground_motion_exactly():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0)
    spatial = SpatialGroundMotion(motion, FOUNDATIONS)
    assert spatial.is_fully_coherent
    omega = np.concatenate([[-30.0, 0.5, 90.0], np.linspace(1.0, 80.0, 41)])
    lags = motion.lags(FOUNDATIONS)
    np.testing.assert_array_equal(spatial.lags(), lags)

    # the matrix: every 2×2 block is Eq. (9) times the delay phase e^{−iω(t_f − t_g)}
    S = spatial.psd_matrix(omega).reshape(omega.size, 8, 2, 8, 2)
    block = motion.psd_matrix(omega)
    phase = np.exp(-1j * omega[:, None, None] * (lags[:, None] - lags[None, :]))
    expected = phase[:, :, None, :, None] * block[:, None, :, None, :]
    np.testing.assert_allclose(S, expected, rtol=0, atol=1e-14 * np.abs(block).max())

    # pseudo factors: two eigenpairs in the band, none outside, and the same pseudo loads
    # (up to the eigenvector phase) as the wave-passage path of the PEM
    factors = spatial.pseudo_factors(omega, tolerance=1e-12)
    inside = (np.abs(omega) >= 1.0) & (np.abs(omega) <= 80.0)
    np.testing.assert_array_equal(factors.counts, np.where(inside, 2, 0))
    gram = hermitian_gram(factors.amplitudes)
    lam, vec = motion.pseudo_factors(omega)
    amplitude = np.sqrt(lam)[:, None, :] * vec  # (nω, c, m)
    node, pair = np.nonzero(lam > 0.0)
    columns = PseudoEarthquake.wave_passage(omega[node], amplitude[node, :, pair].T, lags, motion.modulation)
    reference = np.zeros_like(gram)
    a = columns.foundation_amplitude.reshape(16, -1)  # (2N, k)
    np.add.at(reference, node, np.einsum("ik,jk->kij", a, a.conj()))
    scale = np.abs(reference).max()
    np.testing.assert_allclose(gram, reference, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(gram, spatial.psd_matrix(omega), rtol=0, atol=1e-13 * scale)


def test_full_coherence_samples_are_the_ground_motion_samples():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0)
    t = np.linspace(0.0, 5.0, 51)
    mine = SpatialGroundMotion(motion, FOUNDATIONS).sample(t, 3, seed=11, n_frequencies=256)
    theirs = motion.sample(t, FOUNDATIONS, 3, seed=11, n_frequencies=256)
    for q in ("acceleration", "velocity", "displacement"):
        np.testing.assert_array_equal(mine[q], theirs[q])


# ---------------------------------------------------------------------------------------
# Coherency models
# ---------------------------------------------------------------------------------------


def test_harichandran_vanmarcke_values_and_limits():
    model = HarichandranVanmarcke()  # Event 20 of SMART-1
    omega = np.array([0.0, 2.0 * math.pi, 50.0])
    distance = np.array([0.0, 100.0, 400.0])
    gamma = model(distance, omega)
    assert gamma.shape == (3, 3)
    np.testing.assert_allclose(gamma[:, 0], 1.0, rtol=1e-14)
    # by hand at d = 100 m, f = 1 Hz: θ = 5210/sqrt(1 + (2π/6.85)^2.78)
    theta = 5210.0 / math.sqrt(1.0 + (2.0 * math.pi / 6.85) ** 2.78)
    c = 2.0 * 100.0 * (1.0 - 0.736 + 0.147 * 0.736)
    by_hand = 0.736 * math.exp(-c / (0.147 * theta)) + 0.264 * math.exp(-c / theta)
    assert gamma[1, 1] == pytest.approx(by_hand, rel=1e-13)
    assert 0.0 < gamma[2, 2] < gamma[2, 1] < gamma[1, 1] < gamma[0, 1] < 1.0  # decays with d and ω


def test_luco_wong_values():
    model = LucoWong(alpha=5e-4)
    gamma = model(np.array([0.0, 40.0, 400.0]), np.array([10.0, -10.0]))
    np.testing.assert_allclose(gamma[0], [1.0, math.exp(-(5e-4 * 10 * 40) ** 2), math.exp(-4.0)], rtol=1e-14)
    np.testing.assert_array_equal(gamma[0], gamma[1])  # even in ω
    np.testing.assert_array_equal(LucoWong(0.0)(np.array([400.0]), np.array([80.0])), [[1.0]])


@pytest.mark.parametrize("model", [HarichandranVanmarcke(), LucoWong(1e-3), WavePassage()])
def test_coherency_matrices_are_positive_semidefinite(model):
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(0.0, 600.0, 12))
    gamma = model(np.abs(x[:, None] - x[None, :]), np.linspace(0.0, 120.0, 61))
    assert np.all(np.linalg.eigvalsh(gamma) > -1e-12)


# ---------------------------------------------------------------------------------------
# Matrix, sites and the PSD check
# ---------------------------------------------------------------------------------------


def test_matrix_structure_with_sites_and_lateral_vertical_coupling():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=800.0)
    sites = [None] * 8
    sites[2] = sites[3] = SOFT
    spatial = SpatialGroundMotion(motion, FOUNDATIONS, HarichandranVanmarcke(), sites)
    omega = np.array([-12.0, 3.0, 12.0, 45.0])
    S = spatial.psd_matrix(omega)
    np.testing.assert_allclose(S, np.conj(np.swapaxes(S, 1, 2)), rtol=0, atol=1e-15 * np.abs(S).max())
    np.testing.assert_allclose(S[0], np.conj(S[2]), rtol=1e-14)  # S(−ω) = conj S(ω)
    auto = np.stack([np.stack([s.lateral.psd(omega), s.vertical.psd(omega)], -1) for s in spatial.sites], 1)
    np.testing.assert_allclose(np.diagonal(S, axis1=1, axis2=2).real, auto.reshape(4, 16), rtol=1e-14)
    assert SOFT.lateral.psd(3.0) != motion.lateral.psd(3.0)
    gamma = HarichandranVanmarcke()(np.abs(FOUNDATIONS[:, None] - FOUNDATIONS[None, :]), omega)
    rho = np.array([[1.0, 0.6], [0.6, 1.0]])
    magnitude = gamma[:, :, None, :, None] * rho[None, None, :, None, :] * np.sqrt(
        auto[:, :, :, None, None] * auto[:, None, None, :, :]
    )
    np.testing.assert_allclose(np.abs(S), magnitude.reshape(4, 16, 16), rtol=1e-13)
    assert np.all(np.linalg.eigvalsh(S) > -1e-12 * np.trace(S, axis1=1, axis2=2).real[:, None])


class BoxCoherency:
    """γ = 1 within 50 m, else 0: not a positive-definite kernel."""

    def __call__(self, distance, omega):
        d = np.asarray(distance)
        return np.broadcast_to((d < 50.0).astype(float), (np.size(omega),) + d.shape).copy()


def test_a_matrix_that_is_not_psd_names_the_frequency_and_the_smallest_eigenvalue():
    motion = GroundMotion.paper(coherence=0.0)
    spatial = SpatialGroundMotion(motion, np.array([0.0, 40.0, 80.0]), BoxCoherency())
    with pytest.raises(InputError, match=r"omega = 5 rad/s: smallest eigenvalue -\d"):
        spatial.pseudo_factors(np.array([0.5, 5.0, 10.0]))  # 0.5 rad/s is outside the band (zero matrix)
    with pytest.raises(InputError, match="not positive semi-definite"):
        spatial.sample(np.linspace(0, 1, 11), 1, seed=0, n_frequencies=16)


def test_bad_coherency_output_is_rejected():
    motion = GroundMotion.paper()
    with pytest.raises(InputError, match="zero distance"):
        SpatialGroundMotion(motion, FOUNDATIONS, lambda d, w: 0.5 * np.ones((np.size(w),) + d.shape)).psd_matrix([5.0])
    with pytest.raises(InputError, match="shape"):
        SpatialGroundMotion(motion, FOUNDATIONS, lambda d, w: np.ones(3)).psd_matrix([5.0])


# ---------------------------------------------------------------------------------------
# PEM factors: truncation bounded by the tolerance
# ---------------------------------------------------------------------------------------


def test_pseudo_factors_without_truncation_reproduce_the_matrix():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0)
    sites = [SOFT if f in (2, 5) else None for f in range(8)]
    omega = np.linspace(1.0, 80.0, 33)
    for model in (HarichandranVanmarcke(), LucoWong(5e-4)):
        spatial = SpatialGroundMotion(motion, FOUNDATIONS, model, sites)
        factors = spatial.pseudo_factors(omega, tolerance=0.0)
        S = spatial.psd_matrix(omega)
        scale = np.trace(S, axis1=1, axis2=2).real
        error = np.abs(hermitian_gram(factors.amplitudes) - S).max(axis=(1, 2))
        assert np.all(error <= 1e-12 * scale)
        np.testing.assert_allclose(factors.retained_fraction, 1.0, rtol=1e-12)


def test_truncation_error_is_bounded_by_the_tolerance_on_the_paper_bridge():
    """Luco–Wong α = 5e-4 s/m, ve = 1000 m/s, the eight foundations of the paper's bridge."""
    motion = GroundMotion.paper(coherence=0.0, apparent_velocity=1000.0)
    spatial = SpatialGroundMotion(motion, FOUNDATIONS, LucoWong(5e-4))
    omega = np.linspace(1.0, 80.0, 80)
    S = spatial.psd_matrix(omega)
    trace = np.trace(S, axis1=1, axis2=2).real
    previous = None
    for tolerance in (1e-1, 1e-2, 1e-3):
        factors = spatial.pseudo_factors(omega, tolerance)
        discarded = S - hermitian_gram(factors.amplitudes)
        # the discarded part is PSD with trace ≤ tolerance·trace(S): so is its largest eigenvalue
        assert np.all(np.trace(discarded, axis1=1, axis2=2).real <= tolerance * trace * (1 + 1e-9))
        assert np.all(np.linalg.eigvalsh(discarded)[:, -1] <= tolerance * trace * (1 + 1e-9))
        assert np.all(factors.retained_fraction >= 1.0 - tolerance - 1e-12)
        assert np.all((factors.counts >= 1) & (factors.counts <= 16))
        if previous is not None:
            assert np.all(factors.counts >= previous)
        previous = factors.counts
    # low frequencies stay coherent over the bridge (few pairs), high ones need all 16
    assert previous[0] <= 4 and previous[-1] == 16
    # any linear output y = h·a: its PSD error is within |h|²·tolerance·trace
    h = np.random.default_rng(1).standard_normal((5, 16))
    error = np.einsum("oi,kij,oj->ko", h, discarded, h).real
    assert np.all((error >= -1e-12 * trace[:, None]) & (error <= (h * h).sum(1) * 1e-3 * trace[:, None]))


# ---------------------------------------------------------------------------------------
# Monte Carlo samples of the same matrix
# ---------------------------------------------------------------------------------------


def covariance_from_matrix(spatial, tau, power=0, n=400):
    """E[a_i(t + τ)·a_j(t)] = 2∫_band Re(S_ij(ω) e^{iωτ}) ω^power dω by Gauss–Legendre, (len(τ), 2N, 2N)."""
    low, high = spatial.band
    x, w = np.polynomial.legendre.leggauss(n)
    omega = 0.5 * (high - low) * x + 0.5 * (high + low)
    weights = 0.5 * (high - low) * w * omega**power
    S = spatial.psd_matrix(omega)
    rotated = [(S * np.exp(1j * omega * s)[:, None, None]).real for s in tau]
    return np.stack([2.0 * np.einsum("k,kij->ij", weights, r) for r in rotated])


def test_sample_covariances_at_lags_match_the_matrix_within_5_standard_errors():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0, modulation=Unmodulated())
    sites = [SOFT if f in (2, 3) else None for f in range(8)]
    spatial = SpatialGroundMotion(motion, FOUNDATIONS, LucoWong(1e-3), sites)
    coherent = SpatialGroundMotion(motion, FOUNDATIONS, WavePassage(), sites)
    t0, tau = 2.0, np.array([0.0, 0.05, 0.3])
    n = 400
    samples = spatial.sample(
        np.concatenate([[t0], t0 + tau]), n, seed=5, n_frequencies=512, quantities=("acceleration", "displacement")
    )
    checked_difference = False
    for quantity, power in (("acceleration", 0), ("displacement", -4)):
        values = samples[quantity].reshape(n, 16, -1)
        target = covariance_from_matrix(spatial, tau, power)
        alternative = covariance_from_matrix(coherent, tau, power)
        for i in range(tau.size):
            products = values[:, :, 1 + i, None] * values[:, None, :, 0]  # a(t0 + τ) a(t0)ᵀ
            mean = products.mean(axis=0)
            error = products.std(axis=0, ddof=1) / math.sqrt(n)
            excess = np.abs(mean - target[i]) / (5.0 * error)
            assert excess.max() < 1.0, f"{quantity}, τ = {tau[i]}: {5 * excess.max():.2f} SE"
            # the statistics can tell the incoherent matrix from the coherent one
            checked_difference |= bool(np.any(np.abs(mean - alternative[i]) > 8.0 * error))
    assert checked_difference


def test_samples_are_reproducible_per_seed_and_index_and_lag_with_the_wave():
    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=500.0)
    spatial = SpatialGroundMotion(motion, FOUNDATIONS, HarichandranVanmarcke())
    t = np.linspace(0.0, 2.0, 201)
    batch = spatial.sample(t, 3, seed=2, n_frequencies=128)
    single = spatial.sample(t, 1, seed=2, first_sample=2, n_frequencies=128)
    np.testing.assert_array_equal(batch.acceleration[2], single.acceleration[0])
    assert not np.allclose(batch.acceleration[0], batch.acceleration[1])
    # the modulation travels with the wave: foundation f is at rest until t_f = x_f/ve
    lags = FOUNDATIONS / 500.0
    for f in range(8):
        quiet = t <= lags[f]
        assert np.all(batch.acceleration[:, f, :, quiet] == 0.0)
        assert np.any(batch.acceleration[:, f, :, ~quiet] != 0.0)


# ---------------------------------------------------------------------------------------
# Case-file tables
# ---------------------------------------------------------------------------------------


def test_from_dict_coherency_and_sites():
    table = {
        "coherence": 0.0,
        "apparent_velocity": 1000.0,
        "coherency": {"model": "luco_wong", "alpha": 5e-4},
        "sites": [{"foundations": [2, 3], "omega_gh": 9.0, "zeta_gh": 0.8}],
    }
    spatial = SpatialGroundMotion.from_dict(table, FOUNDATIONS)
    assert spatial.coherency == LucoWong(5e-4)
    assert spatial.sites[2] == spatial.sites[3] != spatial.sites[0]
    soft = GroundMotion.paper(omega_gh=9.0, zeta_gh=0.8)
    assert spatial.sites[2] == Site(soft.lateral, soft.vertical)
    assert spatial.sites[0] == Site(spatial.base.lateral, spatial.base.vertical)
    assert SpatialGroundMotion.from_dict({"coherency": "harichandran_vanmarcke"}, FOUNDATIONS).coherency == (
        HarichandranVanmarcke()
    )
    assert SpatialGroundMotion.from_dict({}, FOUNDATIONS).is_fully_coherent
    # a target PGA scales the sites by the base's factor: the soft site keeps its amplification
    scaled = SpatialGroundMotion.from_dict({**table, "target_pga": 1.47}, FOUNDATIONS)
    factor = scaled.base.lateral.S0 / spatial.base.lateral.S0
    assert factor != pytest.approx(1.0)
    assert scaled.sites[2].lateral.S0 == pytest.approx(factor * spatial.sites[2].lateral.S0, rel=1e-12)


@pytest.mark.parametrize(
    "table, pattern",
    [
        ({"coherency": {"model": "luco_wong", "alpha": 0.5}}, r"alpha = 0.5: expected a number in \[0, 0.01\]"),
        ({"coherency": {"model": "luco_wong"}}, r"^earthquake\.coherency\.alpha: missing key"),
        ({"coherency": {"model": "harichandran_vanmarcke", "A": 1.5}}, r"A = 1.5"),
        ({"coherency": {"model": "harichandran_vanmarcke", "alpha": 0.0}}, r"alpha = 0.0"),
        ({"coherency": {"model": "harichandran_vanmarcke", "k": -1.0}}, r"k = -1.0"),
        ({"coherency": {"model": "luco_wong", "alpha": 1e-3, "beta": 1}}, "unknown key"),
        ({"coherency": "kriging"}, r"^earthquake\.coherency = 'kriging': expected a model name, one of"),
        ({"coherency": {"model": "kriging"}}, r"^earthquake\.coherency\.model = 'kriging': expected one of"),
        ({"sites": [{"foundations": [8], "omega_gh": 9.0}]}, r"foundations = \[8\]: expected .* 0 … 7"),
        ({"sites": [{"foundations": [1], "omega_gh": -9.0}]},
         r"^earthquake\.sites\[0\]\.omega_gh = -9.0: expected a finite number > 0$"),
        ({"sites": [{"foundations": [1]}, {"foundations": [1, 2]}]}, "foundation 1 already has a site"),
        ({"sites": {"foundations": [1]}}, "expected a list of tables"),
    ],
)
def test_from_dict_bad_input(table, pattern):
    with pytest.raises(InputError, match=pattern):
        SpatialGroundMotion.from_dict(table, FOUNDATIONS)


def test_coherency_from_dict_name_and_table():
    assert coherency_from_dict("wave_passage") == WavePassage()
    assert coherency_from_dict({"model": "harichandran_vanmarcke", "A": 0.6}) == HarichandranVanmarcke(A=0.6)


def test_pem_and_monte_carlo_agree_for_an_incoherent_differential_input():
    """An oscillator loaded by the difference of the lateral accelerations of two foundations 400 m
    apart (wave passage, Luco–Wong, a soft site, travelling modulation): σ²(t) by PEM on the
    matrix equals the Monte Carlo variance of the sampled histories within 5 standard errors."""
    from tbsym.solve.engine.engine import newmark
    from tbsym.solve.engine.linear_system import ConstantSystem, FactoredLoad, OutputMatrices
    from tbsym.solve.engine.frequency import refined_grid
    from tbsym.solve.methods.pem import pem_modulated

    motion = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0)
    x = np.array([0.0, 400.0])
    spatial = SpatialGroundMotion(motion, x, LucoWong(5e-4), [None, SOFT])
    natural, zeta = 2 * math.pi * 1.2, 0.05
    M, C, K = np.array([[1.0]]), np.array([[2 * zeta * natural]]), np.array([[natural**2]])
    pattern = np.array([[-1.0, 0.0, 1.0, 0.0]])  # −(a_0y − a_1y)
    lags = np.repeat(spatial.lags(), 2)
    dt = 0.01
    t = np.arange(0.0, 12.0 + dt / 2, dt)
    grid = refined_grid(spatial.band, [natural], [zeta], n_base=200, points_per_halfwidth=4)
    result = pem_modulated(
        ConstantSystem(M, C, K), pattern, spatial.psd_matrix, lambda s: spatial.modulation(s - lags), grid, t,
        OutputMatrices(u_rows=np.array([[1.0]])),
    )
    n = 800
    ground = spatial.sample(t, n, seed=9, quantities=("acceleration",)).acceleration.reshape(n, 4, t.size)
    history = np.zeros((t.size, n))

    def loads(time):
        return FactoredLoad(pattern, ground[:, :, int(round(time / dt))].T)

    def observe(step, time, y):
        history[step] = y[0]

    displacement = OutputMatrices(u_rows=np.array([[1.0]]))
    newmark(ConstantSystem(M, C, K, loads), t, outputs=displacement, observe_outputs=observe)
    steps = np.array([300, 600, 900, 1200])
    squares = history[steps] ** 2
    error = squares.std(axis=1, ddof=1) / math.sqrt(n)
    pem_variance = result.total_variance()[0, steps]
    assert np.all(np.abs(squares.mean(axis=1) - pem_variance) < 5 * error)
    # the incoherent, soft-site difference is larger than the coherent one: the check has teeth
    coherent = pem_modulated(
        ConstantSystem(M, C, K), pattern, SpatialGroundMotion(motion, x).psd_matrix,
        lambda s: spatial.modulation(s - lags), grid, t, OutputMatrices(u_rows=np.array([[1.0]])),
    )
    assert np.all(np.abs(squares.mean(axis=1) - coherent.total_variance()[0, steps]) > 4 * error)
