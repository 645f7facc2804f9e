"""Running safety and ride comfort (issue 9): the [assessment] table, first-passage probabilities of
Q/P and ΔP/P0 on synthetic results against Vanmarcke's closed forms by hand, the Q/P ⇔ margin
equivalence against sampled Gaussian forces, comfort of a flat PSD against a hand integration,
and `tbsym run` writing and printing it all.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ndtr

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.post.assessment import SPERLING_RECORD_LENGTH, assess, output_moments
from tbsym.solve.post.assessment_files import ASSESSMENT_FILE, write_assessment
from tbsym.solve.model.assessment_spec import DEFAULT_DERAILMENT_LIMIT, DEFAULT_UNLOADING_LIMIT, Assessment, contact_output_name
from tbsym.solve.post.assessment_text import assessment_lines
from tbsym.solve.post.comfort import comfort_reaction
from tbsym.solve.io.results import RandomResponse, to_dataset

SMALL = {"bridge": {"n_modes": 6}, "train": {"vehicles": ["locomotive", "coach"]}}  # for small_case


# ---------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------


def test_defaults_are_the_leading_vehicle_and_the_cited_limits(small_case):
    assessment = small_case(SMALL).assessment
    assert assessment == Assessment()
    assert assessment.vehicles == (0,)
    assert (assessment.derailment_limit, assessment.unloading_limit) == (0.8, 0.6)
    assert (DEFAULT_DERAILMENT_LIMIT, DEFAULT_UNLOADING_LIMIT) == (0.8, 0.6)
    assert assessment.comfort and assessment.enabled and assessment.thresholds == {}
    assert len(assessment.contact_outputs()) == 8 * 3
    assert assessment.contact_outputs()[0] == "vehicle1.w11L.vertical_force"


def test_a_full_table_with_quoted_and_dotted_threshold_keys(small_case):
    assessment = small_case(SMALL, assessment={
        "vehicles": [2, 1], "derailment_limit": 1.0, "unloading_limit": 0.65, "comfort": False,
        "thresholds": {
            "bridge_midpoint.vertical_displacement": 0.02,  # a quoted TOML key
            "vehicle2": {"w21R": {"lateral_force": 40000}},  # unquoted: nested tables
        },
    }).assessment
    assert assessment.vehicles == (1, 0)
    assert (assessment.derailment_limit, assessment.unloading_limit, assessment.comfort) == (1.0, 0.65, False)
    assert assessment.thresholds == {"bridge_midpoint.vertical_displacement": 0.02,
                                     "vehicle2.w21R.lateral_force": 40000.0}


def test_disabled_assessment_has_no_vehicles(small_case):
    assessment = small_case(SMALL, assessment={"enabled": False, "vehicles": [1, 2]}).assessment
    assert not assessment.enabled and assessment.vehicles == ()
    assert Assessment(enabled=False).vehicles == ()


def test_bad_assessment_fields_are_listed_on_one_line(small_case):
    with pytest.raises(InputError) as caught:
        small_case(SMALL, assessment={
            "vehicles": [3], "derailment_limit": float("nan"), "unloading_limit": 1.0, "colour": "red",
            "comfort": "yes", "thresholds": {"tender.lateral_acceleration": 1.0,
                                             "bridge_midpoint.vertical_displacement": float("inf")},
        })
    message = str(caught.value)
    assert "\n" not in message and "7 invalid field(s)" in message
    for fragment in (
        "assessment.vehicles: 3 is not a vehicle of the train; expected 1..2",
        "assessment.derailment_limit = nan: expected a finite number > 0",
        "assessment.unloading_limit = 1.0: expected a number in (0, 1)",
        "assessment.colour: unknown key",
        "assessment.comfort = 'yes': expected true or false",
        "assessment.thresholds.tender.lateral_acceleration: unknown output",
        "assessment.thresholds.bridge_midpoint.vertical_displacement = inf: expected a finite number > 0",
    ):
        assert fragment in message


@pytest.mark.parametrize("table, fragment", [
    ({"derailment_limit": 0}, "assessment.derailment_limit = 0: expected a finite number > 0"),
    ({"unloading_limit": -0.1}, "assessment.unloading_limit = -0.1: expected a number in (0, 1)"),
    ({"vehicles": [1, 1]}, "assessment.vehicles = [1, 1]: expected a list of distinct vehicle numbers"),
    ({"vehicles": 1}, "assessment.vehicles = 1: expected a list"),
    ({"thresholds": {"bridge_midpoint.vertical_displacement": -1}}, "= -1: expected a finite number > 0"),
    # a contact output of a vehicle that is not assessed is not an output of the case
    ({"thresholds": {"vehicle2.w11L.lateral_force": 1e4}}, "vehicle2.w11L.lateral_force: unknown output"),
    ({"enabled": 1}, "assessment.enabled = 1: expected true or false"),
])
def test_bad_assessment_field(small_case, table, fragment):
    with pytest.raises(InputError, match="small.toml") as caught:
        small_case(SMALL, assessment=table)
    assert fragment in str(caught.value)


def test_assessment_rejects_bad_values_when_built_directly():
    for kwargs, fragment in (({"unloading_limit": 1.5}, "assessment.unloading_limit = 1.5: expected a number in (0, 1)"),
                             ({"derailment_limit": math.inf}, "derailment_limit = inf"),
                             ({"vehicles": (-1,)}, "vehicles = (-1,)"),
                             ({"thresholds": {"x": 0.0}}, "thresholds.x = 0.0")):
        with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
            Assessment(**kwargs)


# ---------------------------------------------------------------------------------------
# Synthetic results: stationary narrow-band Gaussian outputs with constant means
# ---------------------------------------------------------------------------------------

CENTRE, HALF_WIDTH = 10.0, 2.0  # rad/s, the triangular PSD's centre and half-width
OMEGA = np.linspace(0.0, 20.0, 2001)  # nodes on the triangle's kinks (8, 10, 12 rad/s)
SHAPE = np.clip(1.0 - np.abs(OMEGA - CENTRE) / HALF_WIDTH, 0.0, None)  # S0 = 1
SHAPE_VARIANCE = 2.0 * HALF_WIDTH  # λ0 = 2·S0·b of the unit triangle


def triangle_moments(centre=CENTRE, half_width=HALF_WIDTH):
    """ν0 (Hz) and q of the triangular PSD by hand: λ0 = 2S0b, λ1 = 2S0bω_c, λ2 = 2S0(ω_c²b + b³/6)."""
    omega2_squared = centre**2 + half_width**2 / 6.0
    return math.sqrt(omega2_squared) / (2 * math.pi), math.sqrt(1.0 - centre**2 / omega2_squared)


def vanmarcke_upper(r, nu0, q, duration):
    """Vanmarcke's single-barrier probability for a stationary process in its stationary state."""
    q_e = q**1.2
    alpha = nu0 * (1.0 - math.exp(-math.sqrt(2 * math.pi) * q_e * r)) / (math.exp(r * r / 2) - 1.0)
    return 1.0 - ndtr(r) * math.exp(-alpha * duration)


def vanmarcke_double(r, nu0, q, duration):
    q_e = q**1.2
    alpha = 2 * nu0 * (1.0 - math.exp(-math.sqrt(math.pi / 2) * q_e * r)) / (math.exp(r * r / 2) - 1.0)
    return 1.0 - (2 * ndtr(r) - 1.0) * math.exp(-alpha * duration)


def synthetic_result(outputs: dict, duration=20.0, nt=2001, psd_every=100, units=None, omega=OMEGA):
    """A PEM-shaped RandomResponse: ``outputs`` maps name → (mean (nt,) or number, variance, psd
    shape (nω,) or (nω, ntp) on ``omega``); the PSD snapshots carry the shape scaled to the variance."""
    t = np.linspace(0.0, duration, nt)
    psd_time = t[::psd_every]
    names = list(outputs)
    mean = np.array([np.broadcast_to(np.asarray(outputs[n][0], dtype=float), t.shape) for n in names])
    variance = np.array([np.full(nt, outputs[n][1]) for n in names])[None]
    psd = []
    for name in names:
        _, var, shape = outputs[name]
        shape = np.asarray(shape, dtype=float)
        if shape.ndim == 1:
            shape = np.repeat(shape[:, None], psd_time.size, axis=1)
        area = 2.0 * np.trapezoid(shape, omega, axis=0)
        psd.append(shape * np.where(area > 0, var / np.where(area > 0, area, 1.0), 0.0))
    return RandomResponse(
        time=t, sources=("irregularity",), outputs=tuple(names),
        units=units or tuple("N" if "force" in n or "margin" in n else "m/s^2" for n in names),
        variance=variance, mean=mean, method="pem", omega=omega, psd_time=psd_time, psd=np.array(psd)[None],
        wall_time_s=0.1, attrs={"n_columns": 1, "n_steps": nt - 1},
    )


def wheel_outputs(vehicle, wheel, static, sd_p, sd_q, sd_d, c=0.8, shape=SHAPE):
    """P, Q, D of one wheel: means P0, 0 and −c·P0 (consistent), the given SDs (N)."""
    return {
        contact_output_name(vehicle, wheel, "vertical_force"): (static, sd_p**2, shape),
        contact_output_name(vehicle, wheel, "lateral_force"): (0.0, sd_q**2, shape),
        contact_output_name(vehicle, wheel, "derailment_margin"): (-c * static, sd_d**2, shape),
    }


@pytest.fixture(scope="module")
def safety_case():
    static = 7.0e4
    wheels = {"w11L": (9.0e3, 1.2e4, static * 0.8 / 3.0), "w11R": (1.1e4, 1.4e4, static * 0.8 / 2.6)}
    outputs = {}
    for wheel, (sd_p, sd_q, sd_d) in wheels.items():
        outputs |= wheel_outputs(0, wheel, static, sd_p, sd_q, sd_d)
    response = synthetic_result(outputs)
    assessment = Assessment(thresholds={"vehicle1.w11L.lateral_force": 2.5 * 1.2e4})
    return static, wheels, response, assess(to_dataset(response), assessment, points={})


def test_moments_from_the_variance_and_the_kept_psd_shape(safety_case):
    _, _, response, _ = safety_case
    name = "vehicle1.w11L.derailment_margin"
    t, moments, mean = output_moments(to_dataset(response), [name])
    nu0, q = triangle_moments()
    np.testing.assert_allclose(moments.lambda0[0], response.variance[0, 2], rtol=1e-12)
    np.testing.assert_allclose(moments.zero_upcrossing_rate, nu0, rtol=1e-5)
    np.testing.assert_allclose(moments.bandwidth, q, rtol=1e-4)
    np.testing.assert_allclose(mean, -0.8 * 7.0e4)
    assert t[-1] == 20.0


def test_derailment_and_unloading_probabilities_match_vanmarcke_by_hand(safety_case):
    static, wheels, _, report = safety_case
    nu0, q = triangle_moments()
    vehicle = report["vehicles"]["1"]
    expected = {}
    for wheel, (sd_p, sd_q, sd_d) in wheels.items():
        row = vehicle["wheels"][wheel]
        # D = Q − 0.8·P has mean −0.8·P0: the barrier 0 lies 0.8·P0/σ_D standard deviations above
        p_derail = vanmarcke_upper(0.8 * static / sd_d, nu0, q, 20.0)
        # P below (1 − 0.6)·P0: 0.6·P0/σ_P standard deviations below the mean
        p_unload = vanmarcke_upper(0.6 * static / sd_p, nu0, q, 20.0)
        assert row["p_derailment"] == pytest.approx(p_derail, rel=2e-4)
        assert row["p_unloading"] == pytest.approx(p_unload, rel=2e-4)
        assert row["static_load_N"] == static
        assert row["max_sd_Q_over_P0"] == pytest.approx(sd_q / static, rel=1e-12)
        assert row["max_sd_dP_over_P0"] == pytest.approx(sd_p / static, rel=1e-12)
        assert row["max_mean_dP_over_P0"] == pytest.approx(0.0, abs=1e-12)
        expected[wheel] = p_derail
    assert 1e-3 < expected["w11L"] < expected["w11R"] < 0.5  # probabilities the test can tell apart
    combined = vehicle["p_derailment"]
    assert combined["wheel"] == "w11R" and combined["max_over_wheels"] == pytest.approx(expected["w11R"], rel=2e-4)
    independent = 1 - (1 - expected["w11L"]) * (1 - expected["w11R"])
    assert combined["independent_wheels"] == pytest.approx(independent, rel=2e-4)
    assert combined["union_bound"] == pytest.approx(expected["w11L"] + expected["w11R"], rel=2e-4)
    assert report["train"]["p_derailment"]["wheel"] == "vehicle 1 w11R"
    assert sorted(vehicle["wheels_without_contact_outputs"]) == sorted(
        ["w12L", "w12R", "w21L", "w21R", "w22L", "w22R"])


def test_threshold_probability_and_expected_maximum_by_hand(safety_case):
    _, _, _, report = safety_case
    nu0, q = triangle_moments()
    row = report["thresholds"]["vehicle1.w11L.lateral_force"]
    sigma = 1.2e4
    assert row["p_exceed"] == pytest.approx(vanmarcke_double(2.5, nu0, q, 20.0), rel=2e-4)
    # E[max |y|] = ∫_0^∞ P(max |y| > b) db of the same closed form
    by_hand = sigma * quad(lambda r: vanmarcke_double(max(r, 1e-9), nu0, q, 20.0), 0.0, 12.0, limit=200)[0]
    assert row["expected_maximum"] == pytest.approx(by_hand, rel=2e-3)
    assert row["unit"] == "N"


def test_report_lines_and_json(safety_case, tmp_path):
    _, _, _, report = safety_case
    lines = assessment_lines(report)
    derail = next(line for line in lines if line.strip().startswith("P(Q/P > 0.8"))
    assert "vehicle 1" in derail and "wheel w11R" in derail and "max over wheels" in derail
    assert "union bound" in derail
    assert any(line.strip().startswith("P(ΔP/P0 > 0.6") for line in lines)
    assert any("vehicle1.w11L.lateral_force: P(|y| > 30000 N)" in line for line in lines)
    path = write_assessment(report, tmp_path)
    assert path.name == ASSESSMENT_FILE
    stored = json.loads(path.read_text())
    assert stored["vehicles"]["1"]["p_derailment"]["wheel"] == "w11R"
    assert [p.name for p in tmp_path.iterdir()] == [ASSESSMENT_FILE]  # no temporary left behind
    write_assessment(None, tmp_path)
    assert not path.exists()


def test_psd_shape_is_interpolated_in_time_and_empty_snapshots_are_skipped():
    """Snapshots every 100 steps with a centre moving from 8 to 12 rad/s, the first one empty."""
    t = np.linspace(0.0, 20.0, 2001)
    snapshots = t[::100]
    centres = np.linspace(8.0, 12.0, snapshots.size)
    shapes = np.clip(1.0 - np.abs(OMEGA[:, None] - centres[None, :]) / HALF_WIDTH, 0.0, None)
    shapes[:, 0] = 0.0  # a start from rest
    response = synthetic_result({"vehicle1.w11L.lateral_force": (0.0, 4.0, shapes)})
    _, moments, _ = output_moments(to_dataset(response), ["vehicle1.w11L.lateral_force"])
    by_hand = np.array([triangle_moments(c) for c in centres[1:]])
    expected_nu0 = np.interp(t, snapshots[1:], by_hand[:, 0])  # held before the first non-empty one
    expected_q = np.interp(t, snapshots[1:], by_hand[:, 1])
    np.testing.assert_allclose(moments.zero_upcrossing_rate[0], expected_nu0, rtol=1e-5)
    np.testing.assert_allclose(moments.bandwidth[0], expected_q, rtol=2e-4)


def test_inconsistent_margin_mean_is_reported():
    outputs = wheel_outputs(0, "w11L", 7.0e4, 9e3, 1.2e4, 2e4, c=0.9)  # D formed with c = 0.9
    report = assess(to_dataset(synthetic_result(outputs)), Assessment(), points={})
    assert any("warning: vehicle 1: the mean of derailment_margin" in note for note in report["notes"])
    assert any("note: warning" in line for line in assessment_lines(report))


def test_disabled_assessment_reports_nothing(safety_case):
    _, _, response, _ = safety_case
    report = assess(to_dataset(response), Assessment(enabled=False))
    assert not report["enabled"] and "vehicles" not in report
    assert assessment_lines(report) == []


# ---------------------------------------------------------------------------------------
# Q/P > c ⇔ D = Q − c·P > 0, checked with sampled correlated Gaussian forces
# ---------------------------------------------------------------------------------------


def test_ratio_exceedance_at_one_instant_is_the_gaussian_tail_of_the_margin():
    rng = np.random.default_rng(11)
    static, sd_p, sd_q, rho, c = 6.0e4, 1.2e4, 1.8e4, -0.5, 0.8
    normals = rng.standard_normal((2, 2_000_000))
    P = static + sd_p * normals[0]
    Q = 1.0e4 + sd_q * (rho * normals[0] + math.sqrt(1 - rho**2) * normals[1])
    sd_d = math.sqrt(sd_q**2 + c**2 * sd_p**2 - 2 * c * rho * sd_q * sd_p)
    p = float(ndtr((1.0e4 - c * static) / sd_d))
    p_ratio = np.mean((Q / P > c) & (P > 0)) + np.mean((P <= 0) & (Q > c * P))
    assert np.mean(P <= 0) < 1e-5
    assert p_ratio == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / P.size))
    # the first-order (linearised) SD of Q/P would give another probability
    sd_linear = math.sqrt(sd_q**2 + (1.0e4 / static) ** 2 * sd_p**2 - 2 * (1.0e4 / static) * rho * sd_q * sd_p) / static
    linear = float(ndtr((1.0e4 / static - c) / sd_linear))
    assert abs(linear - p) > 20 * math.sqrt(p * (1 - p) / P.size)


def test_ratio_first_passage_against_sampled_force_histories():
    """Q/P over a run of sampled stationary Gaussian Q(t), P(t) with the PSD shape of a lightly
    damped oscillator (lines at multiples of Δω with Gaussian coefficients: exactly Gaussian and
    periodic), against the assessment's first passage of D = Q − c·P."""
    rng = np.random.default_rng(5)
    c, dt, n_time, n = 0.8, 0.02, 2048, 3000
    static, sd_p, sd_q, rho = 8.0e4, 1.0e4, 1.4e4, -0.6
    d_omega = 2 * math.pi / (n_time * dt)  # a period of 41 s covers the 20 s run
    k = np.arange(1, int(40.0 / d_omega))
    lines = k * d_omega
    shape = 1.0 / ((10.0**2 - lines**2) ** 2 + (2 * 0.05 * 10.0 * lines) ** 2)  # ω_n = 10 rad/s, ζ = 0.05
    share = shape / shape.sum()  # each line's share of a unit variance

    def process():
        coefficients = np.zeros((n, n_time // 2 + 1), dtype=complex)
        normals = rng.standard_normal((2, n, k.size))
        coefficients[:, k] = np.sqrt(share) * (normals[0] - 1j * normals[1])
        return (np.fft.irfft(coefficients, n=n_time, axis=1) * n_time / 2)[:, :1001]  # 0 ... 20 s

    x, y = process(), process()
    P = static + sd_p * x
    Q = sd_q * (rho * x + math.sqrt(1 - rho**2) * y)
    assert P.min() > 0  # so that Q/P > c is the event counted, no lift-off
    exceeded = np.any(Q / P > c, axis=1)
    p_mc = exceeded.mean()
    sd_d = math.sqrt(sd_q**2 + c**2 * sd_p**2 - 2 * c * rho * sd_q * sd_p)
    outputs = wheel_outputs(0, "w11L", static, sd_p, sd_q, sd_d, shape=shape)
    result = synthetic_result(outputs, duration=20.0, nt=1001, omega=lines)
    report = assess(to_dataset(result), Assessment(), points={})
    p = report["vehicles"]["1"]["wheels"]["w11L"]["p_derailment"]
    error = math.sqrt(p_mc * (1 - p_mc) / n)
    assert 0.05 < p_mc < 0.5
    assert abs(p - p_mc) < 3.5 * error, f"assessment {p:.4f}, Monte Carlo {p_mc:.4f} ± {error:.4f}"
    # the margin's own first passage is what counts: the two forces' separate probabilities do not
    # tell it (e.g. Q alone above c·P0 ignores P's share and the correlation)
    only_q = np.mean(np.any(Q > c * static, axis=1))
    assert abs(only_q - p_mc) > 5 * error


# ---------------------------------------------------------------------------------------
# Ride comfort of a flat PSD against a hand integration
# ---------------------------------------------------------------------------------------


def iso_weighting_by_hand(f, vertical):
    """|W(f)| of ISO 2631-1:1997 Annex A, Table A.2 parameters, written out anew."""
    s = 2j * math.pi * f
    w = lambda hz: 2 * math.pi * hz  # noqa: E731
    band = 1 / (1 + math.sqrt(2) * w(0.4) / s + (w(0.4) / s) ** 2) / (1 + math.sqrt(2) * s / w(100) + (s / w(100)) ** 2)
    if vertical:  # Wk
        transition = (1 + s / w(12.5)) / (1 + s / (0.63 * w(12.5)) + (s / w(12.5)) ** 2)
        step = (1 + s / (0.91 * w(2.37)) + (s / w(2.37)) ** 2) / (1 + s / (0.91 * w(3.35)) + (s / w(3.35)) ** 2)
        return abs(band * transition * step * (2.37 / 3.35) ** 2)
    return abs(band * (1 + s / w(2.0)) / (1 + s / (0.63 * w(2.0)) + (s / w(2.0)) ** 2))  # Wd


def sperling_by_hand(level, f_low, f_high, vertical, record=SPERLING_RECORD_LENGTH):
    """GB 5599-85: lines i/T of RMS amplitude sqrt(4·S·2π/T), W = 0.896·(Σ a³F/f)^0.1 with a in cm/s²."""
    total = 0.0
    for i in range(math.ceil(f_low * record), math.floor(f_high * record) + 1):
        f = i / record
        if f < 0.5:
            continue
        if vertical:
            F = 0.325 * f**2 if f < 5.9 else 400 / f**2 if f < 20 else 1.0
        else:
            F = 0.8 * f**2 if f < 5.4 else 650 / f**2 if f < 26 else 1.0
        a_cm = 100 * math.sqrt(4 * level * 2 * math.pi / record)
        total += a_cm**3 * F / f
    return 0.896 * total**0.1


def test_comfort_of_a_flat_psd_growing_in_time():
    omega = np.linspace(2 * math.pi * 0.2, 2 * math.pi * 30.0, 6001)
    levels = {"lateral": 2.0e-4, "vertical": 5.0e-4}  # (m/s²)²·s/rad, two-sided
    growth = np.array([0.0, 1.0, 2.0, 3.0])  # the PSD at psd_time = 0, 1, 2, 3 s
    t = np.linspace(0.0, 3.0, 31)
    names = ["locomotive.lateral_acceleration", "locomotive.vertical_acceleration",
             "bogie.vertical_acceleration", "bridge_midpoint.vertical_acceleration"]
    psd = np.array([(levels.get(n.split(".")[1].split("_")[0], 1e-4)) * np.ones((omega.size, 1)) * growth
                    for n in names])
    response = RandomResponse(
        time=t, sources=("irregularity",), outputs=tuple(names), units=("m/s^2",) * 4,
        variance=np.ones((1, 4, t.size)), mean=np.zeros((4, t.size)), method="pem",
        omega=omega, psd_time=t[::10], psd=psd[None],
    )
    points = {"locomotive": {"vehicle": 0, "body": "c"}, "bogie": {"vehicle": 0, "body": "t1"},
              "bridge_midpoint": {"x": 50.0}}
    report = assess(to_dataset(response), Assessment(vehicles=()), points=points)
    assert set(report["comfort"]) == {"locomotive"}  # bogie frames and the deck are not car bodies
    rating = report["comfort"]["locomotive"]
    f_low, f_high = omega[0] / (2 * math.pi), omega[-1] / (2 * math.pi)
    mean_growth = np.trapezoid(growth, [0.0, 1.0, 2.0, 3.0]) / 3.0
    exposure = {}
    for direction, vertical in (("lateral", False), ("vertical", True)):
        row = rating[direction]
        # a_w² = 2·S·∫|W|² dω over the band, for the PSD of unit growth
        integral = 2 * math.pi * quad(lambda f: iso_weighting_by_hand(f, vertical) ** 2, f_low, f_high,
                                      limit=400, points=[0.4, 2.0, 2.37, 3.35, 12.5])[0]
        unit = math.sqrt(2 * levels[direction] * integral)
        assert row["a_w_max_m_s2"] == pytest.approx(unit * math.sqrt(3.0), rel=1e-5)
        assert row["t_a_w_max_s"] == 3.0
        assert row["a_w_exposure_m_s2"] == pytest.approx(unit * math.sqrt(mean_growth), rel=1e-5)
        exposure[direction] = row["a_w_exposure_m_s2"]
        sperling = sperling_by_hand(3.0 * levels[direction], f_low, f_high, vertical)
        assert row["sperling_max"] == pytest.approx(sperling, rel=1e-9)
        assert row["iso_weighting"] == ("Wk" if vertical else "Wd")
    a_v = math.hypot(exposure["lateral"], exposure["vertical"])
    assert rating["a_v_m_s2"] == pytest.approx(a_v, rel=1e-12)
    assert rating["iso2631_reaction"] == comfort_reaction(a_v)
    assert any(line.strip().startswith("locomotive (vehicle 1): lateral: Sperling")
               for line in assessment_lines(report))


# ---------------------------------------------------------------------------------------
# tbsym run
# ---------------------------------------------------------------------------------------


@pytest.fixture
def fake_run(monkeypatch, safety_case):
    """`tbsym run` on the synthetic result instead of a PEM run."""
    _, _, response, _ = safety_case
    import tbsym.solve.methods.runner

    monkeypatch.setattr(tbsym.solve.methods.runner, "run_pem_case", lambda case, progress=None: response)
    return response


def test_run_writes_and_prints_the_assessment(fake_run, tmp_path, capsys):
    case_file = tmp_path / "case.toml"
    case_file.write_text('[train]\nvehicles = ["locomotive", "coach"]\n'
                         '[assessment]\nthresholds = { "vehicle1.w11L.lateral_force" = 30000.0 }\n')
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "P(Q/P > 0.8 during the run), vehicle 1:" in printed and "wheel w11R" in printed
    assert "vehicle1.w11L.lateral_force: P(|y| > 30000 N)" in printed
    stored = json.loads((out / ASSESSMENT_FILE).read_text())
    assert set(stored["vehicles"]["1"]["wheels"]) == {"w11L", "w11R"}
    assert main(["run", str(case_file), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert "P(Q/P" not in capsys.readouterr().out
    # switched off: the earlier assessment.json does not outlive the new results
    case_file.write_text('[train]\nvehicles = ["locomotive", "coach"]\n[assessment]\nenabled = false\n')
    assert main(["run", str(case_file), "--out", str(out), "--overwrite"]) == 0
    assert "P(Q/P" not in capsys.readouterr().out
    assert not (out / ASSESSMENT_FILE).exists() and (out / "results.nc").exists()


def test_a_failing_assessment_writes_nothing(fake_run, monkeypatch, tmp_path, capsys):
    import tbsym.solve.post.assessment_files

    def broken(*args, **kwargs):
        raise InputError("assessment: broken on purpose")

    monkeypatch.setattr(tbsym.solve.post.assessment_files, "assess", broken)
    case_file = tmp_path / "case.toml"
    case_file.write_text('[train]\nvehicles = ["locomotive", "coach"]\n')
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out)]) == 2
    assert "broken on purpose" in capsys.readouterr().err
    assert not out.exists()


def test_run_rejects_a_bad_assessment_table(tmp_path, capsys):
    case_file = tmp_path / "bad.toml"
    case_file.write_text('[train]\nvehicles = ["locomotive"]\n[assessment]\nvehicles = [2]\nunloading_limit = 1.2\n')
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "assessment.vehicles: 2 is not a vehicle" in err and "assessment.unloading_limit = 1.2" in err
    assert not out.exists()
