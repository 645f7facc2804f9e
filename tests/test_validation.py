"""The one family of input checks (tbsym.validation): each checker accepts and refuses what it
should with the message ``[file: ]field = value: expected …``, the one-shot functions and the
collector word a field alike, and a case, vehicle or sweep file with several bad fields is refused
by one InputError naming the file and listing them all.

Nothing here runs an analysis: files are validated only."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tbsym.errors
from tbsym import validation
from tbsym.cli import main
from tbsym.solve.config.case import load_case
from tbsym.solve.model.bridge import BridgeSpec
from tbsym.solve.model.vehicle import BUILTIN_DIR, load_vehicle
from tbsym.solve.study.sweep_spec import load_sweep
from tbsym.validation import (
    Errors,
    InputError,
    check_band,
    check_boolean,
    check_choice,
    check_integer,
    check_keys,
    check_number,
    check_table,
    check_values,
    key_path,
    positive_finite,
    require,
)

ROOT = Path(__file__).resolve().parents[1]


def message(function, *args, **kwargs) -> str:
    with pytest.raises(InputError) as caught:
        function(*args, **kwargs)
    text = str(caught.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------- the module


def test_the_module_is_the_bottom_of_the_package():
    tree = ast.parse((ROOT / "tbsym" / "validation.py").read_text(encoding="utf-8"))
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert not any(name.startswith("tbsym") for name in imported)
    # `import tbsym` (the CLI's --help) stays free of NumPy
    probe = "import sys, tbsym.validation, tbsym.errors; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"


def test_tbsym_errors_offers_the_same_names():
    assert tbsym.errors.InputError is validation.InputError is InputError
    assert tbsym.errors.positive_finite is positive_finite and tbsym.errors.require is require
    assert issubclass(InputError, ValueError)


def test_an_input_error_keeps_its_fields_and_pickles():
    import pickle

    error = InputError("a = 1: expected b")
    assert error.problems == ("a = 1: expected b",) and error.where == ""
    collected = InputError("f: 2 invalid field(s): x; y", problems=["x", "y"], where="f")
    again = pickle.loads(pickle.dumps(collected))
    assert (str(again), again.problems, again.where) == (str(collected), ("x", "y"), "f")


# ---------------------------------------------------------------- one-shot checks


@pytest.mark.parametrize(
    "limits, good, bad, allowed",
    [
        ({}, [0, -1.5, 1e300, np.float64(2.0)], [math.nan, math.inf, "1", None, [1.0], True], "a finite number"),
        (dict(minimum=0, include_minimum=False), [1e-300, 3], [0, -1, math.nan], "a finite number > 0"),
        (dict(minimum=0), [0, 2.5], [-1e-9, -math.inf], "a finite number >= 0"),
        (dict(maximum=1, include_maximum=False), [0.999, -5], [1, 2], "a finite number < 1"),
        (dict(minimum=-1, maximum=1), [-1, 0, 1], [-1.01, 1.5], "a number in [-1, 1]"),
        (dict(minimum=0, maximum=1, include_maximum=False), [0, 0.5], [1.0, -0.1], "a number in [0, 1)"),
        (dict(minimum=0, maximum=100, include_minimum=False), [100, 1e-3], [0, 100.5], "a number in (0, 100]"),
        (dict(minimum=0, include_minimum=False, allow_infinite=True), [math.inf, "inf", " Infinity", "+inf", 5],
         [0, -math.inf, math.nan, "x"], "a number > 0 or inf"),
    ],
)
def test_check_number_accepts_and_refuses_with_its_range(limits, good, bad, allowed):
    for value in good:
        assert check_number("x", value, **limits) == float(value if not isinstance(value, str) else math.inf)
    for value in bad:
        assert message(check_number, "x", value, **limits) == f"x = {value!r}: expected {allowed}"
        assert message(check_number, "x", value, "f.toml", **limits) == f"f.toml: x = {value!r}: expected {allowed}"


def test_check_number_reads_text_only_when_asked_and_ends_with_why():
    assert check_number("--scale", "2.5", text=True, minimum=0, include_minimum=False) == 2.5
    assert message(check_number, "x", "2.5") == "x = '2.5': expected a finite number"
    assert message(check_number, "t", -1, minimum=0, why="(s)") == "t = -1: expected a finite number >= 0 (s)"


def test_positive_finite_and_require():
    assert positive_finite("DT", "0.005") == 0.005 and positive_finite("dt", 2) == 2.0
    for bad in (0, -1, "0", "abc", math.inf, math.nan, True):
        assert message(positive_finite, "dt", bad) == f"dt = {bad!r}: expected a finite number > 0"
    assert message(positive_finite, "dt", 0.0, "run.toml") == "run.toml: dt = 0.0: expected a finite number > 0"
    require(True, "never")
    assert message(require, False, "a = 1: expected 2") == "a = 1: expected 2"


def test_check_integer():
    assert check_integer("n", np.int64(3), 1) == 3 and type(check_integer("n", np.int64(3), 1)) is int
    assert check_integer("n", 7) == 7
    # the message that tbsym.solve.methods.montecarlo's counts print
    assert message(check_integer, "chunk_size", 0, 1) == "chunk_size = 0: expected an integer >= 1"
    assert message(check_integer, "seed", 1.5, 0) == "seed = 1.5: expected an integer >= 0"
    for bad in (True, 2.0, "2", None, math.nan):
        assert message(check_integer, "n", bad, 1) == f"n = {bad!r}: expected an integer >= 1"
    assert message(check_integer, "grid.n_base", 1, 2, maximum=10) == "grid.n_base = 1: expected an integer in [2, 10]"
    assert message(check_integer, "n", 11, None, maximum=10) == "n = 11: expected an integer <= 10"
    assert message(check_integer, "n", 1, 2, "uniform_grid") == "uniform_grid: n = 1: expected an integer >= 2"
    assert check_integer("n", 4.0, 2, accept_float=True) == 4
    for bad in (4.5, math.inf, math.nan, True):
        with pytest.raises(InputError):
            check_integer("n", bad, 2, accept_float=True)


def test_check_band():
    assert check_band([0, 80]) == (0.0, 80.0) and check_band(np.array([1.0, 2.0])) == (1.0, 2.0)
    for bad in ([80, 1], [5, 5], [1], [-1, 2], [1, math.inf], "18", [True, 3], None, [1, "x"]):
        assert message(check_band, bad) == f"band = {bad!r}: expected [low, high] with 0 <= low < high, both finite"
    assert message(check_band, [2, 1], "irregularity.band", "c.toml").startswith("c.toml: irregularity.band = [2, 1]: ")


def test_check_choice_boolean_table_and_keys():
    assert check_choice("kind", "a", ("a", "b")) == "a"
    for bad in ("c", 1, None, ["a"], True):
        assert message(check_choice, "kind", bad, ("a", "b")) == f"kind = {bad!r}: expected one of a, b"
    assert message(check_choice, "body", "t3", ("c", "t1"), shown="c (car body), t1") == \
        "body = 't3': expected one of c (car body), t1"
    assert message(check_choice, "w", [1], {"Wk": 1}) == "w = [1]: expected one of Wk"
    assert check_boolean("on", False) is False
    for bad in (1, 0, "true", None):
        assert message(check_boolean, "a.on", bad, "f") == f"f: a.on = {bad!r}: expected true or false"
    assert check_table({}, "x") == {}
    assert message(check_table, 3, "case") == "case = 3: expected a table"
    assert message(check_table, [1]) == "table = [1]: expected a table"
    assert check_keys({"a": 1}, ("a", "b"), "t") == {"a": 1}
    with pytest.raises(InputError) as caught:
        check_keys({"a": 1, "x": 2, "y": 3}, ("a",), "t")
    assert caught.value.problems == ("t.x: unknown key; allowed a", "t.y: unknown key; allowed a")
    assert str(caught.value) == "t.x: unknown key; allowed a; t.y: unknown key; allowed a"
    assert message(check_keys, {"x": 1}, ("a",), "", what="table") == "x: unknown table; allowed a"
    assert key_path("", "a") == "a" and key_path("t.u", "a") == "t.u.a"


def test_check_values():
    np.testing.assert_array_equal(check_values("b", [1.0, 2.0]), [1.0, 2.0])
    assert check_values("b", -1.0).shape == ()
    for bad in (math.nan, [1.0, math.inf], "high", True):
        assert message(check_values, "b", bad) == f"b = {bad!r}: expected a finite number"
    assert message(check_values, "b", [1.0, 0.0], minimum=0, include_minimum=False, why="for |y| > b") == \
        "b = [1.0, 0.0]: expected a finite number > 0 for |y| > b"


# ---------------------------------------------------------------- the collector


def test_the_collector_checks_a_table_and_falls_back():
    errors = Errors("f.toml")
    table = {"n": 0, "on": "yes", "kind": "z", "band": [2, 1], "x": "inf", "y": 3, "k": 5}
    assert errors.number(table, "absent", "t", 7.0) == 7.0
    assert errors.number(table, "y", "t", None, minimum=0) == 3 and type(errors.number(table, "y", "t", None)) is int
    assert errors.number(table, "x", "t", None, allow_infinite=True) == math.inf
    assert errors.number(table, "n", "t", 1.5, minimum=0, include_minimum=False) == 1.5
    assert errors.integer(table, "n", "t", 2, 1) == 2
    assert errors.integer(table, "k", "t", 2, 1) == 5
    assert errors.boolean(table, "on", "t", True) is True
    assert errors.choice(table, "kind", "t", "a", ("a", "b")) == "a"
    assert errors.band(table, "band", "t", (0.0, 1.0)) == (0.0, 1.0)
    assert errors.keys(table, ("n", "on"), "t") is table
    assert errors.keys(3, ("n",), "u") == {}
    assert len(errors) == 5 + 5 + 1
    assert errors.items[:5] == [
        "t.n = 0: expected a finite number > 0",
        "t.n = 0: expected an integer >= 1",
        "t.on = 'yes': expected true or false",
        "t.kind = 'z': expected one of a, b",
        "t.band = [2, 1]: expected [low, high] with 0 <= low < high, both finite",
    ]
    assert errors.items[5] == "t.kind: unknown key; allowed n, on" and errors.items[-1] == "u = 3: expected a table"
    with pytest.raises(InputError) as caught:
        errors.raise_if_any()
    text = str(caught.value)
    assert text.startswith("f.toml: 11 invalid field(s): t.n = 0: expected a finite number > 0; t.n = 0: ")
    assert caught.value.problems == tuple(errors.items) and caught.value.where == "f.toml"


@pytest.mark.parametrize(
    "one_shot, collected",
    [
        (lambda: check_number("t.v", -1, minimum=0), lambda e: e.number({"v": -1}, "v", "t", None, minimum=0)),
        (lambda: check_integer("t.v", 0, 1), lambda e: e.integer({"v": 0}, "v", "t", None, 1)),
        (lambda: check_boolean("t.v", 1), lambda e: e.boolean({"v": 1}, "v", "t", None)),
        (lambda: check_choice("t.v", "q", ("a",)), lambda e: e.choice({"v": "q"}, "v", "t", None, ("a",))),
        (lambda: check_band([1], "t.v"), lambda e: e.band({"v": [1]}, "v", "t", None)),
        (lambda: check_keys({"w": 1}, ("v",), "t"), lambda e: e.keys({"w": 1}, ("v",), "t")),
    ],
)
def test_one_shot_and_collected_checks_word_a_field_alike(one_shot, collected):
    errors = Errors()
    collected(errors)
    assert errors.items == [message(one_shot)]


def test_delegate_and_a_collector_without_a_file():
    def nested(value):
        inner = Errors()
        inner.number({"a": value}, "a", "inner", None, minimum=0)
        inner.add("inner.b: missing key")
        inner.raise_if_any()
        return value

    errors = Errors()
    assert errors.delegate(abs, -2) == 2 and len(errors) == 0
    assert errors.delegate(nested, 1) is None and len(errors) == 1
    assert errors.delegate(nested, -1, prefix="x[0]") is None
    assert errors.check(check_number, "c", "z") is None  # the old Problems.check
    errors.extend(InputError("plain"), "d")
    assert errors.items == ["inner.b: missing key", "x[0]: inner.a = -1: expected a finite number >= 0",
                            "x[0]: inner.b: missing key", "c = 'z': expected a finite number", "d: plain"]
    with pytest.raises(InputError) as caught:
        errors.raise_if_any()
    assert str(caught.value) == "; ".join(errors.items) and caught.value.where == ""
    Errors("quiet.toml").raise_if_any()  # nothing recorded: nothing raised


# ---------------------------------------------------------------- whole files


def _problems(call) -> tuple[str, tuple[str, ...]]:
    with pytest.raises(InputError) as caught:
        call()
    assert "\n" not in str(caught.value)
    return str(caught.value), caught.value.problems


def test_a_case_file_with_three_errors_reports_all_three(tmp_path, capsys):
    path = tmp_path / "three.toml"
    path.write_text('[train]\nspeed = 0\n\n[analysis]\nprecision = "quad"\n\n[grid]\nn_base = 1\n', encoding="utf-8")
    text, problems = _problems(lambda: load_case(path))
    assert problems == ("train.speed = 0: expected a finite number > 0",
                        "analysis.precision = 'quad': expected one of single, double",
                        "grid.n_base = 1: expected an integer in [2, 100000]")
    assert text == f"{path}: 3 invalid field(s): " + "; ".join(problems)
    assert main(["case", str(path)]) == 2
    assert capsys.readouterr().err.strip() == f"tbsym case: error: {text}"


def _coach_with_three_errors(path: Path) -> Path:
    text = (BUILTIN_DIR / "coach.toml").read_text(encoding="utf-8")
    assert "car_body_mass = { value = 40000" in text and 'unit = "kN/m"' in text
    text = text.replace("car_body_mass = { value = 40000", "car_body_mass = { value = -4")
    text = text.replace('unit = "kN/m"', 'unit = "lb/in"', 1)
    path.write_text(text + 'colour = { value = 1, unit = "m" }\n', encoding="utf-8")
    return path


def test_a_vehicle_file_with_three_errors_reports_all_three(tmp_path):
    path = _coach_with_three_errors(tmp_path / "coach3.toml")
    text, problems = _problems(lambda: load_vehicle(path))
    assert text.startswith(f"{path}: 3 invalid field(s): ")
    assert len(problems) == 3
    assert problems[0] == "parameters.colour: unknown key; allowed " + problems[0].split("allowed ")[1]
    assert "parameters.car_body_mass.value = -4: expected a finite number > 0" in problems
    assert any(p.endswith("unit = 'lb/in': expected one of MN/m, N/m, kN/m") for p in problems)

    # in a case, each is a field of the case, under the vehicle entry and its file
    case = tmp_path / "case.toml"
    case.write_text('[train]\nvehicles = ["locomotive", "coach3.toml"]\n', encoding="utf-8")
    text, problems = _problems(lambda: load_case(case))
    assert text.startswith(f"{case}: 3 invalid field(s): train.vehicles[1] = 'coach3.toml': {path.resolve()}: ")
    assert all(p.startswith(f"train.vehicles[1] = 'coach3.toml': {path.resolve()}: parameters.") for p in problems)


def test_a_sweep_file_with_three_errors_reports_all_three(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('mode = "zip"\nruns = 3\n[figures]\nomega_max = -1\n[axes]\n"train.speed_kmh" = [100, 200]\n',
                    encoding="utf-8")
    text, problems = _problems(lambda: load_sweep(path))
    assert problems == ("runs: unknown key; allowed name, description, base, mode, axes, figures",
                        "mode = 'zip': expected one of product, list",
                        "figures.omega_max = -1: expected a finite number > 0 (rad/s)")
    assert text == f"{path}: 3 invalid field(s): " + "; ".join(problems)


def test_every_bad_value_of_a_sweeps_axes_is_reported(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[axes]\n"train.speed_kmh" = [-5, 100, 0]\n"train.lead_in" = [-1.0]\n', encoding="utf-8")
    text, problems = _problems(lambda: load_sweep(path))
    assert text.startswith(f"{path}: 3 invalid field(s): ")
    assert problems == ('axes."train.speed_kmh" = -5: train.speed_kmh = -5: expected a finite number > 0',
                        'axes."train.speed_kmh" = 0: train.speed_kmh = 0: expected a finite number > 0',
                        'axes."train.lead_in" = -1: train.lead_in = -1.0: expected a finite number >= 0')


def test_a_bridge_table_reports_every_bad_field():
    _, problems = _problems(lambda: BridgeSpec.from_dict(
        {"spans": [40, -3], "pier_height": 0, "deck": {"area": -1, "colour": 2}, "n_modes": 0}))
    assert problems == (
        "bridge.deck.colour: unknown key; allowed area, I_lateral, I_vertical, torsion_constant, youngs_modulus, "
        "density, poisson_ratio",
        "bridge.deck.area = -1: expected a finite number > 0",
        "bridge.spans[1] = -3: expected a finite number > 0",
        "bridge.pier_height = 0: expected a finite number > 0",
        "bridge.n_modes = 0: expected an integer >= 1",
    )
