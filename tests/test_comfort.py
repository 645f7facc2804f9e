"""Ride comfort: ISO 2631-1 weightings against the standard's table, pure tones by hand,
Sperling's index of GB 5599-85.
"""

import math

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.post.comfort import (
    comfort_reaction,
    exposure_rms,
    iso_weighting,
    sperling_grade,
    sperling_index,
    sperling_index_lines,
    sperling_weighting,
    vibration_total_value,
    weighted_rms,
)
from tbsym.solve.engine.frequency import FrequencyGrid, uniform_grid

# ISO 2631-1:1997, Table 3 (principal weightings, factors × 1000, one-third-octave centres).
ISO_TABLE_3 = {
    "Wk": {0.5: 418, 1.0: 482, 2.0: 531, 4.0: 967, 6.3: 1054, 8.0: 1036, 16.0: 768, 31.5: 405, 80.0: 132},
    "Wd": {0.5: 853, 1.0: 1011, 2.0: 890, 4.0: 512, 8.0: 253, 16.0: 125, 31.5: 63.2},
}


@pytest.mark.parametrize("name", sorted(ISO_TABLE_3))
def test_iso_weightings_match_table_3_of_the_standard(name):
    frequency = np.array(sorted(ISO_TABLE_3[name]))
    tabulated = np.array([ISO_TABLE_3[name][f] for f in frequency]) / 1000.0
    computed = iso_weighting(2 * math.pi * frequency, name)
    # the table gives the factors × 1000 to three or four figures, at the nominal band centres:
    # allow one unit in the last figure
    np.testing.assert_allclose(computed, tabulated, rtol=0, atol=1.0e-3)
    np.testing.assert_array_equal(iso_weighting(-2 * math.pi * frequency, name), computed)
    assert iso_weighting(0.0, name) == 0.0


def tone_psd(grid: FrequencyGrid, frequency_hz: float, amplitude: float) -> np.ndarray:
    """A harmonic of ``amplitude`` (m/s²) at a grid node: all of its variance A²/2 at that node."""
    k = int(np.argmin(np.abs(grid.omega - 2 * math.pi * frequency_hz)))
    assert grid.omega[k] == pytest.approx(2 * math.pi * frequency_hz)
    psd = np.zeros(grid.size)
    psd[k] = amplitude**2 / 2 / (2 * grid.weights[k])
    return psd


def test_weighted_rms_of_pure_tones_by_hand():
    grid = uniform_grid((0.0, 2 * math.pi * 50.0), 5001)  # nodes every 0.01 Hz
    # 1.2 m/s² at 4 Hz vertical: a_w = |Wk(4 Hz)|·A/√2 = 0.967·1.2/√2 (Table 3)
    vertical = weighted_rms(grid, tone_psd(grid, 4.0, 1.2), "Wk")
    assert vertical == pytest.approx(0.967 * 1.2 / math.sqrt(2), rel=1.5e-3)
    # 0.5 m/s² at 1 Hz lateral: 1.011·0.5/√2
    lateral = weighted_rms(grid, tone_psd(grid, 1.0, 0.5), "Wd")
    assert lateral == pytest.approx(1.011 * 0.5 / math.sqrt(2), rel=1.5e-3)
    # two tones: the weighted variances add
    both = weighted_rms(grid, tone_psd(grid, 4.0, 1.2) + tone_psd(grid, 16.0, 1.0), "Wk")
    assert both == pytest.approx(math.sqrt(vertical**2 + (0.768 / math.sqrt(2)) ** 2), rel=1.5e-3)
    total = vibration_total_value(lateral, 0.0, vertical)
    assert total == pytest.approx(math.hypot(lateral, vertical), rel=1e-14)
    assert total == pytest.approx(0.895, abs=2e-3)
    assert comfort_reaction(total) == "fairly uncomfortable / uncomfortable"


def test_weighted_rms_axes_and_exposure():
    grid = uniform_grid((0.0, 2 * math.pi * 50.0), 501)
    rng = np.random.default_rng(0)
    psd = rng.uniform(0.0, 1e-3, (3, grid.size, 4))  # (output, ω, time)
    a_w = weighted_rms(grid, psd, "Wd", axis=1)
    assert a_w.shape == (3, 4)
    np.testing.assert_allclose(a_w[1, 2], weighted_rms(grid, psd[1, :, 2], "Wd"), rtol=1e-14)
    t = np.linspace(0.0, 3.0, 4)
    steady = exposure_rms(t, np.full((3, 4), 0.25))
    np.testing.assert_allclose(steady, 0.5, rtol=1e-14)


def test_comfort_reactions_of_annex_c():
    assert comfort_reaction(0.2) == "not uncomfortable"
    assert comfort_reaction(0.55) == "a little uncomfortable / fairly uncomfortable"
    assert comfort_reaction(0.9) == "fairly uncomfortable / uncomfortable"
    assert comfort_reaction(3.0) == "extremely uncomfortable"
    with pytest.raises(InputError, match="a_v = nan"):
        comfort_reaction(float("nan"))


def test_sperling_index_of_a_pure_tone_by_hand():
    # 1 m/s² = 100 cm/s² at 3 Hz vertical: F = 0.325·3², W = 0.896·(100³·F/3)^(1/10)
    by_hand = 0.896 * (100.0**3 * 0.325 * 9.0 / 3.0) ** 0.1
    assert sperling_index_lines([3.0], [1.0], "vertical") == pytest.approx(by_hand, rel=1e-14)
    # the same in g: W = 7.08·(a³F/f)^(1/10) with a = 1/9.81 g (the GB 5599-85 form)
    assert by_hand == pytest.approx(7.08 * ((1 / 9.81) ** 3 * 0.325 * 9.0 / 3.0) ** 0.1, rel=2e-3)
    # lateral 0.3 m/s² at 8 Hz: F = 650/8²
    lateral = sperling_index_lines([8.0], [0.3], "lateral")
    assert lateral == pytest.approx(0.896 * (30.0**3 * 650.0 / 64.0 / 8.0) ** 0.1, rel=1e-14)
    # two lines combine as (W1^10 + W2^10)^(1/10)
    w1, w2 = (sperling_index_lines([f], [a]) for f, a in ((3.0, 1.0), (10.0, 0.5)))
    assert sperling_index_lines([3.0, 10.0], [1.0, 0.5]) == pytest.approx((w1**10 + w2**10) ** 0.1, rel=1e-13)


def test_sperling_weighting_pieces_are_nearly_continuous():
    for direction, corner, high in (("vertical", 5.9, 20.0), ("lateral", 5.4, 26.0)):
        below, above = sperling_weighting([corner - 1e-9, corner + 1e-9], direction)
        assert above == pytest.approx(below, rel=0.05)  # 11.31 vs 11.49 (vertical), 23.3 vs 22.3 (lateral)
        assert sperling_weighting([high + 1.0], direction)[0] == 1.0
        assert sperling_weighting([0.4], direction)[0] == 0.0


def test_sperling_index_from_a_psd_reads_the_line_spectrum_of_the_record():
    T = 4.0  # s: lines every 0.25 Hz
    omega = np.linspace(2 * math.pi * 0.25, 2 * math.pi * 30.0, 20001)
    grid = FrequencyGrid(omega, np.full(omega.size, omega[1] - omega[0]))
    # a flat band of width 2π/T around 3 Hz carrying the variance of a 1 m/s² tone
    width = 2 * math.pi / T
    psd = np.where(np.abs(omega - 2 * math.pi * 3.0) < width / 2, 0.5 / (2 * width), 0.0)
    assert sperling_index(grid, psd, "vertical", T) == pytest.approx(sperling_index_lines([3.0], [1.0]), rel=1e-12)
    # a smooth spectrum rates lower for longer records: W ∝ T^(−1/20)
    smooth = 1e-3 * np.exp(-(((omega / (2 * math.pi)) - 4.0) ** 2))
    ratio = sperling_index(grid, smooth, "vertical", 16.0) / sperling_index(grid, smooth, "vertical", 4.0)
    assert ratio == pytest.approx(4.0**-0.05, rel=2e-3)


def test_sperling_grades_and_bad_input():
    assert [sperling_grade(w) for w in (2.2, 2.6, 2.9, 3.2)] == ["excellent", "good", "acceptable", "not acceptable"]
    grid = uniform_grid((0.0, 100.0), 11)
    with pytest.raises(InputError, match="weighting = 'Wz'"):
        weighted_rms(grid, np.ones(11), "Wz")
    with pytest.raises(InputError, match="direction = 'roll'"):
        sperling_weighting([1.0], "roll")
    with pytest.raises(InputError, match="record_length = -1"):
        sperling_index(grid, np.ones(11), "vertical", -1.0)
    with pytest.raises(InputError, match="NaN or inf"):
        weighted_rms(grid, np.full(11, np.nan))
    with pytest.raises(InputError, match="negative"):
        sperling_index(grid, -np.ones(11), "lateral", 5.0)
