"""Pier base, bearing and deck section forces as outputs (``pierN.base_shear_D``,
``pierN.base_moment_D``, ``bearingN.force_D``, ``POINT.D_moment``, ``POINT.D_shear``): element-force
equilibrium of a pier under a static deck load, global equilibrium of the reactions, the statics
of simply supported spans, and PEM against a Monte Carlo estimate on the bridge under the earthquake."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tbsym.errors import InputError
from tbsym.solve.methods.montecarlo import run_mc_case
from tbsym.solve.methods.montecarlo_statistics import chi_square_band
from tbsym.solve.methods.runner import run_pem_case
from tbsym.solve.model import beam
from tbsym.solve.model.bridge import BridgeSpec, build_bridge
from tbsym.solve.model.response import PIER_FORCES, parse_output

pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


@pytest.fixture(scope="module")
def paper():
    return build_bridge(BridgeSpec(n_modes=12))


def _static_field(bridge, x: float, component: int, load: float) -> np.ndarray:
    """Full static displacement (m, rad) under a deck point load (N) at x (m), component 0 y / 2 z."""
    w = bridge.deck_dof_interpolation([x])
    force = w.T @ (load * np.eye(3)[component])  # consistent nodal loads
    free = spla.spsolve(bridge.Kbb.tocsc(), force[bridge.free_dofs])
    return bridge.full_vector(free), force


def _base_forces(bridge, pier: int, u: np.ndarray) -> np.ndarray:
    """The six base outputs of ``pier`` (N, N·m) at a full displacement u: the rows the modal and
    quasi-static output rows are made of, applied to u itself (a static field is not modal)."""
    return bridge._pier_base_rows(pier) @ u


@pytest.mark.parametrize("component", [0, 2])
def test_pier_base_forces_balance_the_pier_top_forces(paper, component):
    u, _ = _static_field(paper, 168.0 + 13.0, component, 1.0e6)
    pier = 2  # pier3, at x = 168 m
    base = _base_forces(paper, pier, u)
    # the pier's top element, from beam.py alone: the force the deck exerts on the pier top
    spec = paper.spec
    top = paper.pier_top_nodes[pier]
    first = paper.pier_element_nodes[paper.pier_element_nodes[:, 0] == top][0]
    length = spec.pier_height / spec.pier_elements
    axes = beam.local_axes(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))
    p = spec.pier
    k = beam.to_global(beam.local_stiffness(length, p.youngs_modulus, beam.shear_modulus(p.youngs_modulus, p.poisson_ratio),
                                            p.area, p.torsion_constant, p.I_longitudinal, p.I_lateral), axes)
    element_dofs = np.concatenate([6 * first[0] + np.arange(6), 6 * first[1] + np.arange(6)])
    top_force = (k @ u[element_dofs])[:6]
    assert top == first[0]
    # free body of the pier (no load along it): forces cancel, moments about the base cancel
    arm = paper.node_xyz[top] - paper.node_xyz[paper.pier_base_nodes[pier]]  # (0, 0, −h)
    scale = np.abs(base[:3]).max()
    assert scale > 1e3
    np.testing.assert_allclose(base[:3] + top_force[:3], 0.0, atol=1e-8 * scale)
    np.testing.assert_allclose(base[3:] + top_force[3:] + np.cross(arm, top_force[:3]), 0.0, atol=1e-8 * scale * 16)
    # a lateral load bends the pier laterally (moment about x); a vertical one compresses it
    if component == 0:
        assert abs(base[PIER_FORCES["base_moment_lateral"]]) > 10 * abs(base[PIER_FORCES["base_moment_longitudinal"]])
    else:
        assert base[PIER_FORCES["base_shear_vertical"]] < 0  # the foundation pushes up (−z) on the pier


def test_reactions_of_piers_and_abutments_balance_the_load(paper):
    load = 2.0e6
    u, _ = _static_field(paper, 250.0, 0, load)
    lateral = PIER_FORCES["base_shear_lateral"]
    piers = sum(_base_forces(paper, p, u)[lateral] for p in range(paper.n_piers))
    abutments = sum((paper.K[6 * node + 1] @ u).item() for node in (0, 100))
    assert piers + abutments == pytest.approx(-load, rel=1e-9)


def test_modal_and_quasi_static_rows_are_the_base_rows_on_the_fields(paper):
    rows = paper._pier_base_rows(3)
    np.testing.assert_allclose(paper.pier_base_modal_rows(3), rows @ paper.full_vector(paper.mode_shapes))
    unit = np.zeros(paper.n_support)
    unit[paper.foundation_support_index[4, 0]] = 1.0  # pier5's base moves 1 m laterally
    quasi = paper.full_vector(paper.static_influence @ unit, unit)
    np.testing.assert_allclose(paper.pier_base_support_rows(3)[:, 2 * 4], rows @ quasi)


def assert_pem_within_monte_carlo(case, names, units):
    """PEM's SD of every output in ``names`` inside Monte Carlo's Bonferroni χ² band (200 samples)
    at five live steps each, the outputs in ``units``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pem = run_pem_case(case)
        mc = run_mc_case(case, 200, seed=3)
    assert [pem.units[pem.outputs.index(n)] for n in names] == units
    sd_pem, sd_mc = np.sqrt(pem.all_variances()[-1]), np.sqrt(mc.all_variances()[-1])
    assert np.all(sd_pem.max(axis=-1) > 0)
    checks = []
    for o in range(len(names)):
        live = np.flatnonzero(sd_pem[o] > 0.2 * sd_pem[o].max())
        checks += [(o, step) for step in set(live[np.linspace(0, live.size - 1, 5).astype(int)])]
    o, step = np.array(checks).T
    lower, upper = chi_square_band(sd_mc[o, step], 200, 1.0 - 0.05 / len(checks))
    assert np.all((lower <= sd_pem[o, step]) & (sd_pem[o, step] <= upper))


def test_pem_pier_forces_agree_with_a_monte_carlo_estimate(small_case):
    names = ["pier3.base_shear_lateral", "pier3.base_moment_lateral", "pier1.base_shear_vertical",
             "pier5.base_moment_longitudinal", "bridge_midpoint.lateral_moment", "bridge_midpoint.vertical_shear",
             "bridge_midpoint.relative_lateral_displacement"]
    case = small_case("monte_carlo", train__vehicles=[], excitation__sources=["earthquake"], outputs__names=names)
    assert_pem_within_monte_carlo(case, names, ["N", "N*m", "N", "N*m", "N*m", "N", "m"])


def test_pem_bearing_forces_agree_with_a_monte_carlo_estimate(small_case):
    names = ["bearing2.force_lateral", "bearing2.force_vertical", "bearing1.force_lateral", "bearing3.force_vertical"]
    case = small_case("monte_carlo", bridge={"spans": [32, 32, 32], "deck_elements": 24, "joints": [SS, SS],
                                             "n_modes": 10},
                      train__vehicles=[], excitation__sources=["earthquake"], outputs__names=names)
    assert_pem_within_monte_carlo(case, names, ["N", "N", "N", "N"])


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("pier7.base_shear_lateral", "unknown point 'pier7'"),
        ("pier3.base_torque", "pier quantity 'base_torque'; allowed base_shear_longitudinal"),
    ],
)
def test_bad_pier_output_names(name, fragment):
    with pytest.raises(InputError, match=fragment):
        parse_output(name, {}, 0, 400.0, n_piers=6)


SS = "simply_supported"


@pytest.mark.parametrize("component, kind", [(2, "force_vertical"), (0, "force_lateral")])
def test_a_simply_supported_span_puts_half_a_load_on_each_bearing(component, kind):
    spec = BridgeSpec(spans=(32.0, 32.0, 32.0), deck_elements=24, pier_heights=(8.0, 20.0), joints=(SS, SS),
                      bearing_stiffness=(3e9, 5e9, 7e9, 2e10), n_modes=6)
    bridge = build_bridge(spec)
    assert bridge.n_bearings == 4 == spec.n_bearings
    load = 1.0e6
    u, _ = _static_field(bridge, 32.0 + 11.0, component, load)  # on the middle span, off centre
    forces = [bridge.member_force_row("bearing", b, kind) @ u for b in range(4)]
    # the middle span rests on bearing2 (joint 1, right-span start) and bearing3 (joint 2, left-span
    # end) and turns freely on them: statically determinate, whatever the bearing stiffness
    np.testing.assert_allclose(forces[1] + forces[2], -load, rtol=1e-9)
    np.testing.assert_allclose(forces[1] * 32.0, -load * (32.0 - 11.0), rtol=1e-6)
    # the outer spans only follow the piers' motion as rigid bodies
    assert max(abs(forces[0]), abs(forces[3])) < 1e-6 * load


def test_bearing_outputs_run_through_pem(small_case):
    names = ["bearing1.force_lateral", "bearing2.force_vertical", "bearing2.force_longitudinal",
             "bearing1.force_longitudinal"]
    case = small_case("pem", bridge={"spans": [32, 32], "deck_elements": 16, "joints": [SS], "n_modes": 8},
                      train__vehicles=[], outputs__names=names)
    response = run_pem_case(case)
    sd = np.sqrt(response.all_variances()[-1]).max(axis=-1)
    assert response.units[:4] == ("N", "N", "N", "N")
    assert np.all(sd[:3] > 0) and sd[3] == 0.0  # bearing1 is the left span's sliding end


def test_bearing_names_need_simply_supported_joints(small_case):
    with pytest.raises(InputError, match="unknown point 'bearing1'"):
        small_case("pem", outputs__names=["bearing1.force_lateral"])


def _deck_force(bridge, x: float, kind: str, u: np.ndarray) -> np.ndarray:
    """(lateral, 0, vertical) moment (N·m) or shear (N) at x from a full displacement u."""
    dofs, weights = bridge._deck_force_weights([x], kind)
    return (weights * u[dofs]).sum(axis=-1)[0]


@pytest.mark.parametrize("component", [0, 2])
def test_deck_moment_and_shear_of_a_simply_supported_span_are_the_statics(component):
    span, load = 32.0, 1.0e6
    bridge = build_bridge(BridgeSpec(spans=(span,), deck_elements=8, n_modes=4))
    u, _ = _static_field(bridge, span / 2, component, load)
    # a point load at a node: the cubic elements give the exact piecewise linear moment
    for x in (span / 4, 0.3 * span):
        assert _deck_force(bridge, x, "moment", u)[component] == pytest.approx(load * x / 2, rel=1e-9)
        assert _deck_force(bridge, x, "shear", u)[component] == pytest.approx(load / 2, rel=1e-9)
    assert _deck_force(bridge, 0.75 * span, "shear", u)[component] == pytest.approx(-load / 2, rel=1e-9)


def test_a_uniform_settlement_bends_no_deck(paper):
    for column in (0, 1):  # all foundations lateral, then vertical
        unit = np.zeros(paper.n_support)
        unit[paper.foundation_support_index[:, column]] = 1.0
        x = np.linspace(1.0, 399.0, 17)
        for kind in ("moment", "shear"):
            values = paper.deck_force_support_values(x, kind) @ unit
            scale = np.abs(paper.deck_force_support_values(x, kind)).max()
            assert np.abs(values).max() < 1e-8 * scale


def test_deck_forces_need_the_deck_rigidity(paper):
    from dataclasses import replace

    from tbsym.solve.model.fe_bridge import FEBridge

    bare = FEBridge(replace(paper.assembled, deck_rigidity=None, source="my_bridge/bridge.json"), 4)
    with pytest.raises(InputError, match="my_bridge/bridge.json: deck_rigidity: not given"):
        bare.deck_force_modal_values([10.0], "moment")
