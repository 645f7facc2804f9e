"""The stationary, bridge-alone wave-passage estimate (tbsym.solve.paper.wave_passage_check).

Closed forms (rigid-body limit, two-point wave passage), an independent full-FE frequency-domain
solve of the transfer, symmetry of the paper's bridge, grid convergence, and the paper's table:
the entries the full sweep matches are matched here too, and the one it misses (bridge midpoint
lateral acceleration at ve = 1800 m/s) stays far from the printed value under every reading."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import quad

from tbsym.errors import InputError
from tbsym.solve.model.bridge import BridgeSpec, build_bridge
from tbsym.solve.config.case import load_case
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.paper.paper_targets import PAPER_CASE, PAPER_WAVE_PASSAGE, TABLE_TOLERANCE
from tbsym.solve.paper.wave_passage_check import (
    FOUNDATION_COLUMN,
    case_wave_passage_check,
    damping_reaching,
    deck_acceleration_transfer,
    frequency_grid,
    modal_transfer,
    rayleigh_modal_damping,
    reading_sensitivity,
    stationary_sd,
    stationary_wave_passage_change,
)

MIDPOINT = 200.0  # m, midspan of the 4th span
BAND = (1.0, 80.0)
GROUND = GroundMotion.paper()


@pytest.fixture(scope="module")
def bridge():
    return build_bridge()


def paper_entry(direction, ve):
    return PAPER_WAVE_PASSAGE[(f"bridge_midpoint.{direction}_acceleration", ve)]


def test_uniform_input_gives_no_change_and_rigid_body_gives_the_ground_sd(bridge):
    change = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [math.inf, -math.inf])
    assert change == {math.inf: 0.0, -math.inf: 0.0}
    for direction in ("lateral", "vertical"):
        column = FOUNDATION_COLUMN[direction]
        psi = bridge.deck_support_values([MIDPOINT])[0, ("lateral", "torsion", "vertical").index(direction)]
        # a rigid translation of every foundation carries the deck along: ψ sums to 1
        assert psi[bridge.foundation_support_index[:, column]].sum() == pytest.approx(1.0, abs=1e-9)
    # no modes, ψ summing to 1: the deck moves with the ground, σ = the band-limited ground SD
    omega = frequency_grid(BAND)
    psi = np.array([0.1, 0.2, 0.3, 0.4])
    rigid = modal_transfer(psi, np.zeros(0), np.zeros((0, 4)), np.zeros(0), np.zeros(0), omega)
    x = np.array([0.0, 30.0, 70.0, 150.0])
    sd = stationary_sd(rigid, x, GROUND.lateral.psd(omega), omega, math.inf)
    assert sd == pytest.approx(math.sqrt(GROUND.lateral.variance(BAND)), rel=1e-6)
    displacement = stationary_sd(rigid, x, GROUND.lateral.psd(omega), omega, math.inf, "displacement")
    assert displacement == pytest.approx(math.sqrt(GROUND.lateral.variance(BAND, "displacement")), rel=1e-5)
    # one foundation alone: a lag is a pure phase, σ does not depend on ve
    single = modal_transfer([1.0], np.zeros(0), np.zeros((0, 1)), np.zeros(0), np.zeros(0), omega)
    for ve in (300.0, -700.0):
        assert stationary_sd(single, [120.0], GROUND.lateral.psd(omega), omega, ve) == pytest.approx(sd, rel=1e-6)


def test_two_rigid_supports_follow_the_cosine_closed_form():
    # ψ = (½, ½) at distance d: |½(1 + e^{−iωd/ve})|² = (1 + cos(ωd/ve))/2
    d, ve = 64.0, 600.0
    omega = frequency_grid(BAND)
    half = modal_transfer([0.5, 0.5], np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.zeros(0), omega)
    sd = stationary_sd(half, [0.0, d], GROUND.vertical.psd(omega), omega, ve)
    exact, _ = quad(lambda w: GROUND.vertical.psd(w) * (1.0 + math.cos(w * d / ve)), *BAND, limit=400)
    assert sd**2 == pytest.approx(exact, rel=1e-6)


def test_modal_transfer_agrees_with_a_full_fe_frequency_solve(bridge):
    # (Kbb − ω²Mbb + iωCbb)·U = −(Mbb·R + Mbs) per unit support acceleration, every free DOF kept
    C = bridge.spec.rayleigh_alpha * bridge.Mbb + bridge.spec.rayleigh_beta * bridge.Kbb
    inertia = bridge.Mbb @ bridge.static_influence + bridge.Mbs.toarray()
    interpolation = bridge.deck_dof_interpolation([MIDPOINT])
    omega = np.array([3.0, 11.42, 15.38, 17.55, 22.63])  # the modes Figs. 9–10 show
    for direction in ("lateral", "vertical"):
        support = bridge.foundation_support_index[:, FOUNDATION_COLUMN[direction]]
        row = ("lateral", "torsion", "vertical").index(direction)
        psi = bridge.deck_support_values([MIDPOINT])[0, row][support]
        modal = deck_acceleration_transfer(bridge, MIDPOINT, direction, omega)
        for i, w in enumerate(omega):
            dynamic = spla.spsolve(sp.csc_matrix(bridge.Kbb - w**2 * bridge.Mbb + 1j * w * C),
                                   -inertia[:, support].astype(complex))
            full = psi + (interpolation @ bridge.full_vector(-(w**2) * dynamic))[row]
            # 60 modes carry the dynamic part up to the truncation of the higher modes (it grows
            # towards the band's top: 0.5 % lateral, 2 % vertical at 40 rad/s)
            np.testing.assert_allclose(modal[i], full, rtol=0, atol=2e-3 * np.abs(full).max())
    # the vertical foundation motion does not reach the lateral deck response and vice versa
    lateral_row, vertical_row = bridge.deck_modal_values([MIDPOINT])[0, [0, 2]]
    index = bridge.foundation_support_index
    load = bridge.earthquake_modal_load
    assert np.abs(lateral_row @ load[:, index[:, 1]]).max() < 1e-12 * np.abs(lateral_row @ load[:, index[:, 0]]).max()
    assert np.abs(vertical_row @ load[:, index[:, 0]]).max() < 1e-12 * np.abs(vertical_row @ load[:, index[:, 1]]).max()


def test_rayleigh_modal_damping_is_the_bridges(bridge):
    np.testing.assert_allclose(rayleigh_modal_damping(bridge), bridge.modal_damping, rtol=1e-9)


def test_the_grid_resolves_the_modal_peaks(bridge):
    coarse = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [600.0, 1800.0])
    damping = rayleigh_modal_damping(bridge, 0.5 * bridge.spec.rayleigh_beta)  # the sharpest peaks checked
    fine = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [600.0, 1800.0], n=32001)
    half = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [1800.0], modal_damping=damping)
    half_fine = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [1800.0], n=32001,
                                               modal_damping=damping)
    for ve in coarse:
        assert coarse[ve] == pytest.approx(fine[ve], abs=1e-4)  # 0.01 percentage points
    assert half[1800.0] == pytest.approx(half_fine[1800.0], abs=1e-4)


def test_the_entries_the_sweep_matches_are_matched_here_too(bridge):
    for direction, ve in (("lateral", 600.0), ("vertical", 600.0), ("vertical", 1800.0)):
        spectrum = getattr(GROUND, direction)
        change = stationary_wave_passage_change(bridge, spectrum, MIDPOINT, direction, [ve])[ve]
        assert abs(change - paper_entry(direction, ve)) <= TABLE_TOLERANCE, (direction, ve, change)


def test_no_reading_brings_the_1800_lateral_entry_near_the_paper(bridge):
    printed = paper_entry("lateral", 1800.0)  # −11.3 %
    sensitivity = reading_sensitivity(bridge, GROUND.lateral, MIDPOINT, "lateral", [1800.0])
    assert len(sensitivity.variants) == 6  # β × 0.5, 1, 2 and ωf/ωg 0.1, 0.2
    for label, change in sensitivity.variants.items():
        assert abs(change[1800.0] - printed) > 0.08, label
    assert sensitivity.low[1800.0] <= sensitivity.base[1800.0] <= sensitivity.high[1800.0]
    assert sensitivity.high[1800.0] < printed - 0.08  # every reading gives a larger drop
    # the printed β = 0.1583 s taken literally overdamps the modes and misses the other way
    assert sensitivity.literal[1800.0] > printed + 0.08
    # only a β well outside the reading reaches the printed value, and it gives that value
    beta = damping_reaching(bridge, GROUND.lateral, MIDPOINT, "lateral", 1800.0, printed)
    assert beta is not None and beta > 2.0 * bridge.spec.rayleigh_beta
    damping = rayleigh_modal_damping(bridge, beta)
    reached = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [1800.0],
                                             modal_damping=damping)[1800.0]
    assert reached == pytest.approx(printed, abs=1e-6)


def test_a_wave_the_other_way_mirrors_the_bridge(bridge):
    velocities = [600.0, 1800.0]
    backwards = [-v for v in velocities]
    forward = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", velocities)
    reverse = stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", backwards)
    for ve in velocities:
        assert reverse[-ve] == pytest.approx(forward[ve], abs=1e-9)
    # off the middle: reversing the wave at x equals the forward wave at L − x, not at x
    at_120 = stationary_wave_passage_change(bridge, GROUND.lateral, 120.0, "lateral", backwards)
    at_280 = stationary_wave_passage_change(bridge, GROUND.lateral, 280.0, "lateral", velocities)
    forward_120 = stationary_wave_passage_change(bridge, GROUND.lateral, 120.0, "lateral", velocities)
    for ve in velocities:
        assert at_120[-ve] == pytest.approx(at_280[ve], abs=1e-9)
        assert abs(at_120[-ve] - forward_120[ve]) > 1e-3
    # vertically the left end's longitudinal restraint breaks the mirror; restrained at both ends
    # the bridge is symmetric again
    both = build_bridge(replace(BridgeSpec.paper(), longitudinal_restraint="both"))
    forward = stationary_wave_passage_change(both, GROUND.vertical, MIDPOINT, "vertical", velocities)
    reverse = stationary_wave_passage_change(both, GROUND.vertical, MIDPOINT, "vertical", backwards)
    for ve in velocities:
        assert reverse[-ve] == pytest.approx(forward[ve], abs=1e-9)


def test_from_the_papers_case(bridge):
    case = load_case(PAPER_CASE)
    built, spectrum, sensitivity = case_wave_passage_check(case, MIDPOINT, "lateral", [600.0, 1800.0], bridge=bridge)
    assert built is bridge and spectrum == case.earthquake.lateral
    direct = stationary_wave_passage_change(bridge, case.earthquake.lateral, MIDPOINT, "lateral", [600.0, 1800.0])
    assert sensitivity.base == pytest.approx(direct, abs=1e-12)


def test_bad_input(bridge):
    with pytest.raises(InputError, match="direction = 'torsion'"):
        stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "torsion", [600.0])
    with pytest.raises(InputError, match="velocity = 0"):
        stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [0])
    with pytest.raises(InputError, match="deck position"):
        stationary_wave_passage_change(bridge, GROUND.lateral, 500.0, "lateral", [600.0])
    with pytest.raises(InputError, match="band"):
        stationary_wave_passage_change(bridge, GROUND.lateral, MIDPOINT, "lateral", [600.0], band=(5.0, 1.0))
