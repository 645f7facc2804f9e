"""The vehicle layout lives in tbsym/vehicle_schema.py: the generated functions carry its model name
and have the shapes its counts say. (That the checked-in artefacts are current, i.e. `tbsym derive
--check` is clean, is tests/test_derive.py::test_checked_in_artefacts_are_current.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tbsym import generated
from tbsym import vehicle_schema as schema

SOLVE_DIR = Path(__file__).resolve().parents[1] / "tbsym" / "solve"


def test_schema_counts_agree_with_each_other():
    assert schema.N_FREE == schema.N_BODIES * schema.N_BODY_COORDINATES
    assert schema.N_CONTACT == schema.N_WHEELSETS * schema.N_WHEELSET_COORDINATES
    assert schema.N_WHEELS == 2 * schema.N_WHEELSETS
    assert schema.N_WHEEL_FORCES == schema.N_WHEELS * len(schema.WHEEL_FORCES)
    assert len(schema.wheelset_offsets(9.0, 1.25)) == schema.N_WHEELSETS
    # Eq. (11) maps the deck point under a wheelset one to one onto its coordinates
    assert schema.N_DECK_POINT_COORDINATES == schema.N_WHEELSET_COORDINATES


def test_schema_is_pure_data():
    code = ("import sys, tbsym.vehicle_schema; "
            "assert not {'numpy', 'sympy', 'casadi'} & set(sys.modules), sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_generated_functions_carry_the_model_name():
    manifest = generated.manifest()
    assert manifest["model"] == schema.MODEL
    assert "do not edit" in manifest["banner"]
    names = sorted(manifest["functions"])
    assert names and all(name.startswith(schema.MODEL + "_") for name in names), names
    files = sorted(path.name for path in generated.DIRECTORY.glob("*.casadi"))
    assert files == sorted(f"{name}.casadi" for name in names)
    for name in names:
        assert generated.load(name).name() == name
        assert schema.generated_name(name.removeprefix(schema.MODEL + "_")) == name


def _shapes(what: str) -> dict[str, tuple[int, int]]:
    function = generated.load(schema.generated_name(what))
    shapes = {function.name_in(i): tuple(function.size_in(i)) for i in range(function.n_in())}
    shapes.update({function.name_out(i): tuple(function.size_out(i)) for i in range(function.n_out())})
    entry = generated.manifest()["functions"][function.name()]
    assert {e["name"]: tuple(e["shape"]) for e in entry["inputs"] + entry["outputs"]} == shapes
    return shapes


@pytest.mark.parametrize("what", ["free_mck", "contact_blocks", "gravity_loads", "wheel_rail_contact_map",
                                  "deck_coupling", "irregularity_loads", "wheel_rail_force_maps"])
def test_generated_shapes_follow_the_schema(what):
    nv, nw, nf = schema.N_FREE, schema.N_CONTACT, schema.N_WHEEL_FORCES
    nd = schema.N_WHEELSETS * schema.N_DECK_POINT_COORDINATES  # deck points under all wheelsets
    expected = {
        "free_mck": {"Mvv": (nv, nv), "Cvv": (nv, nv), "Kvv": (nv, nv)},
        "contact_blocks": {"Kvw": (nv, nw), "Cvw": (nv, nw), "Mww": (nw, nw), "Cww": (nw, nw), "Kww": (nw, nw)},
        "gravity_loads": {"fg_v": (nv, 1), "fg_w": (nw, 1)},
        "wheel_rail_contact_map": {"T": (schema.N_WHEELSET_COORDINATES, schema.N_DECK_POINT_COORDINATES)},
        "deck_coupling": {"Kvd": (nv, nd), "Cvd": (nv, nd), "Mdd": (nd, nd), "Cdd": (nd, nd), "Kdd": (nd, nd),
                          "fg_d": (nd, 1)},
        "irregularity_loads": {"Pr1_v": (nv, nw), "Pr2_v": (nv, nw),
                               "Pr1_d": (nd, nw), "Pr2_d": (nd, nw), "Pr3_d": (nd, nw)},
        "wheel_rail_force_maps": {"Fq": (nf, nv), "Fqd": (nf, nv), "Fw": (nf, nw), "Fwd": (nf, nw),
                                  "Fwdd": (nf, nw), "f0": (nf, 1), "wheelset_half_gauge": (1, 1)},
    }[what]
    expected["p"] = (len(schema.MATRIX_PARAMETERS), 1)
    assert _shapes(what) == expected


def test_solve_layer_loads_generated_functions_by_the_schema_name():
    """No generated function is named by a string literal in tbsym/solve."""
    literal = re.compile(r"generated\.load\(\s*[\"']")
    offenders = [path.name for path in SOLVE_DIR.glob("*.py") if literal.search(path.read_text())]
    assert offenders == []
