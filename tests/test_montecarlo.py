"""Monte Carlo against PEM, linearity, the steady start, reproducibility and bad input.

A reduced case keeps it fast (the "monte_carlo" small case of tests/conftest.py): locomotive + coach
on the seven-span bridge with 10 modes, the train entering the bridge 0.2 s after the start, 2 s of
record, Δt = 0.01 s (coarse: both methods integrate the same discrete system, so they must still agree).
"""

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
from scipy.stats import norm

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods import montecarlo_chunks
from tbsym.solve.engine.harmonic import independent_blocks
from tbsym.solve.excitation.inputs import IrregularityProfiles
from tbsym.solve.methods.montecarlo import run_mc_case, run_mc_checkpoints
from tbsym.solve.methods.montecarlo_chunks import chunk_inputs, chunk_plan, plan_case, run_chunk, run_width
from tbsym.solve.methods.montecarlo_statistics import chi_square_band, relative_half_width, samples_for_half_width
from tbsym.solve.methods.runner import run_pem_case

# the small cases take coarse steps on purpose
pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


@pytest.fixture(scope="module")
def case(small_case):
    return small_case("monte_carlo")


@pytest.fixture(scope="module")
def plan(case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan_case(case)


@pytest.fixture(scope="module")
def pem(case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pem_case(case)


@pytest.fixture(scope="module")
def mc(case, plan):
    return run_mc_case(case, 256, seed=11, plan=plan)


# ---------------------------------------------------------------- the confidence band itself


def test_chi_square_band_covers_a_known_sd_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    sigma, n, trials = 2.5, 10, 40000
    estimate = np.sqrt(np.mean((sigma * rng.standard_normal((trials, n))) ** 2, axis=1))
    lower, upper = chi_square_band(estimate, n)
    coverage = np.mean((lower <= sigma) & (sigma <= upper))
    assert coverage == pytest.approx(0.95, abs=0.005)
    # equal tails: the true SD is below and above the band equally often
    assert np.mean(sigma < lower) == pytest.approx(np.mean(sigma > upper), abs=0.005)


def test_chi_square_band_uses_the_chi_square_quantiles():
    from scipy.stats import chi2

    for n in (2, 10, 500, 5000):
        for level in (0.9, 0.95, 0.999):
            lower, upper = chi_square_band(1.0, n, level)
            tail = (1.0 - level) / 2.0
            assert lower == pytest.approx(math.sqrt(n / chi2.ppf(1.0 - tail, n)), rel=1e-12)
            assert upper == pytest.approx(math.sqrt(n / chi2.ppf(tail, n)), rel=1e-12)


def test_band_half_width_follows_one_over_root_2n_and_inverts():
    for n in (50, 500, 5000):  # the asymptotic width, with an O(1/N) correction
        assert relative_half_width(n) == pytest.approx(norm.ppf(0.975) / math.sqrt(2 * n), rel=2.5 / n)
    n = samples_for_half_width(0.01)
    assert relative_half_width(n) <= 0.01 < relative_half_width(n - 1)


# ---------------------------------------------------------------- PEM against Monte Carlo


def test_monte_carlo_and_pem_agree_within_the_confidence_band(pem, mc):
    assert mc.method == "monte_carlo" and mc.n_samples == 256 and mc.seed == 11
    assert mc.outputs == pem.outputs and mc.sources == pem.sources
    np.testing.assert_array_equal(mc.time, pem.time)
    # the same gravity mean (both a column of the run, in the engine's single precision)
    peak = np.abs(pem.mean).max(axis=1, keepdims=True)
    assert np.all(np.abs(mc.mean - pem.mean) <= 1e-4 * peak)
    sd_pem = np.sqrt(pem.all_variances())
    sd_mc = np.sqrt(mc.all_variances())
    # six times per source and output where the response matters, the start included; with a
    # Bonferroni level the whole family fails by chance with probability below 5 %
    checks = []
    for s in range(sd_pem.shape[0]):
        for o in range(sd_pem.shape[1]):
            live = np.flatnonzero(sd_pem[s, o] > 0.2 * sd_pem[s, o].max())
            steps = set(live[np.linspace(0, live.size - 1, 5).astype(int)]) | {int(sd_pem[s, o].argmax())}
            checks += [(s, o, step) for step in steps]
    level = 1.0 - 0.05 / len(checks)
    s, o, step = np.array(checks).T
    lower, upper = chi_square_band(sd_mc[s, o, step], mc.n_samples, level)
    inside = (lower <= sd_pem[s, o, step]) & (sd_pem[s, o, step] <= upper)
    assert inside.all(), [(mc.source_names[a], mc.outputs[b], mc.time[c]) for a, b, c in np.array(checks)[~inside]]
    # the stored 95 % band brackets the estimate and has the chi-square width
    assert np.all(mc.sd_lower <= sd_mc) and np.all(sd_mc <= mc.sd_upper)
    peak = sd_mc.max(axis=2, keepdims=True)
    width = (mc.sd_upper - mc.sd_lower) / 2
    np.testing.assert_allclose(width, relative_half_width(256) * sd_mc, rtol=1e-9, atol=1e-12 * peak.max())
    # combined = eq + irr per sample: its variance is close to the sum, not equal (sample cross term)
    combined, summed = mc.all_variances()[-1], mc.variance.sum(axis=0)
    assert not np.array_equal(combined, summed)
    assert np.max(np.abs(combined - summed)) < 0.3 * summed.max()


def test_the_sd_scales_exactly_with_the_earthquake_amplitude_and_leaves_the_irregularities_alone(small_case, case, plan):
    base = run_mc_case(case, 16, seed=4, plan=plan)
    louder = small_case("monte_carlo", excitation__earthquake__S0h=4.0 * 3.64e-4)
    # the same model (the intensity does not enter it): a second bridge build differs in rounding
    scaled = run_mc_case(louder, 16, seed=4, plan=plan.with_case(louder))
    eq, irr = case.sources.index("earthquake"), case.sources.index("irregularity")
    np.testing.assert_allclose(np.sqrt(scaled.variance[eq]), 2.0 * np.sqrt(base.variance[eq]), rtol=1e-12,
                               atol=1e-14 * np.sqrt(base.variance[eq]).max())
    # a column's arithmetic does not depend on the other columns: the irregularity part is untouched
    np.testing.assert_array_equal(scaled.variance[irr], base.variance[irr])


# ---------------------------------------------------------------- the input sets


def test_lagged_ground_samples_interpolate_within_the_cubic_error_bound(plan):
    inputs = chunk_inputs(plan, seed=5, first=3, count=4, width=64)
    ground = inputs.input_sets[0]
    t = plan.time
    x = np.array([0.0, 41.3, 104.0, 400.0, 733.0])  # m: foundations and ground under wheelsets past the bridge
    lags = plan.case.earthquake.lags(x)
    exact = plan.case.earthquake.sample(t, x, 4, seed=5, first_sample=3)  # lagged evaluation, no grid
    dt, omega_max = t[1] - t[0], plan.case.earthquake.band[1]
    for index, q in enumerate(("displacement", "velocity", "acceleration")):
        values = np.array([ground.at_lags(time, lags)[index] for time in t])  # (nt, points, 2, 64)
        assert not values[..., :3].any() and not values[..., 7:].any()  # padding around column 3…6
        reference = exact[q].transpose(3, 1, 2, 0)  # (nt, points, 2, samples)
        error = values[..., 3:7] - reference
        rms = np.sqrt(np.mean(reference**2))
        # a harmonic of frequency ω interpolated at fractional offset u errs by at most
        # |(u+1)u(u−1)(u−2)|/24·(ωΔt)⁴ ≤ 0.0234·(ωΔt)⁴ of its amplitude
        assert np.sqrt(np.mean(error**2)) <= 0.0234 * (omega_max * dt) ** 4 * rms
        assert np.sqrt(np.mean(error**2)) > 0.0  # the lags are not multiples of Δt


def test_chunk_columns_do_not_depend_on_the_run_width_or_on_their_neighbours(plan):
    narrow = chunk_inputs(plan, seed=5, first=3, count=4, width=64)
    wide = chunk_inputs(plan, seed=5, first=0, count=7, width=128)
    lags = np.array([[0.0, 0.0413, 0.1], [0.37, 0.5, 1.9]])  # s, any shape
    for t in (0.0, 0.013, 0.8, 1.995):
        for a, b in zip(narrow.input_sets[0].at_lags(t, lags), wide.input_sets[0].at_lags(t, lags)):
            assert a.shape == (2, 3, 2, 64) and b.shape == (2, 3, 2, 128)
            np.testing.assert_array_equal(a[..., 3:7], b[..., 3:7])
    x = plan.model.train.wheelset_x(0.7)
    narrow_track, wide_track = narrow.input_sets[1], wide.input_sets[1]
    generic = IrregularityProfiles(narrow_track.profiles, plan.case.speed).at(x)
    for a, b, c in zip(narrow_track.at(x), wide_track.at(x), generic):
        assert a.shape == (2, 12, 64) and not a[..., :3].any() and not a[..., 7:].any()
        np.testing.assert_array_equal(a[..., 3:7], b[..., 3:7])
        np.testing.assert_array_equal(a[..., 3:7], c)  # the values of the generic input set
    irr = slice(64 + 3, 64 + 7)
    np.testing.assert_array_equal(narrow.u0[:, irr], wide.u0[:, 128 + 3 : 128 + 7])
    np.testing.assert_array_equal(narrow.v0[:, irr], wide.v0[:, 128 + 3 : 128 + 7])


def test_samples_take_the_precision_of_the_run(plan):
    # single precision reads float32 tables (the loads are float32 anyway), double float64 ones:
    # the same samples to float32 rounding
    precisions = {}
    for precision in ("single", "double"):
        case = dataclasses.replace(plan.case, precision=precision)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            precisions[precision] = chunk_inputs(plan_case(case), seed=5, first=3, count=4, width=64).input_sets
    x = plan.model.train.wheelset_x(0.7)
    for kind, expected in (("single", np.float32), ("double", np.float64)):
        ground, track = precisions[kind]
        assert all(part.dtype == expected for part in ground.at_lags(0.8, np.array([0.0, 0.1])) + track.at(x))
    for single, double in ((precisions["single"][0].at_lags(0.8, np.array([0.0, 0.1])),
                            precisions["double"][0].at_lags(0.8, np.array([0.0, 0.1]))),
                           (precisions["single"][1].at(x), precisions["double"][1].at(x))):
        for a, b in zip(single, double):
            assert np.abs(a - b).max() <= 2e-6 * np.abs(b).max()


@pytest.mark.parametrize("background", [False, True])
def test_samples_read_ahead_along_the_run_equal_a_read_of_each_step_alone(plan, monkeypatch, background):
    from tbsym.solve.excitation import samples

    monkeypatch.setattr(samples, "READ_AHEAD_BYTES", 40_000)  # blocks of a few steps: many block edges
    inputs = chunk_inputs(plan, seed=5, first=3, count=4, width=64)
    ground, track = inputs.input_sets
    ground.read_in_background(background)
    track.read_in_background(background)
    assert ground._blocks.block_steps < plan.time.size and track._blocks.block_steps < plan.time.size
    lags = plan.case.earthquake.lags(plan.model.bridge.foundation_x)
    positions = plan.model.train.wheelset_x(plan.time)
    for index in list(range(plan.time.size)) + [5, 5, 2]:  # the march, then steps out of order
        t = plan.time[index]
        for ahead, alone in zip(ground.foundation_motion(t), ground.at_lags(t, lags)):
            np.testing.assert_array_equal(ahead, alone)
        alone = IrregularityProfiles(track.profiles, plan.case.speed).at(positions[index])
        for ahead, one in zip(track.at(positions[index]), alone):
            np.testing.assert_array_equal(ahead[..., 3:7], one)
    # a time or positions that are not a step of the run are read alone
    for ahead, alone in zip(ground.foundation_motion(0.0123), ground.at_lags(0.0123, lags)):
        np.testing.assert_array_equal(ahead, alone)
    assert track._blocks.values(positions[3] + 0.01) is None


def test_the_steady_gains_solved_beside_the_tables_are_those_solved_in_line(plan):
    from tbsym.solve.io.background import Background
    from tbsym.solve.methods.montecarlo_chunks import steady_gains

    for sampler, gains in zip(plan.samplers, plan.steady_gains):
        if sampler.steady_lines is None:
            assert gains is None
        else:
            np.testing.assert_array_equal(gains, steady_gains(plan, sampler.steady_lines))
    assert plan.bytes_per_run(64) > sum(g.nbytes for g in plan.steady_gains if g is not None)

    def singular():
        raise np.linalg.LinAlgError("singular matrix")

    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        Background(singular).result()


def test_a_block_read_in_the_background_that_fails_raises_at_the_step_that_needs_it():
    from tbsym.solve.excitation.samples import StepBlocks

    def read(first, stop):
        if first >= 6:
            raise RuntimeError(f"cannot read steps {first}…{stop - 1}")
        return [np.arange(first, stop, dtype=float)[:, None] * np.ones((1, 2))]

    blocks = StepBlocks(np.arange(10.0), read, bytes_per_step=2**30)  # one step per block
    blocks.background = True
    for step in range(6):
        np.testing.assert_array_equal(blocks.values(float(step))[0], [step, step])
    with pytest.raises(RuntimeError, match="steps 6…6"):
        blocks.values(6.0)


# ---------------------------------------------------------------- the steady start


def test_irregularity_samples_start_in_their_steady_state(small_case):
    # the train stays on rigid ground (it reaches the bridge at 1 s): the system is time-invariant and
    # the steady state of every spectral line rotates with e^{iω(t − t0)}
    case = small_case("monte_carlo", excitation__sources=["irregularity"], analysis__duration=0.6,
                      analysis__dt=0.002, train__lead_in=50.0, analysis__precision="double",
                      outputs__names=["locomotive.lateral_displacement", "locomotive.vertical_displacement",
                                      "locomotive.roll_displacement", "locomotive.pitch_displacement"])
    plan = plan_case(case)
    inputs = chunk_inputs(plan, seed=2, first=0, count=3, width=64)
    response = run_chunk(plan, inputs)[0]["irregularity"]  # (3, n_out, nt)
    n = plan.model.system.n_dof
    rows = [o.state_index() for o in plan.model.outputs]
    series = inputs.input_sets[0].profiles.series
    A = series.cos_amplitude.reshape(3, -1)  # (sample, component·line)
    B = series.sin_amplitude.reshape(3, -1)
    omega = np.tile(series.frequencies * case.speed, 3)
    predicted = np.empty_like(response)
    for j, t in enumerate(plan.time):
        c, s = np.cos(omega * (t - plan.time[0])), np.sin(omega * (t - plan.time[0]))
        rotated = np.hstack([A * c + B * s, B * c - A * s])  # z·e^{iωΔt} with z = A − iB
        predicted[:, :, j] = (plan.steady_gains[0][:n][rows] @ rotated.T).T
    # the steady state of the Newmark recurrence itself: stationary to rounding (and to the 1e-6
    # interpolation tolerance of the profiles), not just to the scheme's period error
    scale = np.abs(predicted).max(axis=2, keepdims=True)
    assert np.max(np.abs(response - predicted) / scale) < 1e-5
    # started from rest instead, the same samples are far off
    at_rest = run_chunk(plan, montecarlo_chunks.ChunkInputs(inputs.input_sets, 0 * inputs.u0, 0 * inputs.v0,
                                                            inputs.columns, inputs.count))[0]["irregularity"]
    assert np.max(np.abs(at_rest - predicted) / scale) > 0.3


def test_block_solve_of_the_steady_start_equals_the_full_solve(plan):
    from tbsym.solve.engine.harmonic import harmonic_steady_state

    system = plan.model.system
    contact = system.contact(0.0)
    matrices = system.matrices(contact)
    # off the bridge: blocks within each vehicle (its lateral and vertical planes) and one per mode
    blocks = independent_blocks(matrices.M, matrices.C, matrices.K)
    np.testing.assert_array_equal(np.sort(np.concatenate(blocks)), np.arange(system.n_dof))
    assert max(b.size for b in blocks) <= 15 and len(blocks) >= 2 * 2 + 10
    # recompute a few columns of the gains with one solve of the whole model
    irregularity = plan.sources.index("irregularity")
    nf = plan.samplers[irregularity].n_lines
    Omega = plan.case.irregularity.spectral_lines(nf)[0]
    picks = [3, nf + 700, 2 * nf + 2000]
    nv = system.n_vehicles
    r = np.zeros((nv, 4, 3, len(picks)), dtype=complex)
    for k, column in enumerate(picks):
        c, line = divmod(column, nf)
        r[:, :, c, k] = np.exp(1j * Omega[line] * contact.x)
    r = r.reshape(nv, 12, -1)
    omega = np.array([Omega[column % nf] for column in picks]) * plan.case.speed
    F = system.irregularity_load(matrices, r, r * 1j * omega, -r * omega**2)
    dt = plan.time[1] - plan.time[0]
    u = harmonic_steady_state(matrices.M, matrices.C, matrices.K, F, 2 / dt * np.tan(omega * dt / 2))[0]
    n = system.n_dof
    gains = plan.steady_gains[irregularity]
    half = gains.shape[1] // 2
    np.testing.assert_allclose(gains[:n, picks] + 1j * gains[:n, [half + p for p in picks]], u,
                               rtol=1e-10, atol=1e-12 * np.abs(u).max())


def test_the_gravity_column_gives_the_mean_response_of_a_separate_run(plan, mc):
    from tbsym.solve.methods.analysis import mean_response

    separate = mean_response(plan.model.system, plan.model.outputs, plan.time)  # double precision
    peak = np.abs(separate).max(axis=1, keepdims=True)
    assert np.all(np.abs(mc.mean - separate) <= 1e-4 * peak)  # the engine's product in float32
    exact = dataclasses.replace(plan, case=dataclasses.replace(plan.case, precision="double"))
    _, mean = run_chunk(exact, chunk_inputs(exact, seed=1, first=0, count=2, width=64))
    assert np.all(np.abs(mean - separate) <= 1e-12 * peak)


# ---------------------------------------------------------------- reproducibility


# slow: 25–63 s on the shared 2-core machine (four runs; 7 s with OPENBLAS_NUM_THREADS=1); the default
# run keeps a seed's bits (test_checkpoints_are_the_first_samples_of_the_run) and chunk independence
# (tests/test_mc_extremes.py, tests/test_spatial_montecarlo.py)
@pytest.mark.slow
def test_a_seeded_run_is_bit_for_bit_repeatable_and_chunk_independent(case, plan):
    reference = run_mc_case(case, 20, seed=7, plan=plan)
    again = run_mc_case(case, 20, seed=7, plan=plan)
    chunked = run_mc_case(case, 20, seed=7, chunk_size=7, plan=plan)
    np.testing.assert_array_equal(again.variance, reference.variance)
    np.testing.assert_array_equal(again.combined_variance, reference.combined_variance)
    np.testing.assert_array_equal(again.sd_lower, reference.sd_lower)
    # the same samples (bit for bit), their chunks' sums added in chunk order: rounding only
    for name in ("variance", "combined_variance", "sd_lower"):
        np.testing.assert_allclose(getattr(chunked, name), getattr(reference, name), rtol=1e-14, atol=0)
    np.testing.assert_array_equal(chunked.sample_max, reference.sample_max)
    assert chunked.attrs["n_chunks"] == 3 and reference.attrs["n_chunks"] == 1
    other_seed = run_mc_case(case, 20, seed=8, plan=plan)
    assert not np.allclose(other_seed.variance, reference.variance)


def test_checkpoints_are_the_first_samples_of_the_run(case, plan):
    runs = run_mc_checkpoints(case, [5, 20], seed=7, plan=plan)
    alone = run_mc_case(case, 5, seed=7, plan=plan)
    assert runs[5].n_samples == 5 and runs[20].n_samples == 20
    # the 5-sample run is 64 columns wide like the 20-sample run: the same bits
    assert run_width(5) == run_width(20)
    np.testing.assert_array_equal(runs[5].variance, alone.variance)
    assert not np.array_equal(runs[20].variance, alone.variance)


# ---------------------------------------------------------------- bad input and memory


@pytest.mark.parametrize("n_samples, seed, chunk, field", [
    (1, 0, None, "n_samples = 1"),
    (0, 0, None, "n_samples = 0"),
    (2.5, 0, None, "n_samples = 2.5"),
    (10, -1, None, "seed = -1"),
    (10, True, None, "seed = True"),
    (10, 0, 0, "chunk_size = 0"),
])
def test_bad_sample_count_seed_or_chunk_raise_input_error(case, plan, n_samples, seed, chunk, field):
    with pytest.raises(InputError, match=field):
        run_mc_case(case, n_samples, seed, chunk, plan=plan)


def test_a_small_memory_budget_chunks_automatically_and_an_oversized_chunk_is_refused(plan, monkeypatch):
    width = run_width(5000)
    assert chunk_plan(plan, 5000)[1] == width == montecarlo_chunks.MAX_RUN_SAMPLES
    budget = plan.bytes_per_run(width) + 10 * plan.bytes_per_sample()
    assert chunk_plan(plan, 5000, memory_budget=budget) == (10, width)
    assert chunk_plan(plan, 5000, memory_budget=1) == (1, width)
    assert chunk_plan(plan, 30, chunk_size=1000) == (30, 64)
    monkeypatch.setattr(montecarlo_chunks, "_available_memory", lambda: 10 * plan.bytes_per_sample())
    with pytest.raises(InputError, match="chunk_size = 500: .* GiB"):
        chunk_plan(plan, 5000, chunk_size=500)


# ---------------------------------------------------------------- the command


def test_tbsym_mc_writes_the_result_layout_with_samples_seed_and_band(tmp_path, capsys):
    case_file = tmp_path / "tiny.toml"
    case_file.write_text(
        '[case]\nname = "tiny"\n[bridge]\nn_modes = 6\n'
        '[train]\nvehicles = ["locomotive"]\nspeed_kmh = 180.0\nlead_in = 5.0\n'
        '[excitation]\nsources = ["earthquake"]\n'
        '[analysis]\nduration = 0.5\ndt = 0.005\n'
        '[outputs]\nnames = ["locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement"]\n'
    )
    out = tmp_path / "mc"
    format_before = warnings.formatwarning
    assert main(["mc", str(case_file), "--samples", "6", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    assert warnings.formatwarning is format_before
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "monte_carlo"
    assert summary["n_samples"] == 6 and summary["seed"] == 3
    assert summary["confidence_level"] == 0.95 and "chi-square" in summary["confidence_method"]
    from tbsym.solve.io.results import read_results

    data = read_results(out)
    assert {"sd_lower", "sd_upper", "sd", "mean"} <= set(data.data_vars)
    assert list(data["source"].values) == ["earthquake", "combined"]
    # bad input: exit code 2, one line, nothing written
    bad = tmp_path / "bad"
    assert main(["mc", str(case_file), "--samples", "1", "--seed", "3", "--out", str(bad)]) == 2
    assert "n_samples = 1" in capsys.readouterr().err
    assert not bad.exists()
