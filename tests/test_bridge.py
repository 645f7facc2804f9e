"""The bridge FE model: the paper's frequencies, closed-form beams, rigid-body checks, the support
partition, the deck interpolation, validation and the ``tbsym modes`` command."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.model.bridge import DOFS_PER_NODE, BridgeSpec, PierSection, Section, build_bridge

UX, UY, UZ, RX, RY, RZ = range(6)


@pytest.fixture(scope="module")
def paper():
    return build_bridge(BridgeSpec.paper())


def nth(model, label, n):
    """Frequency (rad/s) of the n-th mode (1-based) labelled ``label``."""
    return [w for w, lab in zip(model.omega, model.mode_labels) if lab == label][n - 1]


# --- the paper's bridge ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "label, n, printed",
    [("vertical", 1, 11.42), ("lateral", 1, 15.38), ("lateral", 3, 17.55), ("lateral", 5, 22.63)],
)
def test_paper_frequencies_within_a_tenth_of_a_percent(paper, label, n, printed):
    assert nth(paper, label, n) == pytest.approx(printed, rel=1e-3)


def test_paper_frequencies_do_not_change_past_four_pier_elements(paper):
    finer = build_bridge(replace(BridgeSpec.paper(), pier_elements=8, n_modes=20))
    for label, n in [("vertical", 1), ("lateral", 1), ("lateral", 3), ("lateral", 5)]:
        assert nth(finer, label, n) == pytest.approx(nth(paper, label, n), rel=1e-3)


def test_paper_sizes_and_foundations(paper):
    assert paper.length == 400.0
    np.testing.assert_allclose(paper.pier_x, [40, 104, 168, 232, 296, 360])
    np.testing.assert_allclose(paper.foundation_x, [0, 40, 104, 168, 232, 296, 360, 400])
    # 101 deck nodes + 6 piers × 4 nodes, 6 DOFs each; supports: 4 + 3 at the ends, 6 per pier base
    assert paper.n_support == 4 + 3 + 36
    assert paper.n_free == 6 * (101 + 24) - paper.n_support
    assert paper.n_modes == 60 and paper.omega.shape == (60,)
    assert paper.foundation_support_index.shape == (8, 2)
    for k, (iy, iz) in enumerate(paper.foundation_support_index):
        assert paper.support_labels[iy] == (k, "uy") and paper.support_labels[iz] == (k, "uz")
        node_y, dof_y = divmod(paper.support_dofs[iy], DOFS_PER_NODE)
        node_z, dof_z = divmod(paper.support_dofs[iz], DOFS_PER_NODE)
        assert (dof_y, dof_z) == (UY, UZ) and node_y == node_z
        assert paper.node_xyz[node_y, 0] == pytest.approx(paper.foundation_x[k])
        # the ends are at deck level, the pier foundations at the pier base (z = +16 m, down)
        expected_depth = 0.0 if k in (0, 7) else 16.0
        assert paper.node_xyz[node_y, 2] == pytest.approx(expected_depth)
    assert len(set(paper.support_dofs) | set(paper.free_dofs)) == 6 * paper.n_nodes


def test_modes_are_mass_orthonormal_stiffness_diagonal_and_ascending(paper):
    phi = paper.mode_shapes
    np.testing.assert_allclose(phi.T @ (paper.Mbb @ phi), np.eye(paper.n_modes), atol=1e-10)
    np.testing.assert_allclose(phi.T @ (paper.Kbb @ phi), np.diag(paper.omega**2), atol=1e-8 * paper.omega[-1] ** 2)
    assert np.all(np.diff(paper.omega) > 0)
    # each is an eigenpair of (Kbb, Mbb)
    residual = paper.Kbb @ phi - (paper.Mbb @ phi) * paper.omega**2
    assert np.linalg.norm(residual, axis=0).max() < 1e-8 * np.linalg.norm(paper.Kbb @ phi, axis=0).max()
    assert set(paper.mode_labels) <= {"vertical", "lateral", "torsional", "longitudinal"}


def test_rayleigh_damping_on_the_modes(paper):
    spec = paper.spec
    np.testing.assert_allclose(
        paper.modal_damping, spec.rayleigh_alpha + spec.rayleigh_beta * paper.omega**2, rtol=1e-9
    )
    np.testing.assert_allclose(paper.damping_ratio, paper.modal_damping / (2 * paper.omega), rtol=1e-12)
    # the β reading gives about 1 % in the first modes (docs/model.md §4), not the literal 90 %
    assert 0.005 < paper.damping_ratio[0] < 0.02


def _rigid_motions(model):
    """Six rigid-body fields (n_dof, 6): translations x, y, z and rotations about x, y, z."""
    xyz = model.node_xyz
    fields = []
    for translation, rotation in [(e, np.zeros(3)) for e in np.eye(3)] + [(np.zeros(3), e) for e in np.eye(3)]:
        nodal = np.hstack([translation + np.cross(rotation, xyz), np.tile(rotation, (len(xyz), 1))])
        fields.append(nodal.ravel())
    return np.column_stack(fields)


def test_rigid_motion_of_unrestrained_bridge_has_no_elastic_force(paper):
    rigid = _rigid_motions(paper)
    force = paper.K @ rigid
    scale = spla.norm(paper.K, 1) * np.abs(rigid).max(axis=0)
    assert np.all(np.abs(force).max(axis=0) < 1e-11 * scale)


def test_rigid_translation_carries_the_whole_mass(paper):
    spec = paper.spec
    mass = spec.deck.density * spec.deck.area * paper.length + len(paper.pier_x) * (
        spec.pier.density * spec.pier.area * spec.pier_height
    )
    rigid = _rigid_motions(paper)
    for axis in range(3):
        assert rigid[:, axis] @ (paper.M @ rigid[:, axis]) == pytest.approx(mass, rel=1e-12)


# --- support motion ----------------------------------------------------------------------------


def test_static_influence_solves_the_free_equations(paper):
    r = paper.static_influence
    residual = paper.Kbb @ r + paper.Kbs.toarray()
    assert np.abs(residual).max() < 1e-9 * np.abs(paper.Kbs.toarray()).max()


@pytest.mark.parametrize("component", [0, 1])  # lateral y, vertical z
def test_uniform_support_translation_moves_the_bridge_rigidly(paper, component):
    unit = np.zeros(paper.n_support)
    unit[paper.foundation_support_index[:, component]] = 1.0
    free_field = paper.static_influence @ unit
    expected = _rigid_motions(paper)[paper.free_dofs, 1 + component]
    np.testing.assert_allclose(free_field, expected, atol=1e-9)
    x = np.linspace(0.0, paper.length, 37)
    deck = paper.deck_support_values(x) @ unit  # (nx, 3)
    np.testing.assert_allclose(deck[:, 2 * component], 1.0, atol=1e-9)
    np.testing.assert_allclose(deck[:, 1], 0.0, atol=1e-9)
    # the earthquake load of a uniform motion is the classical −Φᵀ·M·r (Eq. 17)
    rigid_full = _rigid_motions(paper)[:, 1 + component]
    classical = -paper.mode_shapes.T @ (paper.M @ rigid_full)[paper.free_dofs]
    np.testing.assert_allclose(paper.earthquake_modal_load @ unit, classical, rtol=1e-8, atol=1e-8 * np.abs(classical).max())


def test_deck_support_values_at_the_ends_are_the_unit_support_displacements(paper):
    values = paper.deck_support_values([0.0, paper.length])  # (2, 3, n_support)
    for end, k in [(0, 0), (1, 7)]:
        expected = np.zeros((3, paper.n_support))
        labels = {name: i for i, (f, name) in enumerate(paper.support_labels) if f == k}
        expected[0, labels["uy"]] = 1.0
        expected[1, labels["rx"]] = 1.0
        expected[2, labels["uz"]] = 1.0
        assert np.array_equal(values[end], expected)


# --- deck interpolation -------------------------------------------------------------------------


def test_deck_values_read_together_are_the_modal_and_support_values(paper):
    x = np.random.default_rng(7).uniform(0.0, paper.length, 23)
    modal, support = paper.deck_values(x)
    np.testing.assert_allclose(modal, paper.deck_modal_values(x), rtol=1e-14, atol=1e-14 * np.abs(modal).max())
    np.testing.assert_allclose(support, paper.deck_support_values(x), rtol=1e-14, atol=1e-14)


def test_interpolation_reproduces_nodal_values(paper):
    x = paper.deck_x
    values = paper.deck_modal_values(x)
    full = paper.full_vector(paper.mode_shapes)
    nodes = DOFS_PER_NODE * np.arange(len(x))
    np.testing.assert_allclose(values[:, 0], full[nodes + UY], atol=1e-15)
    np.testing.assert_allclose(values[:, 1], full[nodes + RX], atol=1e-15)
    np.testing.assert_allclose(values[:, 2], full[nodes + UZ], atol=1e-15)


def test_bending_interpolation_is_c1_with_the_right_rotation_signs(paper):
    """dYb/dx = θz and dZb/dx = −θy (z down, right-handed), from both sides of interior nodes."""
    full = paper.full_vector(paper.mode_shapes)
    nodes = np.arange(1, len(paper.deck_x) - 1, 7)
    x = paper.deck_x[nodes]
    step = 1e-5 * paper.element_length
    at = paper.deck_modal_values(x)
    left = (at - paper.deck_modal_values(x - step)) / step
    right = (paper.deck_modal_values(x + step) - at) / step
    theta_z = full[DOFS_PER_NODE * nodes + RZ]
    theta_y = full[DOFS_PER_NODE * nodes + RY]
    scale = np.abs(theta_z).max() + np.abs(theta_y).max()
    for side in (left, right):
        np.testing.assert_allclose(side[:, 0], theta_z, atol=1e-4 * scale)
        np.testing.assert_allclose(side[:, 2], -theta_y, atol=1e-4 * scale)
    # torsion is linear: continuous, but its slope jumps; values continuous from both sides
    np.testing.assert_allclose(paper.deck_modal_values(x - step)[:, 1], at[:, 1], atol=1e-4 * np.abs(at[:, 1]).max())


def test_dof_interpolation_matrix_agrees_with_the_modal_and_support_values(paper):
    x = np.random.default_rng(1).uniform(0.0, paper.length, 44)
    w = paper.deck_dof_interpolation(x)
    assert w.shape == (3 * len(x), 6 * paper.n_nodes)
    modes = (w @ paper.full_vector(paper.mode_shapes)).reshape(len(x), 3, -1)
    np.testing.assert_allclose(modes, paper.deck_modal_values(x), rtol=1e-12, atol=1e-15)
    support_full = paper.full_vector(paper.static_influence, np.eye(paper.n_support))
    support = (w @ support_full).reshape(len(x), 3, -1)
    np.testing.assert_allclose(support, paper.deck_support_values(x), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("bad", [-0.5, 400.5, float("nan"), float("inf")])
def test_deck_position_outside_the_deck_is_an_input_error(paper, bad):
    with pytest.raises(InputError, match=r"^deck position x = (-0\.5|400\.5|nan|inf) m: expected"):
        paper.deck_modal_values([10.0, bad])


# --- closed-form beams: a single simply supported span -------------------------------------------

BEAM = Section(area=2.0, I_lateral=3.0, I_vertical=0.5, torsion_constant=0.8, youngs_modulus=3e10, density=2400.0, poisson_ratio=0.25)
SPAN = 50.0


def _single_span(n_elements, n_modes=40):
    return build_bridge(BridgeSpec(spans=(SPAN,), deck=BEAM, deck_elements=n_elements, n_modes=n_modes))


def _first(model, label, count=5):
    return np.array([w for w, lab in zip(model.omega, model.mode_labels) if lab == label][:count])


def test_simply_supported_frequencies_converge_at_fourth_order_in_both_planes():
    n = np.arange(1, 6)
    g = BEAM.youngs_modulus / (2 * (1 + BEAM.poisson_ratio))
    exact = {
        "vertical": (n * np.pi / SPAN) ** 2 * math.sqrt(BEAM.youngs_modulus * BEAM.I_vertical / (BEAM.density * BEAM.area)),
        "lateral": (n * np.pi / SPAN) ** 2 * math.sqrt(BEAM.youngs_modulus * BEAM.I_lateral / (BEAM.density * BEAM.area)),
        # torsion fixed at both ends, axial fixed–free: linear elements, second order
        "torsional": n * np.pi / SPAN * math.sqrt(g / BEAM.density),
        "longitudinal": (2 * n - 1) * np.pi / (2 * SPAN) * math.sqrt(BEAM.youngs_modulus / BEAM.density),
    }
    order = {"vertical": 4, "lateral": 4, "torsional": 2, "longitudinal": 2}
    coarse, fine = _single_span(16, 60), _single_span(32, 60)
    for label, values in exact.items():
        e_coarse = _first(coarse, label) / values - 1
        e_fine = _first(fine, label) / values - 1
        assert np.all(e_fine > 0), label  # consistent mass bounds from above
        assert np.all(e_fine < 2e-2), label
        rate = np.log2(e_coarse / e_fine)
        assert np.all(np.abs(rate - order[label]) < 0.2), (label, rate)


@pytest.mark.parametrize("component, inertia", [(0, BEAM.I_lateral), (2, BEAM.I_vertical)])
def test_midspan_deflection_under_a_point_load(component, inertia):
    """P·L³/(48·E·I), positive along the load (z down). Hermite elements are nodally exact, so with
    midspan on a node the deflection is exact; inside an element the interpolated value
    converges at third order (the kink of the third derivative under the load)."""
    load = 1.0e6  # N
    exact = load * SPAN**3 / (48 * BEAM.youngs_modulus * inertia)

    def midspan(n_elements):
        model = _single_span(n_elements, n_modes=3)
        w = model.deck_dof_interpolation([SPAN / 2])
        force = np.zeros(3)
        force[component] = load
        u = spla.spsolve(model.Kbb, (w.T @ force)[model.free_dofs])  # consistent nodal load
        return (w @ model.full_vector(u))[component]

    for n in (2, 6, 20):
        assert midspan(n) == pytest.approx(exact, rel=1e-10)
    errors = [abs(midspan(n) / exact - 1) for n in (11, 21, 41)]
    rates = np.log(np.array(errors[:-1]) / errors[1:]) / np.log(np.array([21, 41]) / [11, 21])
    assert np.all(np.abs(rates - 3) < 0.15), rates


def test_dense_path_for_nearly_all_modes_agrees_with_shift_invert():
    every = build_bridge(BridgeSpec(spans=(SPAN,), deck=BEAM, deck_elements=2, n_modes=11))
    assert every.n_free == 11
    few = build_bridge(BridgeSpec(spans=(SPAN,), deck=BEAM, deck_elements=2, n_modes=5))
    np.testing.assert_allclose(every.omega[:5], few.omega, rtol=1e-10)


# --- validation -------------------------------------------------------------------------------


def test_empty_table_is_the_paper_bridge():
    assert BridgeSpec.from_dict({}) == BridgeSpec.paper()
    spec = BridgeSpec.from_dict({"spans": [30, 30], "deck_elements": 12, "deck": {"area": 5.0}, "pier": {"I_lateral": 9}})
    assert spec.spans == (30.0, 30.0) and spec.deck.area == 5.0 and spec.deck.I_lateral == 134.0
    assert spec.pier.I_lateral == 9.0 and spec.pier.I_longitudinal == 2.4


@pytest.mark.parametrize(
    "table, message",
    [
        ({"spans": [40, 64, -3]}, r"^bridge\.spans\[2\] = -3: expected a finite number > 0$"),
        ({"spans": []}, r"bridge\.spans = \[\]"),
        ({"spans": "40"}, r"bridge\.spans = '40'"),
        ({"spans": [40, float("nan")]}, r"bridge\.spans\[1\] = nan"),
        ({"spans": [40, 41]}, r"bridge\.spans = .*x = 40 m is not a deck node"),
        ({"spans": [10, 10, 10], "deck_elements": 2}, r"bridge\.deck_elements = 2: expected at least one element per span"),
        ({"deck_elements": 0}, r"bridge\.deck_elements = 0: expected an integer >= 1"),
        ({"deck_elements": 100.5}, r"bridge\.deck_elements = 100\.5"),
        ({"pier_elements": 0}, r"bridge\.pier_elements = 0"),
        ({"pier_height": 0}, r"bridge\.pier_height = 0: expected a finite number > 0"),
        ({"n_modes": 5000}, r"bridge\.n_modes = 5000: expected at most 707"),
        ({"rayleigh_beta": -1e-3}, r"bridge\.rayleigh_beta = -0\.001: expected a finite number >= 0"),
        ({"deck": {"I_vertical": float("inf")}}, r"bridge\.deck\.I_vertical = inf"),
        ({"deck": {"I_longitudinal": 1.0}}, r"bridge\.deck\.I_longitudinal: unknown key"),
        ({"pier": {"area": -6.2}}, r"bridge\.pier\.area = -6\.2"),
        ({"pier": {"poisson_ratio": 0.7}}, r"bridge\.pier\.poisson_ratio = 0\.7"),
        ({"pier": 3}, r"bridge\.pier = 3: expected a table"),
        ({"piers": 6}, r"bridge\.piers: unknown key"),
        ({"longitudinal_restraint": "middle"}, r"bridge\.longitudinal_restraint = 'middle'"),
    ],
)
def test_bad_tables_name_the_field_and_value(table, message):
    with pytest.raises(InputError, match=message):
        BridgeSpec.from_dict(table)


def test_direct_construction_is_validated_too():
    with pytest.raises(InputError, match=r"BridgeSpec\.spans\[0\] = 0"):
        BridgeSpec(spans=(0.0, 10.0))
    with pytest.raises(InputError, match=r"PierSection\.density = -1"):
        replace(PierSection.paper(), density=-1)


def test_single_span_without_piers_and_other_restraints():
    model = build_bridge(BridgeSpec(spans=(SPAN,), deck=BEAM, deck_elements=8, n_modes=4, longitudinal_restraint="both"))
    assert len(model.pier_x) == 0 and model.foundation_support_index.shape == (2, 2)
    assert model.n_support == 8 and model.n_free == 6 * 9 - 8


# --- the command --------------------------------------------------------------------------------


def test_modes_json(capsys):
    assert main(["modes", "--n", "12", "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    assert len(modes) == 12
    omega = [m["omega"] for m in modes]
    assert omega == sorted(omega)
    assert all(m["hz"] == pytest.approx(m["omega"] / (2 * math.pi)) for m in modes)
    vertical = [m["omega"] for m in modes if m["direction"] == "vertical"]
    lateral = [m["omega"] for m in modes if m["direction"] == "lateral"]
    assert vertical[0] == pytest.approx(11.42, rel=1e-3) and lateral[0] == pytest.approx(15.38, rel=1e-3)


def test_modes_reads_the_bridge_table_of_a_case(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text('title = "two spans"\n[bridge]\nspans = [32, 32]\ndeck_elements = 16\nn_modes = 6\n[bridge.pier]\nI_lateral = 20.0\n')
    assert main(["modes", str(case)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 + 6 and "omega" in lines[0]


@pytest.mark.parametrize(
    "argv_tail, contents, fragment",
    [
        (["--n", "0"], None, "--count = '0'"),
        (["--n", "x"], None, "--count = 'x'"),
        (["--n", "100000"], None, "--count = 100000: expected at most 707"),
        ([], '[bridge]\nspans = [40, -3]\n', "bridge.spans[1] = -3"),
        ([], '[bridge\n', "not valid TOML"),
        ([], "[bridge]\nspan = 3\n", "bridge.span: unknown key"),
        ([], "bridge = 3\n", "expected a [bridge] table"),
        ([], False, "no such case file"),
    ],
)
def test_modes_bad_input_exits_2_with_one_line(tmp_path, capsys, argv_tail, contents, fragment):
    argv = ["modes"]
    if contents is not None:
        case = tmp_path / "case.toml"
        if contents is not False:
            case.write_text(contents)
        argv.append(str(case))
    assert main(argv + argv_tail) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], captured.err
    if contents is not None:
        assert str(tmp_path / "case.toml") in lines[0]
