"""Vehicle matrices: SymPy derivation == hand-coded Appendix version == generated CasADi; CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_vehicle import load_table2, reference_matrices

from tbsym.cli import main
from tbsym.solve.model.vehicle import VehicleType, load_vehicle, natural_frequencies, vehicle_matrices
from tbsym.vehicle_schema import MATRIX_PARAMETERS

BLOCKS = ("Mvv", "Cvv", "Kvv", "Kvw", "Cvw", "Mww", "Cww", "Kww", "fg_v", "fg_w")


def sympy_matrices(derivation, parameters: dict[str, float]) -> dict[str, np.ndarray]:
    values = {derivation.parameters[p.key]: parameters[p.key] for p in MATRIX_PARAMETERS}
    return {name: np.array(getattr(derivation, name).subs(values).evalf(), dtype=float).squeeze()
            for name in BLOCKS}


def assert_three_routes_agree(derivation, parameters: dict[str, float]) -> None:
    generated = vehicle_matrices(VehicleType("test", parameters))
    reference = reference_matrices(parameters)
    symbolic = sympy_matrices(derivation, parameters)
    for name in BLOCKS:
        scale = np.abs(reference[name]).max()
        np.testing.assert_allclose(getattr(generated, name), reference[name], rtol=1e-12, atol=1e-12 * scale,
                                   err_msg=f"generated vs hand-coded {name}")
        np.testing.assert_allclose(symbolic[name], reference[name], rtol=1e-12, atol=1e-12 * scale,
                                   err_msg=f"sympy vs hand-coded {name}")


@pytest.mark.parametrize("name", ["locomotive", "coach"])
def test_table2_vehicles_three_routes(derivation, name):
    assert_three_routes_agree(derivation, load_table2(name))


@settings(max_examples=5, deadline=None)
@given(st.lists(st.floats(0.3, 3.0), min_size=len(MATRIX_PARAMETERS), max_size=len(MATRIX_PARAMETERS)))
def test_random_parameters_three_routes(derivation, scales):
    base = load_table2("locomotive")
    parameters = dict(base)
    for parameter, scale in zip(MATRIX_PARAMETERS, scales):
        parameters[parameter.key] = base[parameter.key] * scale
    assert_three_routes_agree(derivation, parameters)


def test_deck_matrices_apply_contact_map():
    m = load_vehicle("coach").matrices
    T = np.kron(np.eye(4), m.T)
    np.testing.assert_allclose(m.Kvd, m.Kvw @ T)
    np.testing.assert_allclose(m.Kdd, T.T @ m.Kww @ T)
    np.testing.assert_allclose(m.fg_d, T.T @ m.fg_w)


def test_file_loading_matches_table2():
    for name in ("locomotive", "coach"):
        vehicle = load_vehicle(name)
        expected = load_table2(name)
        for key, value in expected.items():
            assert vehicle.parameters[key] == pytest.approx(value, rel=1e-15), key


def test_locomotive_lowest_frequency_is_papers_3_6():
    omega = natural_frequencies(load_vehicle("locomotive"))
    assert omega[0] == pytest.approx(3.59, abs=0.005)
    assert round(omega[0], 1) == 3.6  # Sect. 6.2, first peak of Fig. 9
    assert np.all(np.diff(omega) >= 0) and omega.size == 15


def test_vehicle_modes_cli_json(capsys):
    assert main(["vehicle-modes", "--vehicle", "coach", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["vehicle"] == "coach" and len(result["omega"]) == 15
    np.testing.assert_allclose(result["omega"], natural_frequencies(load_vehicle("coach")))


def write_vehicle(tmp_path, edit):
    text = load_vehicle("coach").source
    content = open(text).read()
    path = tmp_path / "bad.toml"
    path.write_text(edit(content))
    return path


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (lambda s: s.replace("car_body_mass = { value = 40000", "car_body_mass = { value = -4"), "car_body_mass"),
        (lambda s: s.replace("bogie_mass = { value = 2100, unit = \"kg\" }\n", ""), "parameters.bogie_mass: missing key"),
        (lambda s: s + "colour = { value = 1, unit = \"m\" }\n", "parameters.colour: unknown key"),
        (lambda s: s.replace('unit = "kN/m"', 'unit = "lb/in"', 1), "expected one of MN/m, N/m, kN/m"),
        (lambda s: s.replace("length = { value = 25.5", "length = { value = 0"), "length.value = 0"),
        (lambda s: s + "[extra]\n", "extra: unknown key; allowed name, description, parameters"),
    ],
)
def test_bad_vehicle_file_is_one_line_exit_2(tmp_path, capsys, edit, fragment):
    path = write_vehicle(tmp_path, edit)
    assert main(["vehicle-modes", "--vehicle", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and str(path) in err
    assert len(err.splitlines()) == 1


def test_unknown_vehicle_name(capsys):
    assert main(["vehicle-modes", "--vehicle", "maglev"]) == 2
    err = capsys.readouterr().err
    assert "'maglev'" in err and "coach, locomotive" in err
