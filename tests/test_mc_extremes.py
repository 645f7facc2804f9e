"""Monte Carlo extremes (issue 9): every sample's maximum and minimum over time, the empirical
running-safety assessment with Wilson intervals, and PEM's Vanmarcke probabilities against it.

Two small cases (tests/conftest.py). The reproducibility checks use the two-source case of
tests/test_montecarlo.py ("monte_carlo": 2 s, Δt = 0.01 s) with a wheel load among its outputs (its
mean, the static load, must be in the extremes). The PEM-against-Monte-Carlo check uses the
irregularity-only case of tests/test_pem_train.py ("pem": locomotive + coach, 2 s, Δt = 3.5 ms) with a
derailment limit of 0.25 and an unloading limit of 0.2: not safety limits, but levels this mild
excitation reaches with probabilities of 0.1–0.3 per wheel, where 512 samples resolve them to about
±0.04.

What was measured (seed 5, 512 samples; see test_pem_lies_within_the_monte_carlo_intervals):
per-wheel P(Q/P > 0.25) and P(ΔP/P0 > 0.2) agree — 15 of the 16 wheel events have PEM inside
the 95 % Wilson interval, the other just outside. Vanmarcke is off for the threshold events of
the car-body accelerations, with the level at PEM's own expected maximum: P(|y| > b) 0.46 (PEM)
against 0.40 and 0.36 (MC), E[max |y|] 5 % and 4.5 % above the MC mean (z = +4.3 and +5.4); for
the wheel's lateral force E[max |Q|] is 2.6 % below (z = −4.1). The zero up-crossing counts of
the samples agree with Rice's ∫ν0 dt of PEM's moments within 2 % for all of them, so the error is
the first-passage approximation itself (4 and 11 zero up-crossings in the record for the
accelerations: few cycles), not the spectral moments. The threshold checks therefore use an
honest tolerance (0.12 in probability, 7 % in E[max]) rather than the interval.
"""

from __future__ import annotations

import copy
import json
import math
import warnings

import numpy as np
import pytest
from scipy.stats import norm

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.post.assessment import assess, sample_extremes, wilson_interval
from tbsym.solve.post.assessment_files import ASSESSMENT_FILE
from tbsym.solve.model.assessment_spec import Assessment, contact_output_name
from tbsym.solve.post.assessment_text import assessment_lines
from tbsym.solve.config.case import load_case
from tbsym.solve.post.assessment_compare import compare_assessments, comparison_lines
from tbsym.solve.methods.montecarlo import run_mc_case, run_mc_checkpoints
from tbsym.solve.methods.montecarlo_chunks import chunk_inputs, plan_case, run_chunk, run_width
from tbsym.solve.io.results import RandomResponse, read_results, to_dataset, write_results
from tbsym.solve.methods.runner import run_pem_case

WHEEL_LOAD = "vehicle1.w11L.vertical_force"
SEED = 7


# the small cases take coarse steps on purpose
pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


# ---------------------------------------------------------------------------------------
# The extremes of the samples
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def two_sources(small_case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outputs = small_case.table("monte_carlo")["outputs"]["names"]
        case = small_case("monte_carlo", outputs__names=outputs + [WHEEL_LOAD])
        plan = plan_case(case)
        runs = run_mc_checkpoints(case, [5, 20], seed=SEED, plan=plan)
        chunked = run_mc_case(case, 20, seed=SEED, chunk_size=7, plan=plan)
    return case, plan, runs, chunked


def parabola_peaks(records: np.ndarray) -> np.ndarray:
    """The largest of the end values and of the vertices of the parabolas fitted (np.polyfit)
    through every interior local maximum of each record and its neighbours: (…,) of (…, nt)."""
    from scipy.signal import find_peaks

    flat = records.reshape(-1, records.shape[-1])
    peaks = np.empty(flat.shape[0])
    for row, record in enumerate(flat):
        best = max(record[0], record[-1])
        for k in find_peaks(record, plateau_size=1)[0]:
            if 0 < k < record.size - 1:
                a, b, c = np.polyfit([-1.0, 0.0, 1.0], record[k - 1:k + 2], 2)
                best = max(best, c - b * b / (4 * a) if a < 0 else record[k])
        peaks[row] = best
    return peaks.reshape(records.shape[:-1])


def test_a_harmonic_sampled_at_the_steps_peaks_between_them_as_the_parabola_says():
    from tbsym.solve.methods.montecarlo_statistics import peak_between_steps

    phases = np.linspace(0.0, 1.0, 41)[:, None]
    for step, bound in ((0.3, 2e-4), (0.7, 5.5e-3), (1.5, 0.099)):  # ωΔt, the parabola's worst error
        steps = np.arange(-int(2.5 / step) - 1, int(2.5 / step) + 2)  # one peak, anywhere between two steps
        records = 2.0 + np.cos(step * (steps[None, :] + phases))
        discrete = records.max(axis=1)
        refined = peak_between_steps(records)
        assert np.max(np.abs(refined - 3.0)) <= bound
        if step < 1.0:  # the step values alone fall short by up to 1 − cos(ωΔt/2)
            assert np.max(3.0 - discrete) == pytest.approx(1 - np.cos(step / 2), rel=2e-3)
            assert np.max(np.abs(refined - 3.0)) < 0.1 * np.max(3.0 - discrete)
    parabola = -((np.arange(9.0) - 4.3) ** 2)[None, :]  # exact for a parabola, zero at its vertex
    assert peak_between_steps(parabola)[0] == pytest.approx(0.0, abs=1e-12)
    assert peak_between_steps(np.array([[3.0, 2.0, 1.0]]))[0] == 3.0  # an end value stays as it is


def test_sample_extremes_are_the_peaks_of_the_sample_histories(two_sources):
    """Samples 7…11 integrated as one chunk (at the run's width): their extremes over time of the
    mean plus the response to each source and to both are the peaks of those histories between
    the steps (np.polyfit through each local maximum and its neighbours), and reach beyond the
    largest step values."""
    _, plan, runs, chunked = two_sources
    first, count = 7, 5
    histories, mean = run_chunk(plan, chunk_inputs(plan, SEED, first, count, run_width(20)))
    eq, irr = histories["earthquake"], histories["irregularity"]
    expected = np.stack([mean + eq, mean + irr, mean + (eq + irr)])  # (source + combined, sample, out, nt)
    high, low = parabola_peaks(expected).transpose(0, 2, 1), -parabola_peaks(-expected).transpose(0, 2, 1)
    scale = np.abs(expected).max(axis=(1, 3))[:, :, None]
    for run in (runs[20], chunked):
        # np.polyfit's vertex and the closed form round differently where a peak is nearly flat
        assert np.max(np.abs(run.sample_max[:, :, first:first + count] - high) / scale) <= 1e-6
        assert np.max(np.abs(run.sample_min[:, :, first:first + count] - low) / scale) <= 1e-6
    assert np.all(high >= expected.max(axis=3).transpose(0, 2, 1)) and np.any(high > expected.max(axis=3).transpose(0, 2, 1))
    # the static wheel load is in them: the extremes of P straddle P0, those of the random parts 0
    k = runs[20].outputs.index(WHEEL_LOAD)
    static = runs[20].mean[k, 0]
    assert static > 1e4
    assert np.all(runs[20].sample_min[:, k] < static) and np.all(runs[20].sample_max[:, k] > static)
    assert np.all(runs[20].sample_max < np.abs(runs[20].mean).max(axis=1)[None, :, None]
                  + 10 * np.sqrt(runs[20].all_variances().max(axis=2))[:, :, None])


def test_sample_extremes_do_not_depend_on_the_chunking_or_the_checkpoint(two_sources):
    _, _, runs, chunked = two_sources
    assert chunked.attrs["n_chunks"] == 3 and runs[20].attrs["n_chunks"] == 1
    assert runs[20].sample_max.shape == (3, len(runs[20].outputs), 20)
    np.testing.assert_array_equal(chunked.sample_max, runs[20].sample_max)
    np.testing.assert_array_equal(chunked.sample_min, runs[20].sample_min)
    np.testing.assert_array_equal(runs[5].sample_max, runs[20].sample_max[:, :, :5])
    np.testing.assert_array_equal(runs[5].sample_min, runs[20].sample_min[:, :, :5])
    # the combined response is not the source extremes added
    assert not np.array_equal(runs[20].sample_max[2], runs[20].sample_max[0] + runs[20].sample_max[1])


def test_sample_extremes_round_trip_through_results_nc(two_sources, tmp_path):
    _, _, runs, _ = two_sources
    mc = runs[20]
    write_results(mc, tmp_path / "mc")
    data = read_results(tmp_path / "mc")
    assert data["sample_max"].dims == ("source", "output", "sample")
    np.testing.assert_array_equal(data["sample"].values, np.arange(20))
    np.testing.assert_array_equal(data["sample_max"].values, mc.sample_max)
    np.testing.assert_array_equal(data["sample_min"].values, mc.sample_min)
    assert list(data["source"].values) == ["earthquake", "irregularity", "combined"]
    # PEM-shaped results have no sample dimension; malformed extremes are refused
    pem_like = RandomResponse(time=mc.time, sources=mc.sources, outputs=mc.outputs, units=mc.units,
                              variance=mc.variance, mean=mc.mean, method="pem")
    assert "sample" not in to_dataset(pem_like).dims
    base = dict(time=mc.time, sources=mc.sources, outputs=mc.outputs, units=mc.units, variance=mc.variance,
                mean=mc.mean, method="monte_carlo", n_samples=20)
    for extra, message in (({"sample_max": mc.sample_max}, "go together"),
                           ({"sample_max": mc.sample_max[:, :, :5], "sample_min": mc.sample_min[:, :, :5]},
                            "sample_max has shape"),
                           ({"sample_max": mc.sample_min, "sample_min": mc.sample_max}, "below sample_min")):
        with pytest.raises(ValueError, match=message):
            RandomResponse(**base, **extra)


# ---------------------------------------------------------------------------------------
# The empirical assessment on hand-made extremes
# ---------------------------------------------------------------------------------------


def test_wilson_interval_is_the_score_interval_by_hand_and_scipys():
    from scipy.stats import binomtest

    z = norm.ppf(0.975)
    for k, n in ((0, 20), (7, 20), (20, 20), (130, 512), (3, 5000)):
        centre = (k + z * z / 2) / (n + z * z)
        half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
        assert wilson_interval(k, n) == pytest.approx((centre - half, centre + half), rel=1e-12, abs=1e-15)
        for level in (0.95, 0.999):
            reference = binomtest(k, n).proportion_ci(confidence_level=level, method="wilson")
            assert wilson_interval(k, n, level) == pytest.approx((reference.low, reference.high), rel=1e-12, abs=1e-15)


def synthetic_monte_carlo(exceed: dict[tuple[int, str], tuple[set, set]], n=40, static=7.0e4, c=0.8, u=0.6,
                          extra=None):
    """A Monte Carlo-shaped result with wheel outputs whose sample extremes exceed in the given
    samples: ``exceed[(vehicle, wheel)] = (derailing samples, unloading samples)``; ``extra``:
    name → (maxima, minima) of further outputs."""
    outputs, maxima, minima = [], [], []
    for (vehicle, wheel), (derailing, unloading) in exceed.items():
        in_derailing = np.isin(np.arange(n), list(derailing))
        in_unloading = np.isin(np.arange(n), list(unloading))
        outputs += [contact_output_name(vehicle, wheel, k) for k in
                    ("vertical_force", "lateral_force", "derailment_margin")]
        maxima += [np.full(n, 1.3 * static), np.full(n, 0.1 * static),
                   np.where(in_derailing, 0.01 * static, -0.01 * static)]
        minima += [np.where(in_unloading, (1 - u) * static * 0.99, (1 - u) * static * 1.01),
                   np.full(n, -0.1 * static), np.full(n, -1.2 * c * static)]
    means = [static, 0.0, -c * static] * len(exceed)
    for name, (high, low) in (extra or {}).items():
        outputs.append(name)
        maxima.append(high)
        minima.append(low)
        means.append(0.0)
    nt = 11
    high, low = np.array(maxima)[None].repeat(2, 0), np.array(minima)[None].repeat(2, 0)
    return RandomResponse(
        time=np.linspace(0.0, 1.0, nt), sources=("irregularity",), outputs=tuple(outputs),
        units=tuple("N" for _ in outputs), variance=np.full((1, len(outputs), nt), 1e6),
        mean=np.array(means)[:, None].repeat(nt, 1), method="monte_carlo", n_samples=n, seed=1,
        sample_max=high, sample_min=low,
    )


def test_empirical_assessment_counts_the_samples_per_wheel_vehicle_and_train():
    n = 40
    exceed = {(0, "w11L"): ({1, 2, 3}, {5}), (0, "w11R"): ({3, 4}, set()), (1, "w21R"): ({9}, {5, 6})}
    rng = np.random.default_rng(2)
    peak = rng.uniform(1.0, 3.0, n)
    mc = synthetic_monte_carlo(exceed, n, extra={"bridge.lateral_displacement": (0.5 * peak, -peak)})
    report = assess(to_dataset(mc), Assessment(vehicles=(0, 1), thresholds={"bridge.lateral_displacement": 2.0}),
                    points={})
    assert report["method"] == "monte_carlo" and report["n_samples"] == n
    wheel = report["vehicles"]["1"]["wheels"]["w11L"]
    assert (wheel["p_derailment"], wheel["n_p_derailment"]) == (3 / n, 3)
    assert wheel["p_derailment_ci"] == list(wilson_interval(3, n))
    assert (wheel["p_unloading"], wheel["n_p_unloading"]) == (1 / n, 1)
    assert wheel["static_load_N"] == 7.0e4
    vehicle = report["vehicles"]["1"]["p_derailment"]
    # samples {1, 2, 3} ∪ {3, 4}: four, not five (the event of sample 3 counts once)
    assert (vehicle["n_any_wheel"], vehicle["any_wheel"]) == (4, 4 / n)
    assert (vehicle["max_over_wheels"], vehicle["wheel"]) == (3 / n, "w11L")
    assert report["vehicles"]["2"]["p_unloading"]["n_any_wheel"] == 2
    train = report["train"]
    assert train["p_derailment"]["n_any_wheel"] == 5 and train["p_unloading"]["n_any_wheel"] == 2  # {5} ∪ {5, 6}
    assert train["p_derailment"]["wheel"] == "vehicle 1 w11L"
    row = report["thresholds"]["bridge.lateral_displacement"]
    assert row["n_p_exceed"] == int(np.sum(peak > 2.0))  # max |y| is the minimum's magnitude here
    assert row["expected_maximum"] == pytest.approx(peak.mean(), rel=1e-12)
    assert row["expected_maximum_se"] == pytest.approx(peak.std(ddof=1) / math.sqrt(n), rel=1e-12)
    lines = "\n".join(assessment_lines(report))
    assert "Monte Carlo, 40 samples, 95 % Wilson intervals" in lines
    assert "P(Q/P > 0.8 during the run), vehicle 1: any wheel 0.1 [" in lines and "(4 of 40 samples)" in lines
    assert "bridge.lateral_displacement: P(|y| > 2 N) = " in lines
    # a Monte Carlo result has no PSDs: comfort is left out with a note, not an error
    with_comfort = assess(to_dataset(mc), Assessment(comfort=True), points={})
    assert "comfort" not in with_comfort and any("no ride comfort" in note for note in with_comfort["notes"])


# ---------------------------------------------------------------------------------------
# PEM against Monte Carlo
# ---------------------------------------------------------------------------------------

N_SAMPLES = 512
LIMITS = {"derailment_limit": 0.25, "unloading_limit": 0.2, "comfort": False}
THRESHOLD_OUTPUTS = ("vehicle1.w12L.lateral_force", "locomotive.vertical_acceleration",
                     "locomotive.lateral_acceleration")


@pytest.fixture(scope="module")
def side_by_side(small_case):
    """PEM and 512 Monte Carlo samples of the irregularity case; the thresholds at PEM's own
    expected maxima (there P(max > b) is moderate, about 0.4–0.5)."""
    case = small_case(excitation__sources=["irregularity"], assessment=LIMITS)
    pem = run_pem_case(case)
    mc = run_mc_case(case, N_SAMPLES, seed=5)
    probe = assess(to_dataset(pem), Assessment(**LIMITS, thresholds=dict.fromkeys(THRESHOLD_OUTPUTS, 1.0)), {})
    levels = {name: row["expected_maximum"] for name, row in probe["thresholds"].items()}
    assessment = Assessment(**LIMITS, thresholds=levels)
    pem_report, mc_report = (assess(to_dataset(r), assessment, case.points) for r in (pem, mc))
    return pem, mc, pem_report, mc_report, compare_assessments(pem_report, mc_report)


def test_pem_lies_within_the_monte_carlo_intervals(side_by_side):
    """Per wheel, P(Q/P > c) and P(ΔP/P0 > u): PEM inside the 99.9 % Wilson interval of every
    event (a gross error in PEM's events, barrier or mean would miss by far more) and inside the
    95 % interval for most (the misses are chance: 16 correlated events)."""
    _, mc, _, mc_report, comparison = side_by_side
    wheel_rows = [r for r in comparison["rows"] if r["kind"] in ("p_derailment", "p_unloading")
                  and "any wheel" not in r["scope"]]
    assert len(wheel_rows) == 16
    assert all(0.05 < r["pem"] < 0.9 for r in wheel_rows)  # moderate: the check has power
    for r in wheel_rows:
        low, high = wilson_interval(r["n_exceeded"], N_SAMPLES, level=0.999)
        assert low <= r["pem"] <= high, r
    assert sum(r["pem_in_ci"] for r in wheel_rows) >= 13
    # one source: the combined extremes are the source's
    np.testing.assert_array_equal(mc.sample_max[0], mc.sample_max[1])
    # the report's fractions are the counts of the stored extremes
    dataset = to_dataset(mc)
    maxima, _ = sample_extremes(dataset, [contact_output_name(0, "w12L", "derailment_margin")])
    assert mc_report["vehicles"]["1"]["wheels"]["w12L"]["n_p_derailment"] == int(np.sum(maxima > 0.0))


def test_any_wheel_lies_within_pems_bounds_and_below_the_independence_approximation(side_by_side):
    """The exact Monte Carlo "any wheel" fraction lies between PEM's max-over-wheels and union
    bounds; the independence approximation overstates it by far, because the two wheels of an axle
    share the axle's lateral force with opposite signs (their derailment events nearly exclude each
    other) and the axles of a bogie move together."""
    *_, comparison = side_by_side
    rows = {r["kind"]: r for r in comparison["rows"] if r["scope"] == "vehicle 1 any wheel"}
    for kind in ("p_derailment", "p_unloading"):
        row = rows[kind]
        assert row["bounds_meet_ci"]
        assert row["pem"] > row["mc_ci"][1] + 0.1  # independent wheels: 0.86 against 0.53 measured


def test_threshold_probabilities_and_expected_maxima_agree_to_vanmarckes_accuracy(side_by_side):
    """At the level of PEM's own E[max |y|]: P(|y| > b) within 0.12 and E[max |y|] within 7 % of
    Monte Carlo (module notes: Vanmarcke is off by up to 0.1 and 5 % here, beyond the sampling
    error, for the car-body accelerations). The MC mean of the maxima has about 1 % SE."""
    *_, comparison = side_by_side
    for name in THRESHOLD_OUTPUTS:
        rows = {r["kind"]: r for r in comparison["rows"] if r["scope"] == name}
        p, m = rows["p_exceed"], rows["expected_maximum"]
        assert 0.2 < p["pem"] < 0.8 and abs(p["pem"] - p["mc"]) < 0.12, p
        assert abs(m["pem"] / m["mc"] - 1.0) < 0.07, m
        assert m["mc_se"] < 0.015 * m["mc"]
    text = "\n".join(comparison_lines(comparison))
    assert "PEM (Vanmarcke) against Monte Carlo (512 samples, 95 % intervals)" in text
    assert "vehicle 1 any wheel" in text and "E[max |y|]" in text


def test_comparison_is_a_pure_function_that_refuses_mismatched_reports(side_by_side):
    _, _, pem_report, mc_report, comparison = side_by_side
    before = json.dumps(pem_report, sort_keys=True), json.dumps(mc_report, sort_keys=True)
    again = compare_assessments(json.loads(json.dumps(pem_report)), json.loads(json.dumps(mc_report)))  # as read back
    assert again == json.loads(json.dumps(comparison))
    assert (json.dumps(pem_report, sort_keys=True), json.dumps(mc_report, sort_keys=True)) == before
    other = copy.deepcopy(mc_report)
    other["derailment_limit"] = 0.8
    with pytest.raises(InputError, match="derailment_limit = 0.25 \\(PEM\\) and 0.8 \\(Monte Carlo\\)"):
        compare_assessments(pem_report, other)
    with pytest.raises(InputError, match="Monte Carlo assessment: method = 'pem'"):
        compare_assessments(pem_report, pem_report)
    # an event PEM puts outside the interval is reported so
    shifted = copy.deepcopy(pem_report)
    shifted["vehicles"]["1"]["wheels"]["w11L"]["p_derailment"] = 0.99
    row = next(r for r in compare_assessments(shifted, mc_report)["rows"]
               if r["scope"] == "vehicle 1 w11L" and r["kind"] == "p_derailment")
    assert not row["pem_in_ci"] and row["pem"] == 0.99


# ---------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_tbsym_mc_writes_and_prints_the_empirical_assessment(tmp_path, capsys):
    case_file = tmp_path / "tiny.toml"
    case_file.write_text(
        '[case]\nname = "tiny"\n[bridge]\nn_modes = 6\n'
        '[train]\nvehicles = ["locomotive"]\nspeed_kmh = 180.0\nlead_in = 5.0\n'
        '[excitation]\nsources = ["irregularity"]\n'
        '[analysis]\nduration = 0.5\ndt = 0.0035\n'
        '[outputs]\nnames = ["locomotive.lateral_acceleration"]\n'
        '[assessment]\nderailment_limit = 0.25\n'
        '[assessment.thresholds]\n"locomotive.lateral_acceleration" = 0.1\n'
    )
    out = tmp_path / "mc"
    assert main(["mc", str(case_file), "--samples", "8", "--seed", "3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Monte Carlo, 8 samples, 95 % Wilson intervals" in printed
    assert "P(Q/P > 0.25 during the run), vehicle 1: any wheel" in printed
    assert "locomotive.lateral_acceleration: P(|y| > 0.1 m/s^2) = " in printed
    assert "(and 24 wheel-force outputs of the assessment, in results.nc)" in printed
    stored = json.loads((out / ASSESSMENT_FILE).read_text())
    assert stored["method"] == "monte_carlo" and stored["n_samples"] == 8
    assert len(stored["vehicles"]["1"]["wheels"]) == 8
    data = read_results(out)
    assert data.sizes["sample"] == 8
    # the stored report is the assessment of the stored result
    again = assess(data, load_case(str(case_file)).assessment, points={})
    assert stored["vehicles"] == json.loads(json.dumps(again["vehicles"]))
    assert stored["thresholds"] == json.loads(json.dumps(again["thresholds"]))
    assert main(["mc", str(case_file), "--samples", "8", "--seed", "3", "--out", str(out), "--quiet",
                 "--overwrite"]) == 0
    assert "P(Q/P" not in capsys.readouterr().out
