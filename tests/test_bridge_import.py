"""Bridges from outside tbsym: the exchange folder (round trip of the built-in bridge, an
independently assembled beam, damping matrices, bad folders), the ``[bridge] model`` case key, and
openseespy scripts (the paper's bridge in examples/opensees against the built-in one, fixities,
bad scripts). The openseespy tests skip, saying why, where openseespy cannot run."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods.runner import run_pem_case
from tbsym.solve.model import beam
from tbsym.solve.model.assembled_bridge import AssembledBridge
from tbsym.solve.model.bridge import BridgeSpec, build_bridge
from tbsym.solve.model.bridge_folder import read_bridge_folder, write_bridge_folder
from tbsym.solve.model.bridge_import import bridge_spec_from_dict
from tbsym.solve.model.fe_bridge import FEBridge


@pytest.fixture(scope="module")
def paper():
    return build_bridge()


@pytest.fixture(scope="module")
def paper_folder(paper, tmp_path_factory):
    folder = tmp_path_factory.mktemp("exchange") / "paper"
    write_bridge_folder(paper.assembled, folder)
    return folder


@pytest.mark.parametrize("matrix_format", ["mtx", "npz"])
def test_round_trip_of_the_built_in_bridge_keeps_its_modes(paper, tmp_path, matrix_format):
    write_bridge_folder(paper.assembled, tmp_path, matrix_format)
    spec = bridge_spec_from_dict({"model": "."}, base_dir=tmp_path)
    imported = build_bridge(spec)
    np.testing.assert_allclose(imported.omega, paper.omega, rtol=1e-12)
    np.testing.assert_allclose(imported.modal_damping, paper.modal_damping, rtol=1e-12)
    assert imported.mode_labels == paper.mode_labels
    np.testing.assert_array_equal(imported.assembled.deck_rigidity, paper.assembled.deck_rigidity)
    np.testing.assert_array_equal(imported.foundation_x, paper.foundation_x)
    x = np.linspace(0.0, paper.length, 57)
    scale = np.abs(paper.deck_support_values(x)).max()
    assert np.abs(imported.deck_support_values(x) - paper.deck_support_values(x)).max() < 1e-12 * scale
    # mode signs are fixed by the largest component, so the shapes agree one by one
    assert np.abs(imported.deck_modal_values(x) - paper.deck_modal_values(x)).max() < 1e-9 * np.abs(
        paper.deck_modal_values(x)).max()


@pytest.fixture(scope="module")
def small_built_in(small_case):
    """The shared small PEM case on the built-in bridge."""
    return run_pem_case(small_case())


def test_round_trip_gives_the_small_case_sds_to_1e_9(small_case, small_built_in, paper_folder):
    built_in = small_built_in
    imported_case = small_case(bridge={"model": str(paper_folder), "n_modes": 10})
    assert imported_case.bridge.length == 400.0
    imported = run_pem_case(imported_case)
    sd, sd_built_in = np.sqrt(imported.variance), np.sqrt(built_in.variance)
    scale = sd_built_in.max(axis=-1, keepdims=True)
    assert sd_built_in.max() > 0
    assert np.max(np.abs(sd - sd_built_in) / scale) < 1e-9


def _graded_beam(n_elements: int, span: float, section, rayleigh=(0.1, 1e-3)) -> AssembledBridge:
    """A simply supported straight beam on unequal elements, assembled here from beam.py alone."""
    edges = span * (np.linspace(0.0, 1.0, n_elements + 1) + 0.3 * np.sin(np.linspace(0.0, np.pi, n_elements + 1)) / n_elements)
    n_dof = 6 * (n_elements + 1)
    K, M = np.zeros((n_dof, n_dof)), np.zeros((n_dof, n_dof))
    G = beam.shear_modulus(section.youngs_modulus, section.poisson_ratio)
    for e in range(n_elements):
        h = edges[e + 1] - edges[e]
        k = beam.local_stiffness(h, section.youngs_modulus, G, section.area, section.torsion_constant,
                                 section.I_vertical, section.I_lateral)
        m = beam.local_mass(h, section.density, section.area, section.torsion_constant)
        dofs = np.arange(6 * e, 6 * e + 12)
        K[np.ix_(dofs, dofs)] += k
        M[np.ix_(dofs, dofs)] += m
    xyz = np.column_stack([edges, np.zeros_like(edges), np.zeros_like(edges)])
    return AssembledBridge(
        node_xyz=xyz, dof_map=np.arange(n_dof).reshape(-1, 6), M=sp.csr_matrix(M), K=sp.csr_matrix(K),
        deck_nodes=np.arange(n_elements + 1), foundations=((0, (0, 1, 2, 3)), (n_elements, (1, 2, 3))),
        rayleigh=rayleigh, source="graded beam",
    )


def test_graded_simply_supported_beam_matches_the_closed_form_frequencies():
    section = BridgeSpec.paper().deck
    span = 32.0
    bridge = FEBridge(_graded_beam(24, span, section), n_modes=12)
    line_mass = section.density * section.area
    for inertia, label in ((section.I_vertical, "vertical"), (section.I_lateral, "lateral")):
        omega = [w for w, lab in zip(bridge.omega, bridge.mode_labels) if lab == label][:3]
        for n, w in enumerate(omega, start=1):
            exact = (n * math.pi / span) ** 2 * math.sqrt(section.youngs_modulus * inertia / line_mass)
            assert w == pytest.approx(exact, rel=2e-5)


def test_deck_interpolation_on_unequal_elements_is_exact_for_a_cubic():
    bridge = FEBridge(_graded_beam(7, 20.0, BridgeSpec.paper().deck), n_modes=4)
    nodes_x = bridge.deck_x
    # a cubic lateral field v(x) with θz = v', a vertical one w(x) with θy = −w', linear torsion
    v, dv = (lambda s: 1e-3 * (s**3 - 4 * s**2 + s)), (lambda s: 1e-3 * (3 * s**2 - 8 * s + 1))
    w, dw = (lambda s: 2e-4 * (s**3 + s)), (lambda s: 2e-4 * (3 * s**2 + 1))
    u = np.zeros(bridge.n_dof)
    u[1::6], u[5::6], u[2::6], u[4::6], u[3::6] = v(nodes_x), dv(nodes_x), w(nodes_x), -dw(nodes_x), 0.01 * nodes_x
    x = np.linspace(0.0, 20.0, 91)
    values = (bridge.deck_dof_interpolation(x) @ u).reshape(-1, 3)
    np.testing.assert_allclose(values[:, 0], v(x), atol=1e-12 * np.abs(v(x)).max())
    np.testing.assert_allclose(values[:, 1], 0.01 * x, atol=1e-14)
    np.testing.assert_allclose(values[:, 2], w(x), atol=1e-12 * np.abs(w(x)).max())


def test_a_damping_matrix_is_projected_on_the_modes(tmp_path):
    beam_bridge = _graded_beam(10, 30.0, BridgeSpec.paper().deck)
    alpha, beta = 0.3, 2e-3
    with_matrix = replace(beam_bridge, rayleigh=None, damping=alpha * beam_bridge.M + beta * beam_bridge.K)
    write_bridge_folder(with_matrix, tmp_path)
    assert json.loads((tmp_path / "bridge.json").read_text())["damping"] == "C.mtx"
    bridge = FEBridge(read_bridge_folder(tmp_path), n_modes=6)
    np.testing.assert_allclose(bridge.modal_damping, alpha + beta * bridge.omega**2, rtol=1e-9)
    # the case's α, β replace the folder's C
    spec = bridge_spec_from_dict({"model": str(tmp_path), "n_modes": 6, "rayleigh_alpha": 1.0, "rayleigh_beta": 0.0})
    np.testing.assert_allclose(build_bridge(spec).modal_damping, 1.0, rtol=1e-9)


# --- bad folders --------------------------------------------------------------------------------


def _copy_with(folder, tmp_path, change):
    import shutil

    target = tmp_path / "changed"
    shutil.copytree(folder, target)
    description = json.loads((target / "bridge.json").read_text())
    change(description, target)
    (target / "bridge.json").write_text(json.dumps(description))
    return target


def _asymmetric(d, folder):
    K = scipy.io.mmread(str(folder / "K.mtx")).tocsr()
    K[5, 9] += 1e3 * abs(K).max()
    scipy.io.mmwrite(str(folder / "K.mtx"), K)


def _smaller_mass(d, folder):
    scipy.io.mmwrite(str(folder / "M.mtx"), scipy.io.mmread(str(folder / "M.mtx")).tocsr()[:-6, :-6])


def _swap_deck_nodes(d, folder):
    d["deck_line"][3], d["deck_line"][4] = d["deck_line"][4], d["deck_line"][3]


@pytest.mark.parametrize(
    "change, fragment",
    [
        (_asymmetric, "K is not symmetric"),
        (_smaller_mass, "M is 744 × 744: expected 750 × 750"),
        (_swap_deck_nodes, "deck_line: node 3 at x = 12 m follows node 4 at x = 16 m: expected the deck nodes in ascending x"),
        (lambda d, f: d["deck_line"].append(999), "deck_line[101] = 999: no such node tag"),
        (lambda d, f: d["foundations"][0].update(restrained=["ux", "uz"]),
         "foundations: node 0 restrains ['ux', 'uz']: expected uy and uz restrained"),
        (lambda d, f: d.update(foundations=d["foundations"][:1]), "free-free stiffness"),
        (lambda d, f: d.update(stiffness="K.csv"), "stiffness = 'K.csv': expected a file name ending in .mtx"),
        (lambda d, f: d.update(mass="missing.mtx"), "missing.mtx: mass: file not found"),
        (lambda d, f: d["nodes"][0].update(dofs=[0, 1, 2]), "nodes[0] = "),
        (lambda d, f: d.pop("damping"), "damping: none given"),
    ],
)
def test_bad_folder_is_one_line_naming_the_file_and_item(paper_folder, tmp_path, change, fragment):
    folder = _copy_with(paper_folder, tmp_path, change)
    with pytest.raises(InputError) as raised:
        build_bridge(bridge_spec_from_dict({"model": str(folder), "n_modes": 6}))
    message = str(raised.value)
    assert fragment in message and "\n" not in message
    assert str(folder) in message


def test_case_keys_of_an_imported_bridge_are_checked(paper_folder, small_case, tmp_path):
    with pytest.raises(InputError, match=r"bridge.model = 'nowhere': .* does not exist"):
        small_case(bridge={"model": "nowhere"})
    with pytest.raises(InputError, match="bridge.deck_line: only with opensees"):
        small_case(bridge={"model": str(paper_folder), "deck_line": [1, 2]})
    with pytest.raises(InputError, match="give rayleigh_alpha .* together"):
        small_case(bridge={"model": str(paper_folder), "rayleigh_beta": 0.1})
    with pytest.raises(InputError, match="bridge.n_modes = 9999: expected at most 707"):
        small_case(bridge={"model": str(paper_folder), "n_modes": 9999})


def test_modes_and_run_commands_read_the_model_key(paper, paper_folder, tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(f'[bridge]\nmodel = "{paper_folder.name}"\nn_modes = 8\n')
    (tmp_path / paper_folder.name).symlink_to(paper_folder, target_is_directory=True)
    assert main(["modes", str(case), "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    np.testing.assert_allclose([m["omega"] for m in modes], paper.omega[:8], rtol=1e-12)
    # a bad folder: exit 2, one line, nothing written
    broken = _copy_with(paper_folder, tmp_path, _swap_deck_nodes)
    case.write_text(f'[bridge]\nmodel = "{broken.name}"\n')
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "deck_line: node 3" in err and len(err.splitlines()) == 1
    assert not out.exists() and not [p for p in tmp_path.iterdir() if "partial" in p.name]


# --- OpenSeesPy ---------------------------------------------------------------------------------

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "opensees"


def _openseespy_problem() -> str:
    """'' if openseespy loads here (checked in a child: OpenSees stays out of the test process)."""
    done = subprocess.run([sys.executable, "-c", "from tbsym.solve.model.opensees_export import load_openseespy\n"
                           "load_openseespy()"], capture_output=True, text=True, timeout=120)
    return "" if done.returncode == 0 else (done.stderr.strip().splitlines() or ["unknown error"])[-1]


OPENSEESPY_PROBLEM = _openseespy_problem()
needs_openseespy = pytest.mark.skipif(bool(OPENSEESPY_PROBLEM),
                                      reason=f"openseespy cannot run here: {OPENSEESPY_PROBLEM}")


@needs_openseespy
def test_opensees_paper_bridge_has_the_built_in_frequencies(paper, capsys):
    assert main(["modes", str(EXAMPLES / "case.toml"), "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    omega = np.array([m["omega"] for m in modes[:24]])
    # acceptance: 0.1 %; both are the same Euler–Bernoulli frame with consistent masses
    np.testing.assert_allclose(omega, paper.omega[:24], rtol=1e-3)
    assert [m["direction"] for m in modes[:24]] == paper.mode_labels[:24]


@needs_openseespy
def test_opensees_paper_bridge_gives_the_small_case_sds(small_case, small_built_in):
    built_in = small_built_in
    imported = run_pem_case(small_case(bridge={"opensees": str(EXAMPLES / "paper_bridge.py"), "n_modes": 10}))
    sd, sd_built_in = np.sqrt(imported.variance), np.sqrt(built_in.variance)
    peak = sd_built_in.max(axis=-1)
    assert peak.min() > 0
    np.testing.assert_allclose(sd.max(axis=-1), peak, rtol=1e-2)


@needs_openseespy
@pytest.mark.slow
def test_opensees_example_case_gives_the_default_case_max_sds(tmp_path):
    """`tbsym run examples/opensees/case.toml` against `tbsym run` (the default case): max SDs within 1 %."""
    import xarray as xr

    assert main(["run", str(EXAMPLES / "case.toml"), "--out", str(tmp_path / "opensees")]) == 0
    assert main(["run", "--out", str(tmp_path / "default")]) == 0
    with xr.open_dataset(tmp_path / "opensees" / "results.nc") as a, \
            xr.open_dataset(tmp_path / "default" / "results.nc") as b:
        sd_a, sd_b = (np.sqrt(d["variance"].values).max(axis=-1) for d in (a, b))
    np.testing.assert_allclose(sd_a, sd_b, rtol=1e-2)


_TWO_SPAN = '''
import openseespy.opensees as ops
ops.wipe()
ops.model("basic", "-ndm", 3, "-ndf", 6)
for i in range(9):
    ops.node(i + 1, 4.0 * i, 0.0, 0.0)
ops.geomTransf("Linear", 1, 0.0, 0.0, 1.0)
for e in range(8):
    ops.element("elasticBeamColumn", e + 1, e + 1, e + 2, 12.83, 2.5e10, 1.04e10, 51.9, 19.2, 134.0, 1,
                "-mass", 32075.0, "-cMass")
ops.fix(1, 1, 1, 1, 1, 0, 0)
ops.fix(5, 0, 1, 1, 0, 0, 0)
ops.fix(9, 0, 1, 1, 1, 0, 0)
deck_line = list(range(1, 10))
foundations = [1, 5, 9]
'''


@needs_openseespy
def test_opensees_script_fixities_become_foundations_and_supports(tmp_path):
    script = tmp_path / "two_span.py"
    script.write_text(_TWO_SPAN)
    spec = bridge_spec_from_dict({"opensees": "two_span.py", "n_modes": 6}, base_dir=tmp_path)
    bridge = build_bridge(spec)
    assert bridge.support_labels == [(0, "ux"), (0, "uy"), (0, "uz"), (0, "rx"), (1, "uy"), (1, "uz"),
                                     (2, "uy"), (2, "uz"), (2, "rx")]
    np.testing.assert_allclose(bridge.foundation_x, [0.0, 16.0, 32.0])
    # two equal simply supported spans, continuous: the first vertical mode is the single span's
    deck = BridgeSpec.paper().deck
    first_vertical = [w for w, lab in zip(bridge.omega, bridge.mode_labels) if lab == "vertical"][0]
    exact = (math.pi / 16.0) ** 2 * math.sqrt(deck.youngs_modulus * deck.I_vertical / (deck.density * deck.area))
    assert first_vertical == pytest.approx(exact, rel=1e-3)


@needs_openseespy
@pytest.mark.parametrize(
    "script, keys, fragment",
    [
        (_TWO_SPAN + "x = 1 / 0\n", {}, f"the script failed (line {_TWO_SPAN.count(chr(10)) + 1}): ZeroDivisionError"),
        ("import openseespy.opensees as ops\nops.wipe()\n", {}, "the script builds no model"),
        (_TWO_SPAN, {"deck_line": [1, 2, 99]}, "deck_line: node 99 does not exist"),
        (_TWO_SPAN, {"deck_line": [1, 3, 2, 4]}, "deck_line: node 2 at x = 4 m follows node 3 at x = 8 m"),
        (_TWO_SPAN, {"foundations": [1, 4, 9]}, "foundations: node 4 is not fixed"),
        (_TWO_SPAN.replace("ops.fix(9, 0, 1, 1, 1, 0, 0)", "ops.fix(9, 0, 1, 0, 1, 0, 0)"), {},
         "foundations: node 9 restrains ['uy', 'rx']: expected uy and uz"),
    ],
)
def test_bad_opensees_script_is_one_line_exit_2(tmp_path, capsys, script, keys, fragment):
    (tmp_path / "bridge.py").write_text(script)
    table = "".join(f"{key} = {value}\n" for key, value in keys.items())
    case = tmp_path / "case.toml"
    case.write_text(f'[bridge]\nopensees = "bridge.py"\nn_modes = 4\n{table}')
    assert main(["modes", str(case)]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "bridge.py" in err and len(err.splitlines()) == 1


def test_openseespy_that_does_not_load_is_an_input_error(tmp_path, monkeypatch):
    fake = tmp_path / "fake" / "openseespy"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "opensees.py").write_text("raise ImportError('libblas.so.3: cannot open shared object file')\n")
    monkeypatch.setenv("PYTHONPATH", str(fake.parent))
    (tmp_path / "bridge.py").write_text(_TWO_SPAN)
    with pytest.raises(InputError, match=r"bridge.py: openseespy is installed but does not load \(libblas"):
        bridge_spec_from_dict({"opensees": "bridge.py"}, base_dir=tmp_path)
