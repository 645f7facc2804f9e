"""The symbolic derivation, the code generator and the checked-in artefacts."""

from __future__ import annotations

import filecmp
import subprocess
import sys

import casadi
import numpy as np
import pytest
import sympy as sp

from tbsym.derive import regenerate
from tbsym.derive.codegen import MissingArgumentError, build_function
from tbsym.derive.vehicle import EXTRA_INPUTS, generated_expressions, point_displacement
from tbsym.vehicle_schema import CONTACT_COORDINATES, FREE_COORDINATES, MATRIX_PARAMETERS, generated_name


# derivation: the session fixture of tests/conftest.py (derive_vehicle(), shared with tests/test_vehicle.py)


def index(name: str) -> int:
    return FREE_COORDINATES.index(name)


def test_point_kinematics_rule():
    Y, Z, th, ps, ph, xp, yp, h = sp.symbols("Y Z theta psi phi x_p y_p h")
    lateral, vertical = point_displacement({"Y": Y, "Z": Z, "theta": th, "psi": ps, "phi": ph}, xp, yp, h)
    assert sp.expand(lateral - (Y + h * th + xp * ps)) == 0
    assert sp.expand(vertical - (Z + yp * th - xp * ph)) == 0


def test_shapes(derivation):
    D = derivation
    assert D.Mvv.shape == D.Cvv.shape == D.Kvv.shape == (15, 15)
    assert D.Kvw.shape == D.Cvw.shape == (15, 12)
    assert D.Mww.shape == D.Cww.shape == D.Kww.shape == (12, 12)
    assert D.fg_v.shape == (15, 1) and D.fg_w.shape == (12, 1)


def test_car_body_entries_exact(derivation):
    """Entries written out from the suspension geometry (two bogies, two sides each)."""
    p = derivation.parameters
    kh2, kv2, h1, b, s = (p[k] for k in ("secondary_lateral_stiffness", "secondary_vertical_stiffness",
                                         "car_body_height", "secondary_half_span", "bogie_half_distance"))
    K = derivation.Kvv
    Yc, thc, psc, Zc, phc = (index(f"{c}_c") for c in ("Y", "theta", "psi", "Z", "phi"))
    assert sp.expand(K[Yc, Yc] - 4 * kh2) == 0
    assert sp.expand(K[Yc, thc] + 4 * h1 * kh2) == 0
    assert sp.expand(K[thc, thc] - (4 * h1**2 * kh2 + 4 * b**2 * kv2)) == 0
    assert sp.expand(K[psc, psc] - 4 * s**2 * kh2) == 0
    assert sp.expand(K[Zc, Zc] - 4 * kv2) == 0
    assert sp.expand(K[phc, phc] - 4 * s**2 * kv2) == 0
    # lateral–yaw coupling cancels between front and rear bogie
    assert K[Yc, psc] == 0
    assert derivation.Mvv == sp.diag(*[derivation.Mvv[i, i] for i in range(15)])
    assert derivation.Mvv[thc, thc] == p["car_body_roll_inertia"]


def test_primary_coupling_exact(derivation):
    """Bogie 1 against wheelset 11: the Appendix's K_tjB pattern with k = 2 × per side."""
    p = derivation.parameters
    kh1, kv1, h3, d, a = (p[k] for k in ("primary_lateral_stiffness", "primary_vertical_stiffness",
                                         "bogie_height", "wheelset_half_distance", "primary_half_span"))
    Kvw = derivation.Kvw
    Yw, thw, Zw = (CONTACT_COORDINATES.index(f"{c}_w11") for c in ("Y", "theta", "Z"))
    Yt, tht, pst, Zt, pht = (index(f"{c}_t1") for c in ("Y", "theta", "psi", "Z", "phi"))
    assert Kvw[Yt, Yw] == -2 * kh1
    assert sp.expand(Kvw[tht, Yw] - 2 * h3 * kh1) == 0
    assert sp.expand(Kvw[pst, Yw] + 2 * d * kh1) == 0
    assert sp.expand(Kvw[tht, thw] + 2 * a**2 * kv1) == 0
    assert Kvw[Zt, Zw] == -2 * kv1
    assert sp.expand(Kvw[pht, Zw] - 2 * d * kv1) == 0
    # the car body is not connected to the wheelsets
    assert all(Kvw[index(f"{c}_c"), j] == 0 for c in ("Y", "theta", "psi", "Z", "phi") for j in range(12))


def test_gravity_along_z(derivation):
    p = derivation.parameters
    g = p["gravity"]
    assert derivation.fg_v[index("Z_c")] == p["car_body_mass"] * g
    assert derivation.fg_v[index("Y_c")] == 0
    assert list(derivation.fg_w).count(p["wheelset_mass"] * g) == 4


def test_symmetry_and_rigid_translation(derivation):
    D = derivation
    K = sp.Matrix(sp.BlockMatrix([[D.Kvv, D.Kvw], [D.Kvw.T, D.Kww]]))
    C = sp.Matrix(sp.BlockMatrix([[D.Cvv, D.Cvw], [D.Cvw.T, D.Cww]]))
    assert (K - K.T).expand() == sp.zeros(27, 27)
    assert (C - C.T).expand() == sp.zeros(27, 27)
    names = FREE_COORDINATES + CONTACT_COORDINATES
    for coordinate in ("Y", "Z"):
        rigid = sp.Matrix([1 if n.startswith(coordinate + "_") else 0 for n in names])
        assert (K * rigid).expand() == sp.zeros(27, 1), coordinate


def test_deck_coupling_is_contact_map_applied(derivation):
    D = derivation
    blocks = generated_expressions(D)
    T = D.contact_map_block
    assert (blocks[generated_name("deck_coupling")]["Kdd"] - T.T * D.Kww * T).expand() == sp.zeros(12, 12)
    assert blocks[generated_name("irregularity_loads")]["Pr1_v"] == -D.Kvw
    h4, e = D.parameters["axle_height"], D.parameters["track_offset"]
    assert D.contact_map == sp.Matrix([[1, h4, 0], [0, 1, 0], [0, e, 1]])


def test_codegen_matches_sympy_and_names_missing_symbols():
    x, y = sp.symbols("x y")
    expr = sp.Matrix([[x**2 + sp.sqrt(y), x * y], [sp.sin(x), 3 / y]])
    function = build_function("demo_fun", {"args": [x, y]}, {"out": expr})
    value = np.array(function(args=[0.3, 2.0])["out"].full())
    expected = np.array(expr.subs({x: 0.3, y: 2.0}).evalf(), dtype=float)
    np.testing.assert_allclose(value, expected, rtol=1e-15)
    with pytest.raises(MissingArgumentError, match="y missing from the argument sequences"):
        build_function("bad", {"args": [x]}, {"out": sp.Matrix([x + y])})


@pytest.mark.parametrize("seed", range(3))
def test_generated_functions_equal_sympy(derivation, seed):
    rng = np.random.default_rng(seed)
    values = {derivation.parameters[p.key]: float(v) for p, v in
              zip(MATRIX_PARAMETERS, rng.uniform(0.2, 3.0, len(MATRIX_PARAMETERS)))}
    p = [values[derivation.parameters[q.key]] for q in MATRIX_PARAMETERS]
    half_gauge = float(rng.uniform(0.5, 1.0))
    values[derivation.half_gauge] = half_gauge
    for name, outputs in generated_expressions(derivation).items():
        function = casadi.Function.load(str(regenerate.GENERATED_DIR / f"{name}.casadi"))
        extra = {key: half_gauge for key in EXTRA_INPUTS.get(name, ())}
        result = function(p=p, **extra)
        for out_name, matrix in outputs.items():
            expected = np.array(matrix.subs(values).evalf(), dtype=float)
            np.testing.assert_allclose(np.array(result[out_name].full()), expected, rtol=1e-12, atol=1e-9,
                                       err_msg=f"{name}.{out_name}")


def test_checked_in_artefacts_are_current():
    """`tbsym derive --check`: a fresh generation equals the checked-in files byte for byte."""
    assert regenerate.stale_files() == []


def test_generation_is_deterministic(tmp_path):
    first = regenerate.generate(tmp_path / "a")
    second = regenerate.generate(tmp_path / "b")
    for a, b in zip(first, second):
        assert filecmp.cmp(a, b, shallow=False), a.name


def test_derive_check_reports_stale_file(tmp_path, monkeypatch, capsys):
    from tbsym.cli import main

    target = tmp_path / "generated"
    regenerate.generate(target)
    tampered = f"{generated_name('free_mck')}.casadi"
    (target / tampered).write_bytes(b"tampered")
    monkeypatch.setattr(regenerate, "GENERATED_DIR", target)
    assert main(["derive", "--check"]) == 1
    assert tampered in capsys.readouterr().out


def test_solve_layer_never_imports_sympy():
    code = "import sys, tbsym.solve.model.vehicle, tbsym.cli; tbsym.cli.build_parser(); assert 'sympy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
