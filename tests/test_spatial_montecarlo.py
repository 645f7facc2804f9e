"""Monte Carlo of spatially varying ground motion (issue 9): PEM against Monte Carlo for an
incoherent case with soft soil under two piers, the sampled inputs, streams and bad input.

The small case of tests/conftest.py ("pem"), earthquake only, Δt = 0.01 s (coarse, but both methods
integrate the same discrete system), on a PEM grid fine enough to be exact at the sampling
error of the ensemble. Luco–Wong incoherence α = 2e-3 s/m (across a 64 m span γ = 0.66 at
5 rad/s, 0.0014 at 20 rad/s), ρ = 0.5 lateral–vertical coupling, wave passage at 500 m/s, and a soft site
(lower soil frequency, more damping, 1.5 times the intensity) under the two middle piers
(foundations 3 and 4, at 168 m and 232 m on either side of the monitored midpoint at 200 m).
A second case has the train cross a two-span 48 m bridge (front from the left abutment at t = 0
to 52 m past the right one at 2 s) with the soft site under the right abutment, so that the
ground before, on and past the bridge all enter (past it the free field repeats the last
foundation's process, as in PEM).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.excitation.coherency import SpatialGroundMotion
from tbsym.solve.methods.montecarlo import run_mc_case
from tbsym.solve.methods.montecarlo_chunks import chunk_inputs, plan_case
from tbsym.solve.excitation.samples import SpatialGroundSamples
from tbsym.solve.methods.montecarlo_statistics import chi_square_band, relative_half_width
from tbsym.solve.methods.runner import run_pem_case

SOFT_SITE = {"foundations": [3, 4], "S0h": 1.5 * 3.64e-4, "omega_gh": 9.0, "zeta_gh": 0.8}
INCOHERENT = {"coherency": {"model": "luco_wong", "alpha": 2e-3}, "sites": [SOFT_SITE], "truncation": 1e-6}
# 512 samples: the 99 % band of the SD is ±8 %, narrow enough that the wave-passage SDs (a factor
# 1.2 to 3.7 below the incoherent ones at the bridge) fall outside it, wide enough that a correct
# ensemble is inside it at nearly every time.
N_SAMPLES = 512
LEVEL = 0.99
CROSSING_SITE = dict(SOFT_SITE, foundations=[2])
CROSSING = {"coherency": {"model": "luco_wong", "alpha": 2e-3}, "sites": [CROSSING_SITE], "truncation": 1e-6}
CROSSING_OUTPUTS = ["locomotive.lateral_displacement", "locomotive.vertical_displacement",
                    "bridge_midpoint.lateral_displacement"]


@pytest.fixture(scope="module")
def earthquake_case(small_case):
    """``earthquake_case(sources=("earthquake",), **table)``: the small PEM case of tests/conftest.py
    at Δt = 0.01 s on a finer grid, wave passage at 500 m/s, ρ = 0.5, plus ``table``."""
    def build(sources=("earthquake",), **table):
        return small_case(
            excitation__sources=list(sources),
            excitation__earthquake={"apparent_velocity": 500.0, "coherence": 0.5, **table},
            analysis__dt=0.01,
            grid__n_base=24,
            grid__points_per_halfwidth=1.0,
        )
    return build


@pytest.fixture(scope="module")
def crossing_case(small_case):
    """``crossing_case(**table)``: the train crosses a 2 × 24 m bridge within the record (ve = 300 m/s)."""
    def build(**table):
        return small_case(
            excitation__sources=["earthquake"],
            excitation__earthquake={"apparent_velocity": 300.0, "coherence": 0.5, **table},
            bridge__spans=[24.0, 24.0],
            bridge__n_modes=6,
            train__lead_in=0.0,
            outputs__names=CROSSING_OUTPUTS,
            analysis__dt=0.01,
            grid__n_base=24,
            grid__points_per_halfwidth=1.0,
        )
    return build


# the small cases take coarse steps on purpose
pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


@pytest.fixture(scope="module")
def case(earthquake_case):
    return earthquake_case(**INCOHERENT)


@pytest.fixture(scope="module")
def plan(case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan_case(case)


def band_statistics(pem_sd, mc_sd, n_samples, level=LEVEL):
    """Per output: the fraction of the (live) time points where PEM's SD is inside the MC band;
    the MC SD at PEM's peak time and the MC max-SD, each minus PEM's max-SD, in standard errors
    σ/sqrt(2N) of an SD estimate. The first is a standard normal; the second is biased upwards
    for a flat SD curve (the largest of many noisy points)."""
    lower, upper = chi_square_band(mc_sd, n_samples, level)
    live = pem_sd > 1e-3 * pem_sd.max(axis=-1, keepdims=True)  # g_e(0) = 0: the first steps are at rest
    inside = (pem_sd >= lower) & (pem_sd <= upper) & live
    fraction = inside.sum(axis=-1) / live.sum(axis=-1)
    peak = pem_sd.max(axis=-1)
    standard_error = peak / math.sqrt(2 * n_samples)
    at_peak = np.take_along_axis(mc_sd, pem_sd.argmax(axis=-1)[..., None], axis=-1)[..., 0]
    return fraction, (at_peak - peak) / standard_error, (mc_sd.max(axis=-1) - peak) / standard_error


# ---------------------------------------------------------------- PEM against Monte Carlo


@pytest.mark.parametrize("build, table, seed, checked", [
    ("earthquake_case", INCOHERENT, 3, "bridge_midpoint."),
    ("crossing_case", CROSSING, 5, "locomotive."),
], ids=["paper-bridge-soft-piers", "train-crossing-soft-abutment"])
@pytest.mark.slow
def test_pem_lies_in_the_monte_carlo_band_for_an_incoherent_case_with_soft_soil(request, build, table, seed, checked):
    build = request.getfixturevalue(build)  # the case builder fixture of that name
    case = build(**table)
    pem = run_pem_case(case)
    mc = run_mc_case(case, N_SAMPLES, seed=seed)
    assert mc.attrs["earthquake_input"] == pem.attrs["earthquake_input"] == "spatially varying (2N x 2N)"
    assert relative_half_width(N_SAMPLES, LEVEL) < 0.085
    pem_sd, mc_sd = np.sqrt(pem.variance[0]), np.sqrt(mc.variance[0])
    fraction, peak_in_se, max_in_se = band_statistics(pem_sd, mc_sd, N_SAMPLES)
    assert fraction.min() >= 0.9 and fraction.mean() >= 0.95, fraction
    assert np.all(np.abs(peak_in_se) < 3.5) and np.all(np.abs(max_in_se) < 3.5), (peak_in_se, max_in_se)
    # the criterion has teeth: the same case without incoherence and sites is outside the band
    coherent = np.sqrt(run_pem_case(build()).variance[0])
    rows = [i for i, name in enumerate(pem.outputs) if name.startswith(checked)]
    coherent_fraction, _, coherent_max = band_statistics(coherent[rows], mc_sd[rows], N_SAMPLES)
    assert coherent_fraction.mean() < 0.5 and np.all(np.abs(coherent_max) > 5.0), (coherent_fraction, coherent_max)


@pytest.mark.slow
def test_pem_and_monte_carlo_agree_for_both_sources_at_4096_samples(earthquake_case):
    """Earthquake (incoherent, soft sites) with track irregularity: per source and combined, the
    ±2.8 % band at 99 %."""
    case = earthquake_case(("earthquake", "irregularity"), **INCOHERENT)
    pem = run_pem_case(case)
    n = 4096
    mc = run_mc_case(case, n, seed=21)
    pem_sd, mc_sd = np.sqrt(pem.all_variances()), np.sqrt(mc.all_variances())  # (source + combined, out, t)
    fraction, peak_in_se, max_in_se = band_statistics(pem_sd, mc_sd, n)
    assert fraction.min() >= 0.9 and fraction.mean() >= 0.95, fraction
    assert np.all(np.abs(peak_in_se) < 3.5), peak_in_se
    # the irregularity responses (wheel forces above all) are nearly stationary: their MC max is the
    # largest of many nearly independent noisy points (the largest of 100 standard normals is
    # +2.5 on average; +3.7 SE measured at seed 21 while the SD at PEM's peak time is within 2.8 SE,
    # and the time-mean SD ratio within 0.5 %), hence the one-sided allowance
    assert np.all((max_in_se > -3.5) & (max_in_se < 5.0)), max_in_se


# ---------------------------------------------------------------- the sampled inputs


def test_foundation_inputs_are_the_spatial_samples_read_at_their_lags(case, plan):
    """Foundation f's columns are sample i of SpatialGroundMotion.sample (same seed and stream):
    g_e(t − t_f)·x_f(t − t_f), to the cubic interpolation error; the ground past the bridge reads
    the last foundation's process at its own lag; padding columns are zero."""
    spatial = case.spatial_earthquake
    inputs = chunk_inputs(plan, seed=5, first=3, count=4, width=64)
    ground = inputs.input_sets[0]
    assert isinstance(ground, SpatialGroundSamples)
    t = plan.time
    exact = spatial.sample(t, 4, seed=5, first_sample=3)  # (4, N, 2, nt), lagged evaluation, no grid
    past = 0.9  # s: a lag past the right abutment's 0.8 s
    beyond = spatial.stationary().sample(t - past, 4, seed=5, first_sample=3)  # x_f(t − τ), no g_e
    dt, omega_max = t[1] - t[0], spatial.band[1]
    for index, q in enumerate(("displacement", "velocity", "acceleration")):
        values = np.array([ground.foundation_motion(time)[index] for time in t])  # (nt, N, 2, 64)
        assert not values[..., :3].any() and not values[..., 7:].any()  # sample i in column i mod 64
        reference = exact[q].transpose(3, 1, 2, 0)
        rms = np.sqrt(np.mean(reference**2))
        error = np.sqrt(np.mean((values[..., 3:7] - reference) ** 2))
        assert 0.0 < error <= 0.0234 * (omega_max * dt) ** 4 * rms  # the bound of a cubic at ωΔt
        # ground points at the right abutment and one lagging by `past`
        x = np.array([plan.model.bridge.foundation_x[-1], past * ground.apparent_velocity])
        free = np.array([ground.beyond_motion(time, x)[index] for time in t])
        assert free.shape == (t.size, 2, 2, 64)
        np.testing.assert_array_equal(free[:, 0], values[:, -1])  # at t_N: the last foundation itself
        last = beyond[q][:, -1].transpose(2, 1, 0) * spatial.modulation(t - past)[:, None, None]
        assert np.sqrt(np.mean((free[:, 1, :, 3:7] - last) ** 2)) <= 0.0234 * (omega_max * dt) ** 4 * rms


def test_chunk_columns_and_runs_do_not_depend_on_the_chunking(case, plan):
    narrow = chunk_inputs(plan, seed=5, first=3, count=4, width=64)
    wide = chunk_inputs(plan, seed=5, first=0, count=7, width=128)
    for time in (0.0, 0.013, 0.8, 1.995):
        for a, b in zip(narrow.input_sets[0].foundation_motion(time), wide.input_sets[0].foundation_motion(time)):
            np.testing.assert_array_equal(a[..., 3:7], b[..., 3:7])
    whole = run_mc_case(case, 10, seed=7, plan=plan)
    chunked = run_mc_case(case, 10, seed=7, chunk_size=4, plan=plan)
    assert chunked.attrs["n_chunks"] == 3
    # the same samples bit for bit; their chunks' sums added in chunk order: rounding only
    np.testing.assert_allclose(chunked.variance, whole.variance, rtol=1e-14, atol=0)
    np.testing.assert_allclose(chunked.sd_upper, whole.sd_upper, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(chunked.sample_max, whole.sample_max)
    assert not np.allclose(run_mc_case(case, 10, seed=8, plan=plan).variance, whole.variance)


# ---------------------------------------------------------------- full coherence


def test_a_fully_coherent_table_is_the_wave_passage_monte_carlo_sample_for_sample(earthquake_case):
    plain = earthquake_case()
    reference = run_mc_case(plain, 8, seed=4)
    for table in ({"coherency": "wave_passage"}, {"truncation": 1e-4}):
        spatial = earthquake_case(**table)
        assert spatial.spatial_earthquake is not None
        assert not isinstance(chunk_inputs(plan_case(spatial), 4, 0, 2, 64).input_sets[0], SpatialGroundSamples)
        mc = run_mc_case(spatial, 8, seed=4)
        assert mc.attrs["earthquake_input"] == "spatially varying (2N x 2N)"
        assert reference.attrs["earthquake_input"] == "wave passage"
        np.testing.assert_array_equal(mc.variance, reference.variance)


def test_full_coherence_through_the_2n_sampler_is_one_process_read_with_the_wave(earthquake_case):
    """γ ≡ 1 as a Luco–Wong model with α = 0 takes the 2N × 2N path: every foundation's process is
    then the same x (to round-off of the eigen factor), and foundation f at t + t_f repeats
    foundation 0 at t, at rest until t_f: the wave-passage input of the paper."""
    case = earthquake_case(coherency={"model": "luco_wong", "alpha": 0.0})
    assert not case.spatial_earthquake.is_fully_coherent  # not recognised as such: the general path
    ground = chunk_inputs(plan_case(case), seed=2, first=0, count=3, width=64).input_sets[0]
    assert isinstance(ground, SpatialGroundSamples)
    for history in ground.histories:  # (N, nt, 2, count)
        assert np.abs(history - history[:1]).max() <= 1e-6 * np.abs(history).max()
    lags = case.spatial_earthquake.lags()
    for time in (0.05, 0.3, 0.79, 1.1):
        at_rest = ground.foundation_motion(time)[2][:, :, :3][lags >= time]
        assert at_rest.size == 0 or not at_rest.any()
        first = ground.foundation_motion(time)[2][0, :, :3]
        for f, lag in enumerate(lags):
            later = ground.foundation_motion(time + lag)[2][f, :, :3]
            np.testing.assert_allclose(later, first, rtol=0, atol=1e-5 * np.abs(first).max())
    assert np.abs(ground.foundation_motion(1.1)[2][:, :, :3]).min(axis=0).max() > 0.0


# ---------------------------------------------------------------- bad input


class BoxCoherency:
    """γ = 1 within 70 m, 0 beyond: not a positive semi-definite kernel of the distance (foundations
    at 0, 40 and 104 m: each coherent with the middle one, not with each other)."""

    def __call__(self, distance, omega):
        d = np.asarray(distance)
        return np.broadcast_to((d < 70.0).astype(float), (np.size(omega),) + d.shape).copy()


def test_bad_input_is_refused_with_the_same_messages(case, plan):
    with pytest.raises(InputError, match="n_samples = 1"):
        run_mc_case(case, 1, seed=0, plan=plan)
    with pytest.raises(InputError, match="seed = -1"):
        run_mc_case(case, 4, seed=-1, plan=plan)
    spatial = case.spatial_earthquake
    box = dataclasses.replace(case, spatial_earthquake=SpatialGroundMotion(spatial.base, spatial.foundation_x,
                                                                           BoxCoherency()))
    with pytest.raises(InputError, match=r"not positive semi-definite at omega = [\d.]+ rad/s: smallest eigenvalue -"):
        run_mc_case(box, 4, seed=0)


def test_tbsym_mc_runs_a_spatial_case_and_refuses_bad_coherency(tmp_path, capsys):
    text = (
        '[case]\nname = "tiny"\n[bridge]\nn_modes = 6\n'
        '[train]\nvehicles = ["locomotive"]\nspeed_kmh = 180.0\nlead_in = 5.0\n'
        '[excitation]\nsources = ["earthquake"]\n'
        '[excitation.earthquake]\napparent_velocity = 500.0\n{coherency}\n'
        '[[excitation.earthquake.sites]]\nfoundations = [3, 4]\nomega_gh = 9.0\n'
        '[analysis]\nduration = 0.5\ndt = 0.005\n'
        '[outputs]\nnames = ["bridge_midpoint.vertical_displacement"]\n'
    )
    good = tmp_path / "good.toml"
    good.write_text(text.format(coherency='coherency = { model = "harichandran_vanmarcke" }'))
    out = tmp_path / "mc"
    assert main(["mc", str(good), "--samples", "4", "--seed", "1", "--out", str(out), "--quiet"]) == 0
    from tbsym.solve.io.results import read_results

    assert read_results(out).attrs["earthquake_input"] == "spatially varying (2N x 2N)"
    bad = tmp_path / "bad.toml"
    bad.write_text(text.format(coherency='coherency = { model = "harichandran_vanmarcke", A = 1.5 }'))
    assert main(["mc", str(bad), "--samples", "4", "--seed", "1", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "excitation.earthquake.coherency" in err and "A = 1.5" in err and "Traceback" not in err
    assert not (tmp_path / "no").exists()
