"""Design response spectra (tbsym.solve.excitation.design_spectra), point by point from the clauses.

Every expected value below is computed in the test from the clause's formula and the published
table values typed here again (EN 1998-1 Tables 3.2-3.4, recommended values; GB 50011-2010
Tables 5.1.4-1 and 5.1.4-2), not from the module's tables.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.excitation import design_spectra as ds
from tbsym.solve.excitation.design_spectra import (
    GRAVITY,
    UNVERIFIED,
    design_spectrum,
    ec8_damping_correction,
    eurocode8,
    gb50011,
    gb50011_damping_adjustment,
    tabulated,
)

G = 9.81
AG = 0.15 * G  # the paper's "basic design acceleration 0.15 g"

# EN 1998-1 Table 3.2 (Type 1) and Table 3.3 (Type 2): S, T_B, T_C, T_D (s)
TABLE_3_2 = {"A": (1.0, 0.15, 0.4, 2.0), "B": (1.2, 0.15, 0.5, 2.0), "C": (1.15, 0.2, 0.6, 2.0),
             "D": (1.35, 0.2, 0.8, 2.0), "E": (1.4, 0.15, 0.5, 2.0)}
TABLE_3_3 = {"A": (1.0, 0.05, 0.25, 1.2), "B": (1.35, 0.05, 0.25, 1.2), "C": (1.5, 0.1, 0.25, 1.2),
             "D": (1.8, 0.1, 0.3, 1.2), "E": (1.6, 0.05, 0.25, 1.2)}
# GB 50011-2010 Table 5.1.4-1 (alpha_max) and Table 5.1.4-2 (T_g, s)
TABLE_5_1_4_1 = {  # design basic acceleration (g): frequent, fortification, rare
    0.05: (0.04, 0.12, 0.28), 0.10: (0.08, 0.23, 0.50), 0.15: (0.12, 0.34, 0.72),
    0.20: (0.16, 0.45, 0.90), 0.30: (0.24, 0.68, 1.20), 0.40: (0.32, 0.90, 1.40)}
TABLE_5_1_4_2 = {1: (0.20, 0.25, 0.35, 0.45, 0.65), 2: (0.25, 0.30, 0.40, 0.55, 0.75),
                 3: (0.30, 0.35, 0.45, 0.65, 0.90)}
SITES = ("I0", "I1", "II", "III", "IV")


def one_line(error) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


def test_gravity_is_the_vehicle_models_value():
    from tbsym.solve.model.vehicle import STANDARD_GRAVITY

    assert GRAVITY == STANDARD_GRAVITY == G


# ------------------------------------------------------------------------------------------
# EN 1998-1
# ------------------------------------------------------------------------------------------


def test_ec8_type1_ground_c_branch_by_branch():
    s = eurocode8(AG, "C", 1)
    S, TB, TC, TD = 1.15, 0.2, 0.6, 2.0
    agS = AG * S
    expected = {
        0.0: agS,                              # Eq. (3.2) at T = 0: the PGA a_g·S
        0.1: agS * (1 + 0.1 / TB * 1.5),       # Eq. (3.2), eta = 1
        TB: 2.5 * agS,                         # plateau, Eq. (3.3)
        0.4: 2.5 * agS,
        TC: 2.5 * agS,
        1.0: 2.5 * agS * TC / 1.0,             # Eq. (3.4)
        TD: 2.5 * agS * TC / TD,
        3.0: 2.5 * agS * TC * TD / 9.0,        # Eq. (3.5)
        4.0: 2.5 * agS * TC * TD / 16.0,
    }
    periods = np.array(list(expected))
    np.testing.assert_allclose(s(periods), list(expected.values()), rtol=1e-12)
    assert s.parameters["S"] == S and s.parameters["TB"] == TB and s.parameters["TC"] == TC
    assert s.period_range == (0.0, 4.0) and s.damping == 0.05


@pytest.mark.parametrize("kind, table", [(1, TABLE_3_2), (2, TABLE_3_3)])
def test_ec8_every_ground_type_plateau_corners_and_decay_exponents(kind, table):
    for ground, (S, TB, TC, TD) in table.items():
        s = eurocode8(AG, ground, kind)
        plateau = 2.5 * AG * S
        # the plateau between the corners, and the corners themselves
        np.testing.assert_allclose(s([TB, 0.5 * (TB + TC), TC]), plateau, rtol=1e-12)
        np.testing.assert_allclose(s(0.0), AG * S, rtol=1e-12)
        # continuity at T_D, and the decay exponents -1 (T_C..T_D) and -2 (T_D..4 s)
        eps = 1e-9
        np.testing.assert_allclose(s(TD - eps), s(TD + eps), rtol=1e-7)
        t1, t2 = TC + 0.2 * (TD - TC), TC + 0.8 * (TD - TC)
        assert math.log(s(t2) / s(t1)) / math.log(t2 / t1) == pytest.approx(-1.0, abs=1e-12)
        t3, t4 = TD + 0.3, 3.9
        assert math.log(s(t4) / s(t3)) / math.log(t4 / t3) == pytest.approx(-2.0, abs=1e-12)


def test_ec8_type2_ground_d_points():
    s = eurocode8(AG, "d", "2")  # spellings: lower-case ground, type as text
    S, TB, TC, TD = 1.8, 0.1, 0.3, 1.2
    agS = AG * S
    np.testing.assert_allclose(
        s([0.05, 0.2, 0.6, 2.0]),
        [agS * (1 + 0.05 / TB * 1.5), 2.5 * agS, 2.5 * agS * TC / 0.6, 2.5 * agS * TC * TD / 4.0], rtol=1e-12)


def test_ec8_damping_correction_and_importance_factor():
    assert ec8_damping_correction(0.05) == 1.0
    assert ec8_damping_correction(0.10) == pytest.approx(math.sqrt(10 / 15))
    assert ec8_damping_correction(0.02) == pytest.approx(math.sqrt(10 / 7))
    assert ec8_damping_correction(0.28) == pytest.approx(math.sqrt(10 / 33))  # just above the floor
    assert ec8_damping_correction(0.30) == 0.55                              # the floor of Eq. (3.6)
    eta = math.sqrt(10 / 15)
    s = eurocode8(AG, "B", 1, damping=0.10, importance_factor=1.2)
    ag = 1.2 * AG  # a_g = gamma_I * a_gR
    np.testing.assert_allclose(s([0.0, 0.3, 1.0]), [ag * 1.2, 2.5 * ag * 1.2 * eta, 2.5 * ag * 1.2 * eta * 0.5],
                               rtol=1e-12)
    # the rising branch ends at the plateau with eta: a_g·S·[1 + (2.5η − 1)] = 2.5·a_g·S·η
    np.testing.assert_allclose(s(0.15), 2.5 * ag * 1.2 * eta, rtol=1e-12)


@pytest.mark.parametrize("kind, ratio", [(1, 0.90), (2, 0.45)])
def test_ec8_vertical_table_3_4(kind, ratio):
    s = eurocode8(AG, "A", kind, component="vertical")
    avg = ratio * AG
    TB, TC, TD = 0.05, 0.15, 1.0
    np.testing.assert_allclose(
        s([0.0, 0.025, TB, 0.1, TC, 0.5, TD, 2.0, 4.0]),
        [avg, avg * (1 + 0.5 * 2.0), 3 * avg, 3 * avg, 3 * avg, 3 * avg * TC / 0.5, 3 * avg * TC,
         3 * avg * TC * TD / 4.0, 3 * avg * TC * TD / 16.0], rtol=1e-12)
    # no soil factor: the ground type does not enter the vertical spectrum
    np.testing.assert_array_equal(s([0.1, 1.0]), eurocode8(AG, "E", kind, component="vertical")([0.1, 1.0]))


# ------------------------------------------------------------------------------------------
# GB 50011-2010
# ------------------------------------------------------------------------------------------


def test_gb50011_four_branches_8_degrees_frequent_group2_site2():
    s = gb50011(site_class="II", group=2, intensity=8, level="frequent")
    a, Tg, gamma, eta1 = 0.16, 0.40, 0.9, 0.02
    expected = {
        0.0: 0.45 * a,                               # the straight rise starts at 0.45·alpha_max
        0.05: (0.45 + 10 * (1.0 - 0.45) * 0.05) * a,
        0.1: a, 0.3: a, Tg: a,                       # plateau eta2·alpha_max, eta2 = 1
        1.0: (Tg / 1.0) ** gamma * a,                # curved branch (T_g/T)^gamma
        5 * Tg: 0.2**gamma * a,
        3.0: (0.2**gamma - eta1 * (3.0 - 5 * Tg)) * a,  # straight branch to 6 s
        6.0: (0.2**gamma - eta1 * (6.0 - 5 * Tg)) * a,
    }
    np.testing.assert_allclose(s(list(expected)), G * np.array(list(expected.values())), rtol=1e-12)
    # decay exponent gamma on T_g..5T_g, slope -eta1·alpha_max·g beyond
    assert math.log(s(1.5) / s(0.6)) / math.log(1.5 / 0.6) == pytest.approx(-gamma, abs=1e-12)
    assert (s(5.0) - s(4.0)) == pytest.approx(-eta1 * a * G, rel=1e-10)
    assert s.period_range == (0.0, 6.0)


def test_gb50011_damping_adjustment_formulas():
    assert gb50011_damping_adjustment(0.05) == pytest.approx((0.9, 0.02, 1.0))
    z = 0.02
    assert gb50011_damping_adjustment(z) == pytest.approx(
        (0.9 + 0.03 / (0.3 + 6 * z), 0.02 + 0.03 / (4 + 32 * z), 1 + 0.03 / (0.08 + 1.6 * z)))
    z = 0.10
    gamma, eta1, eta2 = gb50011_damping_adjustment(z)
    assert (gamma, eta1, eta2) == pytest.approx(
        (0.9 - 0.05 / (0.3 + 6 * z), 0.02 - 0.05 / (4 + 32 * z), 1 - 0.05 / (0.08 + 1.6 * z)))
    s = gb50011(site_class="III", group=1, basic_acceleration_g=0.10, level="frequent", damping=z)
    a, Tg = 0.08, 0.45
    np.testing.assert_allclose(s([0.2, 1.0, 3.0]) / G,
                               [eta2 * a, (Tg / 1.0) ** gamma * eta2 * a,
                                (eta2 * 0.2**gamma - eta1 * (3.0 - 5 * Tg)) * a], rtol=1e-12)


def test_gb50011_every_table_value():
    for acceleration, row in TABLE_5_1_4_1.items():
        for level, alpha_max in zip(("frequent", "fortification", "rare"), row):
            for group, periods in TABLE_5_1_4_2.items():
                for site, Tg in zip(SITES, periods):
                    s = gb50011(site_class=site, group=group, basic_acceleration_g=acceleration, level=level)
                    Tg_used = Tg + (0.05 if level == "rare" else 0.0)  # §5.1.4(2)
                    assert s.parameters["alpha_max"] == alpha_max and s.parameters["Tg"] == pytest.approx(Tg_used)
                    np.testing.assert_allclose(s([0.1, Tg_used]), alpha_max * G, rtol=1e-12)
                    assert s(2 * Tg_used) == pytest.approx(0.5**0.9 * alpha_max * G, rel=1e-12)


def test_gb50011_intensity_and_acceleration():
    for intensity, accelerations in {6: (0.05,), 7: (0.10, 0.15), 8: (0.20, 0.30), 9: (0.40,)}.items():
        plain = gb50011(site_class="II", intensity=intensity)
        assert plain.parameters["basic_acceleration_g"] == accelerations[0]
        for acceleration in accelerations:
            both = gb50011(site_class="II", intensity=intensity, basic_acceleration_g=acceleration)
            assert both.parameters["alpha_max"] == TABLE_5_1_4_1[acceleration][0]


def test_gb50011_vertical_is_065_of_the_horizontal_with_group_1():
    vertical = gb50011(site_class="IV", group=3, intensity=8, level="rare", component="vertical")
    horizontal_group1 = gb50011(site_class="IV", group=1, intensity=8, level="rare")
    assert vertical.parameters["Tg"] == pytest.approx(0.65 + 0.05)  # group 1, not group 3's 0.90
    T = np.array([0.0, 0.05, 0.3, 0.7, 1.5, 5.0])
    np.testing.assert_allclose(vertical(T), 0.65 * horizontal_group1(T), rtol=1e-12)
    assert vertical.parameters["alpha_max"] == pytest.approx(0.65 * 0.90)


# ------------------------------------------------------------------------------------------
# Tables, the entry point, unverified values
# ------------------------------------------------------------------------------------------


def test_tabulated_loglog_reproduces_power_laws_and_linear_interpolates():
    T = np.array([0.5, 1.0, 2.0, 4.0])
    s = tabulated(T, 5.0 / T)
    np.testing.assert_allclose(s([0.7, 1.3, 3.1]), 5.0 / np.array([0.7, 1.3, 3.1]), rtol=1e-12)
    linear = tabulated([0.0, 1.0, 2.0], [1.0, 3.0, 2.0], interpolation="linear")
    np.testing.assert_allclose(linear([0.0, 0.25, 1.5, 2.0]), [1.0, 1.5, 2.5, 2.0])
    assert s.period_range == (0.5, 4.0) and s.unverified == ()
    with pytest.raises(InputError, match=r"period = 5\.0: expected a period in \[0\.5, 4\] s"):
        s(5.0)


@pytest.mark.parametrize("periods, values, kwargs, pattern", [
    ([0.1, 0.5, 0.5, 1.0], [1, 2, 3, 4], {}, r"periods\[2\] = 0\.5: expected periods strictly increasing"),
    ([0.1, 0.5, 0.3], [1, 2, 3], {}, r"periods\[2\] = 0\.3: expected periods strictly increasing"),
    ([0.1, 0.5, 1.0], [1, -2, 3], {}, r"pseudo_accelerations\[1\] = -2\.0: expected a spectral acceleration >= 0"),
    ([0.1, 0.5, 1.0], [1, 0, 3], {}, r"pseudo_accelerations\[1\] = 0\.0: expected > 0 .* log-log"),
    ([0.0, 0.5, 1.0], [1, 2, 3], {}, r"periods\[0\] = 0\.0: expected a period > 0 s for log-log"),
    ([0.1, 0.5, 1.0], [1, 2], {}, r"expected a 1-D table of at least 2 periods"),
    ([0.1, float("nan"), 1.0], [1, 2, 3], {}, r"periods\[1\] = nan: expected a finite number"),
    ([0.1, 0.5], [1, 2], {"interpolation": "cubic"}, r"interpolation = 'cubic': expected one of loglog, linear"),
])
def test_tabulated_bad_input(periods, values, kwargs, pattern):
    with pytest.raises(InputError, match=pattern) as error:
        tabulated(periods, values, **kwargs)
    one_line(error)


@pytest.mark.parametrize("call, pattern", [
    (lambda: design_spectrum("ASCE7", agR=1.0), r"code = 'ASCE7': expected one of EC8, GB50011, table"),
    (lambda: eurocode8(AG, "F"), r"ground_type = 'F': expected one of A, B, C, D, E"),
    (lambda: eurocode8(AG, "C", 3), r"spectrum_type = 3: expected one of 1, 2"),
    (lambda: eurocode8(AG, "C", 1.5), r"spectrum_type = 1\.5: expected one of 1, 2"),
    (lambda: eurocode8(-1.0, "C"), r"agR = -1\.0: expected a finite number > 0"),
    (lambda: eurocode8(AG, "C", damping=0.5), r"damping = 0\.5: expected a number in \(0, 0\.3\]"),
    (lambda: eurocode8(AG, "C", damping=0.0), r"damping = 0\.0: expected a number in \(0, 0\.3\]"),
    (lambda: eurocode8(AG, "C", importance_factor=0), r"importance_factor = 0: expected a finite number > 0"),
    (lambda: eurocode8(AG, "C", component="diagonal"), r"component = 'diagonal': expected one of horizontal"),
    (lambda: eurocode8(AG, "C")(4.5), r"period = 4\.5: expected a period in \[0, 4\] s"),
    (lambda: gb50011(site_class="V", intensity=8), r"site_class = 'V': expected one of I0, I1, II, III, IV"),
    (lambda: gb50011(site_class="II", group=4, intensity=8), r"group = 4: expected one of 1, 2, 3"),
    (lambda: gb50011(site_class="II", intensity=10), r"intensity = 10: expected one of 6, 7, 8, 9"),
    (lambda: gb50011(site_class="II"), r"intensity = None: expected 6, 7, 8 or 9"),
    (lambda: gb50011(site_class="II", basic_acceleration_g=0.25),
     r"basic_acceleration_g = 0\.25: expected one of 0\.05, 0\.10, 0\.15, 0\.20, 0\.30, 0\.40 \(g\)"),
    (lambda: gb50011(site_class="II", intensity=8, basic_acceleration_g=0.15),
     r"basic_acceleration_g = 0\.15: expected 0\.20 or 0\.30 \(g\) for intensity 8"),
    (lambda: gb50011(site_class="II", intensity=8, level="moderate"),
     r"level = 'moderate': expected one of frequent, fortification, rare"),
    (lambda: gb50011(site_class="II", intensity=8, damping=0.31), r"damping = 0\.31: expected a number in"),
    (lambda: gb50011(site_class="II", intensity=8)(6.5), r"period = 6\.5: expected a period in \[0, 6\] s"),
])
def test_bad_input_one_line(call, pattern):
    with pytest.raises(InputError, match=pattern) as error:
        call()
    one_line(error)


def test_design_spectrum_entry_point_and_unverified_values():
    ec8 = design_spectrum("EC8", agR=AG, ground_type="C", spectrum_type=1)
    np.testing.assert_array_equal(ec8([0.1, 1.0]), eurocode8(AG, "C", 1)([0.1, 1.0]))
    gb = design_spectrum("GB 50011", site_class="II", intensity=7)
    assert gb.label.startswith("GB 50011 horizontal, 0.10 g frequent")
    table = design_spectrum("table", periods=[0.1, 1.0], pseudo_accelerations=[1.0, 2.0])
    assert table.unverified == ()
    # every code spectrum says which of its values are unverified, in words a user can read
    assert UNVERIFIED["EC8 Table 3.2"] in ec8.unverified
    assert UNVERIFIED["EC8 Table 3.4"] in eurocode8(AG, "C", 2, component="vertical").unverified
    rare = gb50011(site_class="II", intensity=8, level="rare", component="vertical")
    assert {UNVERIFIED[k] for k in ("GB50011 Table 5.1.4-1", "GB50011 Table 5.1.4-2", "GB50011 5.1.4 rare +0.05 s",
                                    "GB50011 5.3.1/5.3.4 vertical")} <= set(rare.unverified)
    with pytest.raises(InputError, match=r"code = 'EC8': .*unexpected keyword argument 'site_class'") as error:
        design_spectrum("EC8", agR=AG, ground_type="C", site_class="II")
    one_line(error)
    assert ds.__doc__ and "no value or formula here" in ds.__doc__
