"""Random excitations: the PSD form and the seeded samples describe the same process.

Statistical checks compare a seeded batch with the target within 5 standard errors, the
standard error estimated from the batch itself (independent samples).
"""

import math

import numpy as np
import pytest
from scipy.signal import csd, welch

from tbsym.errors import InputError
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.modulation import Modulation, Unmodulated
from tbsym.solve.excitation.spectral_sampling import (
    EARTHQUAKE_STREAM,
    IRREGULARITY_STREAM,
    HarmonicSeries,
    _quintic_hermite_weights,
    sample_generator,
)
from tbsym.solve.excitation.track_irregularity import TrackIrregularity
from tbsym.solve.excitation.spectra import CloughPenzien, one_sided_to_two_sided, per_hertz_to_per_radian

FOUNDATIONS = np.array([0.0, 40.0, 104.0, 168.0, 232.0, 296.0, 360.0, 400.0])  # m, the paper's bridge


def within_standard_errors(samples, target, axis=0, factor=5.0):
    """Mean of independent ``samples`` along ``axis`` equals ``target`` within ``factor`` standard errors."""
    samples = np.asarray(samples)
    n = samples.shape[axis]
    mean = samples.mean(axis=axis)
    error = samples.std(axis=axis, ddof=1) / math.sqrt(n)
    excess = np.abs(mean - target) / (factor * error)
    assert np.all(excess < 1.0), f"worst |mean − target| = {excess.max() * factor:.2f} standard errors"


def two_sided_welch(x, dt, nperseg):
    """Welch estimate along the last axis as a two-sided density per rad (of the sampling variable)."""
    frequency, one_sided = welch(x, fs=1.0 / dt, nperseg=nperseg, detrend=False, axis=-1)
    return 2 * math.pi * frequency, per_hertz_to_per_radian(one_sided_to_two_sided(one_sided))


# ---------------------------------------------------------------------------------------
# Modulation (Eq. 8)
# ---------------------------------------------------------------------------------------


def test_modulation_values_continuity_and_derivative():
    ge = Modulation(tb=0.8, tc=7.0, c=0.35)
    assert ge(np.array([-1.0, 0.0]))[0] == 0.0 and ge(0.0) == 0.0
    assert ge(0.4) == pytest.approx(0.25)
    np.testing.assert_allclose(ge(np.array([0.8, 3.0, 6.999])), 1.0)
    assert ge(7.0 + 1 / 0.35) == pytest.approx(math.exp(-1))
    for edge in (0.8, 7.0):
        assert ge(edge - 1e-9) == pytest.approx(ge(edge + 1e-9), abs=1e-8)
    t = np.array([0.3, 0.7, 2.0, 8.0, 12.0])
    step = 1e-6
    np.testing.assert_allclose(ge.derivative(t), (ge(t + step) - ge(t - step)) / (2 * step), rtol=1e-6, atol=1e-9)


def test_modulation_limits():
    assert Modulation(tb=0.0, tc=math.inf, c=0.0)(np.array([-0.1, 0.0, 100.0])).tolist() == [0.0, 1.0, 1.0]
    np.testing.assert_array_equal(Unmodulated()(np.array([-5.0, 3.0])), [1.0, 1.0])


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(tb=7.0), "tb"), (dict(tb=8.0), "tb"), (dict(tb=-0.1), "tb"), (dict(c=-0.2), "c"), (dict(tc="soon"), "tc")],
)
def test_modulation_bad_input(kwargs, field):
    with pytest.raises(InputError, match=rf"^{field} = "):
        Modulation(**kwargs)
    with pytest.raises(InputError, match=rf"^eq\.modulation\.{field} = "):
        GroundMotion.from_dict({"modulation": kwargs}, "eq")


# ---------------------------------------------------------------------------------------
# Earthquake PSD form
# ---------------------------------------------------------------------------------------


def test_paper_parameters_follow_eq44():
    gm = GroundMotion.paper()
    h, v = gm.lateral, gm.vertical
    assert (h.S0, h.omega_g, h.zeta_g, h.omega_f, h.zeta_f) == pytest.approx((3.64e-4, 17.95, 0.72, 1.795, 0.72))
    assert v.S0 == pytest.approx(0.218 * h.S0)
    assert v.omega_g == pytest.approx(1.58 * h.omega_g)
    assert (v.zeta_g, v.zeta_f) == (h.zeta_g, v.zeta_g)
    assert v.omega_f == pytest.approx(0.1 * v.omega_g)
    assert (gm.coherence, gm.apparent_velocity, gm.band) == (0.6, 1000.0, (1.0, 80.0))
    assert gm.modulation == Modulation(0.8, 7.0, 0.35)


@pytest.mark.parametrize("coherence", [0.0, 0.6, 1.0, -0.4])
def test_psd_matrix_eq9_and_pseudo_factors(coherence):
    gm = GroundMotion.paper(coherence=coherence)
    omega = np.concatenate([np.linspace(-90, 90, 181), [1.0, 80.0]])
    s = gm.psd_matrix(omega)
    inside = (np.abs(omega) >= 1) & (np.abs(omega) <= 80)
    np.testing.assert_array_equal(s[~inside], 0.0)
    np.testing.assert_allclose(s[inside, 0, 0], gm.lateral.psd(omega[inside]))
    np.testing.assert_allclose(s[inside, 1, 1], gm.vertical.psd(omega[inside]))
    np.testing.assert_allclose(s[:, 0, 1], coherence * np.sqrt(s[:, 0, 0] * s[:, 1, 1]))
    np.testing.assert_array_equal(s[:, 0, 1], s[:, 1, 0])
    lam, vec = gm.pseudo_factors(omega)
    assert np.all(lam >= 0.0)
    rebuilt = np.einsum("nm,nim,njm->nij", lam, vec, vec)
    np.testing.assert_allclose(rebuilt, s, atol=1e-15 * s.max())
    np.testing.assert_allclose(np.einsum("nim,nik->nmk", vec, vec), np.broadcast_to(np.eye(2), s.shape), atol=1e-12)


def test_lags():
    np.testing.assert_allclose(GroundMotion.paper(apparent_velocity=800.0).lags(FOUNDATIONS), FOUNDATIONS / 800.0)
    np.testing.assert_array_equal(GroundMotion.paper(apparent_velocity=math.inf).lags(FOUNDATIONS), 0.0)


def test_spectral_lines_carry_the_band_variance_exactly():
    gm = GroundMotion.paper()
    omega, cells = gm.spectral_lines(64)  # coarse on purpose: cell integrals make it exact
    assert np.all(np.diff(omega) > 0) and omega[0] > 1.0 and omega[-1] < 80.0
    assert 2 * cells[:, 0, 0].sum() == pytest.approx(gm.lateral.variance(gm.band), rel=1e-10)
    assert 2 * cells[:, 1, 1].sum() == pytest.approx(gm.vertical.variance(gm.band), rel=1e-10)


# ---------------------------------------------------------------------------------------
# Earthquake input handling
# ---------------------------------------------------------------------------------------


def test_from_dict_defaults_and_overrides():
    assert GroundMotion.from_dict({}) == GroundMotion.paper()
    gm = GroundMotion.from_dict(
        {"coherence": 0.0, "apparent_velocity": "inf", "modulation": "none", "filter_ratio": 0.2, "band": [2, 60]}
    )
    assert gm.coherence == 0.0 and math.isinf(gm.apparent_velocity) and isinstance(gm.modulation, Unmodulated)
    assert gm.lateral.omega_f == pytest.approx(0.2 * 17.95) and gm.vertical.omega_f == pytest.approx(0.2 * 1.58 * 17.95)
    assert gm.band == (2.0, 60.0)
    explicit = GroundMotion.from_dict(
        {
            "lateral": {"S0": 1e-3, "omega_g": 12.0, "zeta_g": 0.5, "omega_f": 1.2},
            "vertical": {"S0": 5e-4, "omega_g": 20.0, "zeta_g": 0.4},
            "apparent_velocity": math.inf,
        }
    )
    assert explicit.vertical == CloughPenzien.kanai_tajimi(5e-4, 20.0, 0.4)
    derived = GroundMotion.from_dict({"lateral": {"S0": 1e-3, "omega_g": 12.0, "zeta_g": 0.5, "omega_f": 1.2}})
    assert derived.vertical.omega_f == pytest.approx(0.1 * 1.58 * 12.0)


@pytest.mark.parametrize(
    "table, pattern",
    [
        ({"S0h": 0.0}, r"S0h = 0.0: expected a finite number > 0$"),
        ({"S0h": -3.0}, "S0h = -3.0"),
        ({"zeta_gh": 1.5}, r"zeta_gh = 1.5: expected a number in \(0, 1\]"),
        ({"zeta_gh": 0}, "zeta_gh = 0"),
        ({"filter_ratio": 1.0}, r"filter_ratio = 1.0: expected a number in \[0, 1\)"),
        ({"lateral": {"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5, "omega_f": 10.0}},
         r"lateral\.omega_f = 10.0: expected a number in \[0, 10\)"),
        ({"band": [80, 1]}, r"band = \[80, 1\]: expected \[low, high\]"),
        ({"band": [5, 5]}, "band = "),
        ({"apparent_velocity": 0}, "apparent_velocity = 0: expected a number > 0 or inf$"),
        ({"apparent_velocity": -600.0}, "apparent_velocity = -600.0"),
        ({"coherence": 1.2}, "coherence = 1.2"),
        ({"velocity": 3}, "velocity: unknown key; allowed coherence, "),
        ({"lateral": {"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5}, "S0h": 1e-3},
         r"lateral and earthquake\.S0h: give either 'lateral' or S0h"),
        ({"modulation": 3}, "modulation = 3"),
        ({"target_pga": -1.0}, "target_pga = -1.0"),
        ({"peak_factor": 3.0}, "peak_factor = 3.0: needs target_pga"),
        ({"target_pga": 1.5, "modulation": "none"}, "target_pga = 1.5: the modulation has no finite strong phase"),
    ],
)
def test_from_dict_bad_input_is_one_line_naming_the_field(table, pattern):
    with pytest.raises(InputError, match=r"^earthquake\." + pattern) as error:
        GroundMotion.from_dict(table)
    assert "\n" not in str(error.value)


def test_target_pga_scaling():
    gm = GroundMotion.paper()
    pga = 0.15 * 9.81
    scaled = gm.with_target_pga(pga, peak_factor=3.0)
    assert 3.0 * math.sqrt(scaled.lateral.variance(scaled.band)) == pytest.approx(pga, rel=1e-9)
    assert scaled.vertical.S0 / scaled.lateral.S0 == pytest.approx(0.218)
    davenport = gm.peak_factor()
    assert 2.5 < davenport < 4.0
    from_table = GroundMotion.from_dict({"target_pga": pga})
    assert davenport * math.sqrt(from_table.lateral.variance(gm.band)) == pytest.approx(pga, rel=1e-9)


# ---------------------------------------------------------------------------------------
# Earthquake samples: stationary statistics
# ---------------------------------------------------------------------------------------

STATIONARY_DT = 0.02  # s
STATIONARY_SAMPLES = 300


@pytest.fixture(scope="module")
def stationary():
    gm = GroundMotion.paper(coherence=0.6, modulation=Unmodulated())
    t = np.arange(3000) * STATIONARY_DT  # 60 s, inside the 81 s period of the default lines
    return gm, gm.sample(t, [0.0], STATIONARY_SAMPLES, seed=11)


def test_stationary_sample_variances_and_cross_covariance(stationary):
    """Per-sample time averages are independent unbiased estimates: tight checks of σ² and Eq. (9)."""
    gm, samples = stationary
    a = samples.acceleration[:, 0]  # (n, 2, nt)
    within_standard_errors((a[:, 0] ** 2).mean(axis=-1), gm.lateral.variance(gm.band))
    within_standard_errors((a[:, 1] ** 2).mean(axis=-1), gm.vertical.variance(gm.band))
    within_standard_errors((a[:, 0] * a[:, 1]).mean(axis=-1), 2 * gm.coherence * quad_sqrt_product(gm))
    times = [0, 1500, 2999]  # and pointwise, at single instants
    within_standard_errors(a[:, 0, times] ** 2, gm.lateral.variance(gm.band))
    v, d = samples.velocity[:, 0], samples.displacement[:, 0]
    omega, cells = gm.spectral_lines()
    within_standard_errors((v[:, 0] ** 2).mean(axis=-1), 2 * np.sum(cells[:, 0, 0] / omega**2))
    within_standard_errors((d[:, 1] ** 2).mean(axis=-1), 2 * np.sum(cells[:, 1, 1] / omega**4))
    within_standard_errors((d[:, 0] * d[:, 1]).mean(axis=-1), 2 * np.sum(cells[:, 0, 1] / omega**4))
    # the line process also matches the continuous PSD of the harmonic-wise integrals
    lines = 2 * np.sum(cells[:, 0, 0] / omega**4)
    assert lines == pytest.approx(gm.lateral.variance(gm.band, "displacement"), rel=2e-3)


def quad_sqrt_product(gm):
    from scipy.integrate import quad

    return quad(lambda w: math.sqrt(gm.lateral.psd(w) * gm.vertical.psd(w)), *gm.band, limit=400)[0]


def test_stationary_welch_psd_and_cross_psd(stationary):
    gm, samples = stationary
    a = samples.acceleration[:, 0]
    omega, s_hh = two_sided_welch(a[:, 0], STATIONARY_DT, 512)
    _, s_vv = two_sided_welch(a[:, 1], STATIONARY_DT, 512)
    frequency, cross = csd(a[:, 0], a[:, 1], fs=1 / STATIONARY_DT, nperseg=512, detrend=False, axis=-1)
    s_hv = per_hertz_to_per_radian(one_sided_to_two_sided(cross))
    interior = (omega > 5.0) & (omega < 70.0)
    target = gm.psd_matrix(omega[interior])
    within_standard_errors(s_hh[:, interior], target[:, 0, 0])
    within_standard_errors(s_vv[:, interior], target[:, 1, 1])
    within_standard_errors(s_hv[:, interior].real, target[:, 0, 1])
    within_standard_errors(s_hv[:, interior].imag, 0.0)
    _, v_hh = two_sided_welch(samples.velocity[:, 0, 0], STATIONARY_DT, 512)
    within_standard_errors(v_hh[:, interior], target[:, 0, 0] / omega[interior] ** 2)


# ---------------------------------------------------------------------------------------
# Earthquake samples: modulation, wave passage, PEM convention
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def travelling():
    gm = GroundMotion.paper(coherence=0.6, apparent_velocity=1000.0)
    t = np.arange(0.0, 16.0, 0.01)
    return gm, t, gm.sample(t, FOUNDATIONS[[0, 3, 7]], 400, seed=5)


def test_foundation_k_is_foundation_1_shifted_by_its_lag(travelling):
    gm, t, samples = travelling
    for k, lag in enumerate(samples.lags):
        shifted = gm.sample(t - lag, [0.0], 400, seed=5)
        for quantity in ("acceleration", "velocity", "displacement"):
            here = samples[quantity][:, k]
            scale = np.abs(here).max()
            np.testing.assert_allclose(here, shifted[quantity][:, 0], rtol=0, atol=1e-12 * scale)
    assert samples.lags[-1] == pytest.approx(0.4)
    assert np.all(samples.acceleration[:, 2, :, t < 0.4] == 0.0)  # the wave has not arrived


def test_moving_positions_read_the_same_function():
    """Ground under a moving wheelset: lag max(x(t), 0)/ve per instant (docs/model.md §3 reading)."""
    gm = GroundMotion.paper(apparent_velocity=1000.0)
    t = np.arange(0.0, 12.0, 0.05)
    fixed = gm.sample(t, FOUNDATIONS[[0, 5]], 3, seed=4)
    still = gm.sample(t, np.repeat(FOUNDATIONS[[0, 5], None], t.size, axis=1), 3, seed=4)
    np.testing.assert_array_equal(still.acceleration, fixed.acceleration)
    wheelset = np.maximum(50.0 * t - 50.0, 0.0)[None, :]
    moving = gm.sample(t, wheelset, 3, seed=4)
    for j in (0, 40, 100, 200):
        at_rest = gm.sample(t[[j]], [wheelset[0, j]], 3, seed=4)
        np.testing.assert_allclose(moving.displacement[..., j], at_rest.displacement[..., 0], rtol=0, atol=1e-15)


def test_uniform_input_when_apparent_velocity_is_infinite():
    gm = GroundMotion.paper(apparent_velocity=math.inf)
    samples = gm.sample(np.arange(0, 10, 0.05), FOUNDATIONS, 3, seed=2)
    for k in range(1, FOUNDATIONS.size):
        np.testing.assert_array_equal(samples.displacement[:, k], samples.displacement[:, 0])


def test_modulated_variance_and_cross_covariance_eq9(travelling):
    """E[a_k(t)²] = ge(t − t_k)²·σ² and E[a_h a_v] = ge²·2∫ρ·sqrt(Shh·Svv) at every foundation."""
    gm, t, samples = travelling
    lateral, vertical = gm.lateral.variance(gm.band), gm.vertical.variance(gm.band)
    cross = 2 * gm.coherence * quad_sqrt_product(gm)
    for k, lag in enumerate(samples.lags):
        envelope2 = gm.modulation(t - lag) ** 2
        strong = envelope2 > 0.25
        a = samples.acceleration[:, k][:, :, strong] / np.sqrt(envelope2[strong])
        within_standard_errors((a[:, 0] ** 2).mean(axis=-1), lateral)
        within_standard_errors((a[:, 1] ** 2).mean(axis=-1), vertical)
        within_standard_errors((a[:, 0] * a[:, 1]).mean(axis=-1), cross)
        pick = np.searchsorted(t, [0.5, 2.0, 9.0, 14.0])  # the rise and the decay, pointwise
        within_standard_errors(samples.acceleration[:, k, 0, pick] ** 2, gm.modulation(t[pick] - lag) ** 2 * lateral)


def test_samples_match_direct_harmonic_sum_within_the_stated_bound(travelling):
    gm, t, samples = travelling
    series = gm.stationary_series(400, seed=5)
    assert series.error_bound <= 1e-6
    for k, lag in enumerate(samples.lags):
        envelope = gm.modulation(t - lag)
        for quantity, order in (("acceleration", 0), ("velocity", -1), ("displacement", -2)):
            exact = series.exact(t - lag, order)[:8].reshape(4, 2, -1) * envelope
            got = samples[quantity][:4, k]
            assert np.abs(got - exact).max() <= series.error_bound * np.abs(exact).max()


def test_velocity_and_displacement_are_harmonic_wise_integrals(travelling):
    """Where ge = 1 the PEM convention coincides with true integration: d/dt disp = vel, d/dt vel = acc."""
    gm, _, _ = travelling
    step = 1e-3
    t = np.arange(2.0, 6.0, step)  # inside tb ≤ t < tc, foundation at x = 0
    s = gm.sample(t, [0.0], 4, seed=5)
    centre = slice(1, -1)
    for integral, derivative in (("displacement", "velocity"), ("velocity", "acceleration")):
        difference = (s[integral][..., 2:] - s[integral][..., :-2]) / (2 * step)
        reference = s[derivative][..., centre]
        assert np.abs(difference - reference).max() < 5e-3 * np.abs(reference).max()


def test_earthquake_seeds_are_reproducible_across_batch_splits(travelling):
    gm, t, samples = travelling
    head = gm.sample(t, FOUNDATIONS[[0, 3, 7]], 3, seed=5)
    tail = gm.sample(t, FOUNDATIONS[[0, 3, 7]], 4, seed=5, first_sample=396)
    np.testing.assert_array_equal(head.acceleration, samples.acceleration[:3])
    np.testing.assert_array_equal(tail.displacement, samples.displacement[396:])
    other = gm.sample(t, FOUNDATIONS[[0, 3, 7]], 3, seed=6)
    assert not np.allclose(other.acceleration, head.acceleration)
    only = gm.sample(t, FOUNDATIONS[[0, 3, 7]], 3, seed=5, quantities=("velocity",))
    assert only.acceleration is None and only.displacement is None
    np.testing.assert_array_equal(only.velocity, head.velocity)
    buffer = {"acceleration": np.zeros_like(head.acceleration)}
    into = gm.sample(t, FOUNDATIONS[[0, 3, 7]], 3, seed=5, quantities=("acceleration",), out=buffer)
    assert into.acceleration is buffer["acceleration"]
    np.testing.assert_array_equal(into.acceleration, head.acceleration)


def test_sources_use_independent_streams():
    first = sample_generator(7, 0, EARTHQUAKE_STREAM).standard_normal(1000)
    second = sample_generator(7, 0, IRREGULARITY_STREAM).standard_normal(1000)
    assert abs(np.corrcoef(first, second)[0, 1]) < 5 / math.sqrt(1000)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(n_samples=0), "n_samples = 0: expected an integer >= 1"),
        (dict(seed=-1), "seed = -1"),
        (dict(seed=1.5), "seed = 1.5"),
        (dict(first_sample=-2), "first_sample = -2"),
        (dict(n_frequencies=1), "n_frequencies = 1"),
        (dict(quantities=("jerk",)), "quantities = "),
        (dict(t=np.zeros((2, 2))), "t: expected a 1-D array"),
        (dict(x_foundations=[0.0, math.nan]), "x_foundations"),
        (dict(x_foundations=np.zeros((2, 3))), "x_foundations"),
        (dict(tolerance=0.0), "tolerance = 0.0"),
    ],
)
def test_sample_bad_input(kwargs, pattern):
    args = dict(t=np.arange(5.0), x_foundations=[0.0], n_samples=2, seed=0) | kwargs
    with pytest.raises(InputError, match=pattern):
        GroundMotion.paper().sample(**args)


def test_warns_when_the_record_outlasts_the_line_period():
    gm = GroundMotion.paper()
    with pytest.warns(RuntimeWarning, match="repeat every"):
        gm.sample(np.arange(0.0, 30.0, 0.5), [0.0], 1, seed=0, n_frequencies=64)


# ---------------------------------------------------------------------------------------
# Track irregularities: PSD form
# ---------------------------------------------------------------------------------------


def test_irregularity_psd_band_and_eq10():
    track = TrackIrregularity("german_high")
    Omega = np.linspace(-3.0, 3.0, 601)
    s = track.psd_spatial(Omega)
    inside = (np.abs(Omega) >= track.band[0]) & (np.abs(Omega) <= track.band[1])
    np.testing.assert_array_equal(s[~inside], 0.0)
    np.testing.assert_allclose(s[inside], 0.5 * track.spectrum.one_sided(np.abs(Omega[inside])))
    V = 50.0
    assert track.time_band(V) == pytest.approx((track.band[0] * V, track.band[1] * V))
    omega = np.linspace(1.0, 200.0, 97)
    np.testing.assert_allclose(track.psd_time(omega, V), track.psd_spatial(omega / V) / V)
    # Eq. (10) keeps the variance: integrate in time frequency over the time band
    from scipy.integrate import quad

    for c in range(3):
        in_time = 2 * quad(lambda w: track.psd_time(np.array([w]), V)[0, c], *track.time_band(V), limit=400)[0]
        assert in_time == pytest.approx(track.variance()[c], rel=1e-9)


def test_irregularity_lines_carry_the_band_variance():
    track = TrackIrregularity("german_low")
    _, weights = track.spectral_lines(128)
    np.testing.assert_allclose(2 * weights.sum(axis=0), track.variance(), rtol=1e-10)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: TrackIrregularity("chinese"), r"^kind = 'chinese': expected one of"),
        (lambda: TrackIrregularity(band=(2.0, 1.0)), r"^band = \(2.0, 1.0\)"),
        (lambda: TrackIrregularity.from_dict({"kind": "german_high", "speed": 3}), r"^irregularity\.speed: unknown key; allowed kind, band$"),
        (lambda: TrackIrregularity.from_dict({"kind": "nope"}), r"^irregularity\.kind = 'nope': expected one of german_high, german_low$"),
        (lambda: TrackIrregularity().psd_time([1.0], 0.0), r"^V = 0.0: expected a finite number > 0$"),
        (lambda: TrackIrregularity().time_band(-50.0), "V = -50.0"),
        (lambda: TrackIrregularity().sample(0, 1), "n_samples = 0"),
        (lambda: TrackIrregularity().sample(2, -3), "seed = -3"),
        (lambda: TrackIrregularity().sample(2, 1).evaluate([0.0], derivative=-1), "derivative = -1"),
        (lambda: TrackIrregularity().sample(2, 1).evaluate([math.inf]), "finite"),
    ],
)
def test_irregularity_bad_input(call, pattern):
    with pytest.raises(InputError, match=pattern):
        call()


def test_irregularity_from_dict():
    assert TrackIrregularity.from_dict({}) == TrackIrregularity()
    assert TrackIrregularity.from_dict({"kind": "german_low", "band": [0.1, 2.0]}).band == (0.1, 2.0)


# ---------------------------------------------------------------------------------------
# Track irregularities: samples
# ---------------------------------------------------------------------------------------


def test_irregularity_sample_variances_and_independence():
    track = TrackIrregularity("german_high")
    profiles = track.sample(300, seed=3, n_frequencies=1024)
    x = np.linspace(-320.0, 800.0, 1500)
    for derivative in (0, 1, 2):
        values = profiles.evaluate(x, derivative)  # (n, 3, nx)
        within_standard_errors((values**2).mean(axis=-1), track.variance(derivative))
    r = profiles.evaluate(x)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        within_standard_errors((r[:, a] * r[:, b]).mean(axis=-1), 0.0)
    pointwise = profiles.exact(np.array([0.0, 211.3]))  # the direct sum, at single points
    within_standard_errors(pointwise**2, track.variance()[:, None])


def test_irregularity_welch_psd_in_space_and_time():
    track = TrackIrregularity("german_high")
    profiles = track.sample(160, seed=8)
    dx = 0.25
    x = np.arange(8000) * dx  # 2 km
    r = profiles.evaluate(x)
    Omega, s = two_sided_welch(r, dx, 1024)
    interior = (Omega > 0.2) & (Omega < 2.0)
    target = track.psd_spatial(Omega[interior]).T  # (3, nΩ)
    within_standard_errors(s[..., interior], target)
    V = 50.0  # the same profiles read in time by a wheelset at 180 km/h
    omega, s_time = two_sided_welch(r[:, 2], dx / V, 1024)
    within_standard_errors(s_time[:, interior], track.psd_time(omega[interior], V)[:, 2])


def test_wheelset_lag_relation_is_exact():
    track = TrackIrregularity("german_high")
    profiles = track.sample(5, seed=1)
    V, x0, dt = 50.0, 50.0, 0.01
    offsets = np.array([0.0, 2.5, 17.5, 20.0, 233.7])  # m behind the first wheelset
    t = np.arange(0.0, 12.0, dt)
    for derivative in (0, 1, 2):
        at_wheelsets = profiles.evaluate(V * t[None, :] - x0 - offsets[:, None], derivative)
        for q, offset in enumerate(offsets):
            delayed = profiles.evaluate(V * (t - offset / V) - x0, derivative)
            scale = np.abs(delayed).max()
            np.testing.assert_allclose(at_wheelsets[:, :, q], delayed, rtol=0, atol=1e-11 * scale)


def test_irregularity_interpolation_error_within_stated_bound():
    track = TrackIrregularity("german_high")
    for tolerance in (1e-4, 1e-6):
        profiles = track.sample(4, seed=9, tolerance=tolerance)
        assert profiles.error_bound <= tolerance
        x = np.random.default_rng(0).uniform(-400.0, 900.0, 3000)
        for derivative in (0, 1, 2):
            exact = profiles.exact(x, derivative)
            error = np.abs(profiles.evaluate(x, derivative) - exact).max(axis=-1)
            assert np.all(error <= profiles.error_bound * np.abs(exact).max(axis=-1))


def test_irregularity_seeds_and_tables_are_reproducible():
    track = TrackIrregularity()
    x = np.linspace(-300.0, 700.0, 2001)
    whole = track.sample(6, seed=4)
    part = track.sample(2, seed=4, first_sample=4)
    np.testing.assert_array_equal(whole.evaluate(x, 1)[4:], part.evaluate(x, 1))
    grown = track.sample(2, seed=4, first_sample=4)
    grown.evaluate([5000.0])  # tabulate a different, larger range first
    np.testing.assert_array_equal(grown.evaluate(x, 1), part.evaluate(x, 1))
    out = np.empty((6, 3) + x.shape)
    assert whole.evaluate(x, 2, out=out) is not None
    np.testing.assert_array_equal(out, whole.evaluate(x, 2))
    assert not np.allclose(track.sample(2, seed=5).evaluate(x), part.evaluate(x))


def test_float32_tables_give_the_float64_values_to_float32_rounding():
    # a run in single precision reads float32 tables: the FFT in complex64 and the interpolation in
    # float32 round at a few 1e-7 of the sup; a table or weight in the wrong place would be far off
    x = np.random.default_rng(0).uniform(-400.0, 900.0, 3000)
    track = TrackIrregularity("german_high")
    double, single = track.sample(4, seed=9), track.sample(4, seed=9, dtype=np.float32)
    for derivative in (0, 1, 2):
        reference, values = double.evaluate(x, derivative), single.evaluate(x, derivative)
        assert values.dtype == np.float32
        assert np.all(np.abs(values - reference).max(axis=-1) <= 2e-6 * np.abs(reference).max(axis=-1))
    gm = GroundMotion.paper(coherence=0.6, apparent_velocity=600.0)
    t = np.arange(0.0, 20.0, 0.01)
    double, single = gm.sample(t, [0.0, 100.0], 3, seed=2), gm.sample(t, [0.0, 100.0], 3, seed=2, dtype=np.float32)
    for quantity in ("acceleration", "velocity", "displacement"):
        reference, values = getattr(double, quantity), getattr(single, quantity)
        assert values.dtype == np.float32
        assert np.all(np.abs(values - reference).max(axis=-1) <= 2e-6 * np.abs(reference).max(axis=-1))
    with pytest.raises(InputError, match="float64 or float32"):
        HarmonicSeries(np.array([1.0, 2.0]), np.ones((1, 2)), np.ones((1, 2)), dtype=np.float16)


def test_quintic_hermite_weights_reproduce_quintics():
    rng = np.random.default_rng(2)
    coefficients = rng.normal(size=6)
    p = np.polynomial.Polynomial(coefficients)
    d1, d2 = p.deriv(1), p.deriv(2)
    u = np.linspace(0, 1, 11)
    w = _quintic_hermite_weights(u)
    interpolant = w[0] * p(0) + w[1] * d1(0) + w[2] * d2(0) + w[3] * p(1) + w[4] * d1(1) + w[5] * d2(1)
    np.testing.assert_allclose(interpolant, p(u), rtol=1e-12, atol=1e-12)


def test_harmonic_series_orders_are_derivatives_and_integrals():
    rng = np.random.default_rng(3)
    frequencies = 2.0 + 0.5 * np.arange(8)
    series = HarmonicSeries(frequencies, rng.normal(size=(2, 8)), rng.normal(size=(2, 8)))
    x = np.linspace(-3.0, 3.0, 61)
    step = 1e-5
    for order in (-2, -1, 0, 1):
        difference = (series.exact(x + step, order) - series.exact(x - step, order)) / (2 * step)
        np.testing.assert_allclose(difference, series.exact(x, order + 1), rtol=1e-6, atol=1e-6)



@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_harmonic_series_read_point_by_point_gives_the_same_values(dtype):
    rng = np.random.default_rng(4)
    rows = 2 * HarmonicSeries._ROW_BLOCK + 7  # several row blocks, the last one short
    frequencies = 1.0 + 0.25 * np.arange(40)
    series = HarmonicSeries(frequencies, rng.normal(size=(rows, 40)), rng.normal(size=(rows, 40)), dtype=dtype)
    x = rng.uniform(-50.0, 80.0, size=HarmonicSeries._POINT_BLOCK + 300)  # two point blocks
    by_row = series.interpolate(x, (0, 1, 2))
    by_point = series.interpolate_by_point(x, (0, 1, 2))
    for row_major, point_major in zip(by_row, by_point):
        assert point_major.shape == (x.size, rows) and point_major.dtype == dtype
        assert np.array_equal(point_major, row_major.T)
    assert np.abs(by_row[0] - series.exact(x, 0)).max() <= 10 * series.error_bound * np.abs(by_row[0]).max() + 1e-5

@pytest.mark.slow
def test_large_batch_pointwise_statistics_of_the_paper_earthquake():
    """2000 samples at all 8 foundations: pointwise variances and Eq. (9) covariance over the record."""
    gm = GroundMotion.paper(coherence=0.6, apparent_velocity=600.0)
    t = np.arange(0.0, 20.0, 0.05)
    samples = gm.sample(t, FOUNDATIONS, 2000, seed=21, quantities=("acceleration", "displacement"))
    omega, cells = gm.spectral_lines()
    displacement = 2 * np.sum(cells[:, 1, 1] / omega**4)
    lateral, cross = gm.lateral.variance(gm.band), 2 * gm.coherence * quad_sqrt_product(gm)
    for k, lag in enumerate(samples.lags):
        envelope2 = gm.modulation(t - lag) ** 2
        pick = np.flatnonzero(envelope2 > 0.05)[::5]
        a = samples.acceleration[:, k][..., pick]
        within_standard_errors(a[:, 0] ** 2, envelope2[pick] * lateral)
        within_standard_errors(a[:, 0] * a[:, 1], envelope2[pick] * cross)
        d = samples.displacement[:, k, 1, pick]
        within_standard_errors(d**2, envelope2[pick] * displacement)
