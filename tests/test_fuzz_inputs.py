"""A campaign of mutated inputs: case files, vehicle files and ground-motion CSVs, each fed to the
command a user would run on it (``tbsym run`` or ``tbsym history``, in-process).

For every input the command must end in one of two ways: exit 0 with a complete result folder,
or exit 2 with one error line on stderr and no output folder at all. Never a traceback, another
exit code, an uncaught exception or a half-written folder.

The mutations are drawn from a seeded generator, so the table is the same on every run and a
failing entry can be rerun by its id (``pytest -k 'case-017'``). They replace a value by one of a
pool of troublesome values (zero, negatives, extremes, wrong types, NaN and infinities), delete a
key, add an unknown key, or corrupt the text itself (truncation, a stray character). The base
inputs are tiny (one locomotive, ten bridge modes, 0.1 s of analysis), so the accepted ones run
in about a second; a mutation that would make a run huge must be refused, not run.
"""

from __future__ import annotations

import copy
import math
import random
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.solve.model.vehicle import BUILTIN_DIR
from tbsym.solve.io.toml_writer import toml_text

SEED = 20261217
N_CASES, N_VEHICLES, N_RECORDS = 90, 30, 40

BASE_CASE = {
    "case": {"name": "fuzz"},
    "bridge": {"n_modes": 10},
    "train": {"vehicles": ["locomotive"], "speed": 50.0, "lead_in": 20.0},
    "excitation": {
        "sources": ["earthquake", "irregularity"],
        "earthquake": {"apparent_velocity": 500.0, "band": [1.0, 40.0], "omega_gh": 15.6, "zeta_gh": 0.6, "S0h": 3.64e-4},
        "irregularity": {"band": [0.1, 0.8], "kind": "german_high"},
    },
    "analysis": {"dt": 0.01, "duration": 0.1, "psd_times": [0.05]},
    "grid": {"n_base": 5, "points_per_halfwidth": 0.75},
    "outputs": {"names": ["locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement"]},
    "assessment": {"enabled": False},
}

# Values that break naive code: zero, negatives, extremes, wrong types, NaN and infinities.
TROUBLE = [0, -1, -1e-9, 1e-300, 1e308, -1e308, math.inf, -math.inf, math.nan, 2**62, 0.5, True,
           "", "x", "inf", [], [0.0], [1e308, -1.0], {}, {"value": 1.0}]
STRAY = ["\x00", "=", "[", "]", '"', "é", "\n[analysis]\n", "#", ",", "\\"]


def _leaves(table, path=()):
    """Every (path, value) of a nested table, tables and lists included."""
    for key, value in table.items():
        yield path + (key,), value
        if isinstance(value, dict):
            yield from _leaves(value, path + (key,))


def _set(table, path, value):
    for key in path[:-1]:
        table = table[key]
    table[path[-1]] = value


def _delete(table, path):
    for key in path[:-1]:
        table = table[key]
    del table[path[-1]]


def _corrupt_text(text: str, rng: random.Random) -> str:
    position = rng.randrange(len(text))
    if rng.random() < 0.4:
        return text[:position]
    return text[:position] + rng.choice(STRAY) + text[position + rng.randrange(2):]


def _mutate_table(base: dict, rng: random.Random, keep=()) -> str:
    """One mutation of ``base`` as TOML text: a value replaced, a key deleted or added, or the
    text corrupted. ``keep``: paths never deleted (what makes the input usable at all)."""
    data = copy.deepcopy(base)
    paths = [path for path, _ in _leaves(data)]
    kind = rng.choice(["value", "value", "value", "delete", "unknown", "text"])
    if kind == "value":
        _set(data, rng.choice(paths), copy.deepcopy(rng.choice(TROUBLE)))
    elif kind == "delete":
        _delete(data, rng.choice([p for p in paths if p not in keep] or paths))
    elif kind == "unknown":
        tables = [()] + [p for p, v in _leaves(data) if isinstance(v, dict)]
        target = rng.choice(tables)
        _set(data, target + ("analysys" if rng.random() < 0.5 else "n_mode",), 1.0)
    text = toml_text(data)
    return _corrupt_text(text, rng) if kind == "text" else text


def _case_inputs():
    rng = random.Random(SEED)
    return [_mutate_table(BASE_CASE, rng) for _ in range(N_CASES)]


def _vehicle_base() -> dict:
    import tomllib

    return tomllib.loads((BUILTIN_DIR / "locomotive.toml").read_text(encoding="utf-8"))


def _vehicle_inputs():
    rng = random.Random(SEED + 1)
    base = _vehicle_base()
    inputs = []
    for _ in range(N_VEHICLES):
        data = copy.deepcopy(base)
        name = rng.choice(sorted(data["parameters"]))
        choice = rng.random()
        if choice < 0.5:
            data["parameters"][name]["value"] = copy.deepcopy(rng.choice(TROUBLE))
        elif choice < 0.7:
            data["parameters"][name]["unit"] = rng.choice(["", "kg/s", "furlong", "m", 3.0])
        elif choice < 0.85:
            del data["parameters"][name]
        else:
            inputs.append(_corrupt_text(toml_text(data), rng))
            continue
        inputs.append(toml_text(data))
    return inputs


def _record_lines() -> list[str]:
    t = np.arange(0.0, 0.6, 0.005)
    lateral = 0.3 * np.sin(2 * np.pi * 2.0 * t) * np.exp(-t)
    vertical = 0.1 * np.sin(2 * np.pi * 3.0 * t)
    return ["time,lateral,vertical"] + [f"{a:.6g},{b:.6g},{c:.6g}" for a, b, c in zip(t, lateral, vertical)]


def _record_inputs():
    rng = random.Random(SEED + 2)
    base = _record_lines()
    pool = ["nan", "inf", "-inf", "1e300", "1.7e308", "", "abc", "1,2", "0", "-0.005", "1e-300", "9.81"]
    inputs = []
    for _ in range(N_RECORDS):
        lines = list(base)
        kind = rng.choice(["field", "field", "line", "header", "order", "text"])
        row = rng.randrange(1, len(lines))
        if kind == "field":
            fields = lines[row].split(",")
            fields[rng.randrange(3)] = rng.choice(pool)
            lines[row] = ",".join(fields)
        elif kind == "line":
            lines[row] = rng.choice(["", "1,2", "1,2,3,4", ",,", "#", "x,y,z"])
        elif kind == "header":
            lines[0] = rng.choice(["", "t,lat,vert", "time,lateral", "time,lateral,vertical,extra", "1,2,3"])
        elif kind == "order":
            lines[row], lines[row - 1 or 1] = lines[row - 1 or 1], lines[row]
        text = "\n".join(lines) + "\n"
        inputs.append(_corrupt_text(text, rng) if kind == "text" else text)
    return inputs


def _check_outcome(code: int, err: str, out_dir: Path, expected_files: tuple[str, ...], command: str):
    assert "Traceback" not in err
    assert code in (0, 2), f"exit {code}: {err}"
    if code == 0:
        assert out_dir.is_dir(), "exit 0 without a result folder"
        missing = [name for name in expected_files if not (out_dir / name).is_file()]
        assert not missing, f"exit 0 but {missing} missing"
        return
    errors = [line for line in err.splitlines() if line and ": warning:" not in line]
    assert len(errors) == 1, f"expected one error line, got {errors!r}"
    assert errors[0].startswith(f"tbsym {command}: error: "), errors[0]
    assert not out_dir.exists(), "exit 2 but the output folder was written"
    leftovers = [p.name for p in out_dir.parent.iterdir() if "partial" in p.name]
    assert not leftovers, f"staging left behind: {leftovers}"


def _run(argv, capsys) -> tuple[int, str]:
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse: not expected for these inputs
        code = exit_.code
    return code, capsys.readouterr().err


pytestmark = pytest.mark.filterwarnings("ignore")

CASES = _case_inputs()
VEHICLES = _vehicle_inputs()
RECORDS = _record_inputs()
# slow: case-001 and case-064 delete the assessment's `enabled = false` (the key, the table): a run
# with its 24 wheel-force outputs, 20–60 s each, where every other entry takes a few seconds
SLOW_CASES = {1, 64}


@pytest.mark.parametrize("text", [
    pytest.param(text, id=f"case-{i:03d}", marks=pytest.mark.slow if i in SLOW_CASES else ())
    for i, text in enumerate(CASES)
])
def test_a_mutated_case_file_runs_or_is_refused_in_one_line(text, tmp_path, capsys):
    path = tmp_path / "case.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    code, err = _run(["run", str(path), "--out", str(out), "--quiet"], capsys)
    _check_outcome(code, err, out, ("results.nc", "summary.json"), "run")


@pytest.mark.parametrize("text", VEHICLES, ids=[f"vehicle-{i:03d}" for i in range(len(VEHICLES))])
def test_a_mutated_vehicle_file_runs_or_is_refused_in_one_line(text, tmp_path, capsys):
    (tmp_path / "mine.toml").write_text(text, encoding="utf-8")
    case = copy.deepcopy(BASE_CASE)
    case["train"]["vehicles"] = ["mine.toml"]  # beside the case file
    (tmp_path / "case.toml").write_text(toml_text(case), encoding="utf-8")
    out = tmp_path / "out"
    code, err = _run(["run", str(tmp_path / "case.toml"), "--out", str(out), "--quiet"], capsys)
    _check_outcome(code, err, out, ("results.nc", "summary.json"), "run")


@pytest.mark.parametrize("text", RECORDS, ids=[f"record-{i:03d}" for i in range(len(RECORDS))])
def test_a_mutated_ground_motion_csv_runs_or_is_refused_in_one_line(text, tmp_path, capsys):
    (tmp_path / "ground.csv").write_text(text, encoding="utf-8")
    case = copy.deepcopy(BASE_CASE)
    case["analysis"]["duration"] = 0.3
    (tmp_path / "case.toml").write_text(toml_text(case), encoding="utf-8")
    out = tmp_path / "out"
    code, err = _run(["history", str(tmp_path / "case.toml"), "--ground-motion", str(tmp_path / "ground.csv"),
                      "--out", str(out), "--quiet"], capsys)
    _check_outcome(code, err, out, ("history.csv", "history.nc"), "history")


def test_the_unmutated_inputs_run(tmp_path, capsys):
    """The campaign is only meaningful if the base inputs are accepted and most mutations are
    not identical to them."""
    assert len(CASES) + len(VEHICLES) + len(RECORDS) >= 100
    base = toml_text(BASE_CASE)
    assert sum(text == base for text in CASES) <= 2
    (tmp_path / "case.toml").write_text(base, encoding="utf-8")
    (tmp_path / "ground.csv").write_text("\n".join(_record_lines()) + "\n", encoding="utf-8")
    code, err = _run(["run", str(tmp_path / "case.toml"), "--out", str(tmp_path / "a"), "--quiet"], capsys)
    assert code == 0, err
    code, err = _run(["history", str(tmp_path / "case.toml"), "--ground-motion", str(tmp_path / "ground.csv"),
                      "--out", str(tmp_path / "b"), "--quiet"], capsys)
    assert code == 0, err
