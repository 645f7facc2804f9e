"""docs/case-keys.md is generated from the key descriptions and covers every key the case,
vehicle and sweep loaders accept: each documented key is fed to its loader (with its default,
which must give the default case back, or a valid example) and a misspelling of it is refused."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.config.case import case_from_dict, load_case
from tbsym.solve.config.case_keys import (
    CASE_KEYS,
    NO_EXAMPLE,
    VEHICLE_KEYS,
    accepted_case_keys,
    accepted_vehicle_keys,
    case_defaults,
)
from tbsym.solve.model.vehicle import BUILTIN_DIR, vehicle_from_dict
from tbsym.solve.study.key_reference import SWEEP_FILE_KEYS, accepted_sweep_keys, reference_markdown
from tbsym.solve.study.sweep_spec import sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "case-keys.md"

#: Tables that set the keys whose meaning depends on their neighbours (a design spectrum per code,
#: a coherency model with its parameters, sites with their spectra), each a valid case.
GROUP_TABLES = {
    "EC8": {"spectrum": {"code": "EC8", "type": 1, "ground": "C", "ag": 0.15, "importance_factor": 1.0,
                         "damping": 0.05, "duration": 6.2}},
    "GB50011": {"spectrum": {"code": "GB50011", "intensity": 8, "basic_acceleration_g": 0.2, "group": 2,
                             "site_class": "II", "level": "frequent", "damping": 0.05, "duration": 6.2,
                             "vertical_ratio": 0.65}},
    "table": {"spectrum": {"code": "table", "periods": [0.1, 0.5, 2.0, 4.0], "sa": [3.0, 3.0, 0.75, 0.19],
                           "interpolation": "loglog", "vertical_ratio": 0.65, "damping": 0.05, "duration": 6.2}},
    "harichandran_vanmarcke": {"coherency": {"model": "harichandran_vanmarcke", "A": 0.636, "alpha": 0.0186,
                                             "k": 31200.0, "omega0": 12.2, "b": 2.79}},
    "luco_wong": {"coherency": {"model": "luco_wong", "alpha": 5e-4}},
    "explicit spectra": {"lateral": {"S0": 3.64e-4, "omega_g": 17.95, "zeta_g": 0.72, "omega_f": 1.795,
                                     "zeta_f": 0.72},
                         "vertical": {"S0": 7.9e-5, "omega_g": 28.4, "zeta_g": 0.72, "omega_f": 2.84, "zeta_f": 0.72}},
    "sites": {"sites": [
        {"foundations": [3, 4], "S0h": 4e-4, "omega_gh": 9.0, "zeta_gh": 0.6, "filter_ratio": 0.1,
         "vertical_intensity_ratio": 0.2, "vertical_frequency_ratio": 1.5},
        {"foundations": 5, "lateral": {"S0": 3e-4, "omega_g": 10.0, "zeta_g": 0.6},
         "vertical": {"S0": 1e-4, "omega_g": 15.0, "zeta_g": 0.6}}]},
}
#: Keys that are valid only beside another: (the table to set, relative to the key's parent).
COMPANIONS = {"outputs.points.*.body": {"vehicle": 1}, "excitation.earthquake.peak_factor": {"target_pga": 1.5}}


#: The name put for a ``*`` of a path (a threshold's is an output of the case).
FREE_NAMES = {"assessment.thresholds.*": "locomotive.lateral_acceleration"}


def nested(path: str, value) -> dict:
    """``{"a": {"b": value}}`` for ``a.b``; ``*`` becomes a name of the user's choice."""
    if path in FREE_NAMES:
        return nested(path.removesuffix(".*"), {FREE_NAMES[path]: value})
    parts = path.replace("*", "probe").split(".")
    table: dict = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        table = {part: table}
    return table


def with_companion(path: str, table: dict) -> dict:
    if path in COMPANIONS:
        parent = table
        for part in path.replace("*", "probe").split(".")[:-1]:
            parent = parent[part]
        parent.update(COMPANIONS[path])
    return table


def test_the_checked_in_reference_is_the_generated_one():
    assert REFERENCE.read_text(encoding="utf-8") == reference_markdown(), \
        "docs/case-keys.md is stale: run `tbsym case --keys docs/case-keys.md`"


def test_the_command_prints_the_reference(capsys):
    assert main(["case", "--keys"]) == 0
    assert capsys.readouterr().out == reference_markdown()


def test_the_described_keys_are_the_keys_the_loaders_accept():
    described = [key.path for key in CASE_KEYS]
    assert len(described) == len(set(described))
    assert set(described) == accepted_case_keys()
    assert {key.path for key in VEHICLE_KEYS} == accepted_vehicle_keys()
    assert {key.path for key in SWEEP_FILE_KEYS} == accepted_sweep_keys()
    text = REFERENCE.read_text(encoding="utf-8")
    for key in CASE_KEYS + VEHICLE_KEYS + SWEEP_FILE_KEYS:
        assert key.meaning and key.allowed, key.path
        parts = key.path.split(".")  # a row names the key within its table: a tail of the path
        assert any(f"| `{'.'.join(parts[i:])}` |" in text for i in range(len(parts))), key.path


def simple_keys():
    """The keys fed one at a time: those with a default in the Sect. 6.1 case or an example."""
    defaults = case_defaults()
    for key in CASE_KEYS:
        if key.path in defaults:
            yield key.path, defaults[key.path], True
        elif key.example is not NO_EXAMPLE and key.example is not None:
            yield key.path, key.example, False


@pytest.mark.parametrize("path, value, is_default", list(simple_keys()), ids=lambda v: v if isinstance(v, str) else "")
def test_every_key_is_accepted_by_the_case_loader_and_a_misspelling_is_refused(path, value, is_default):
    reference = load_case().resolved
    case = case_from_dict(with_companion(path, nested(path, copy.deepcopy(value))), "probe.toml")
    if is_default and not path.startswith("case."):
        # the default written out is the default: the same case as an empty file
        assert case.resolved | {"case": {}} == reference | {"case": {}}
    misspelt = path.rpartition(".")[0] + "." + path.rpartition(".")[2] + "_x" if "." in path else path + "_x"
    if path.endswith("*"):
        return  # a free name (a threshold's output) is checked as an output name, not as a key
    with pytest.raises(InputError, match=r"_x"):
        case_from_dict(with_companion(path, nested(misspelt, copy.deepcopy(value))), "probe.toml")


def test_keys_without_a_default_are_covered_by_valid_tables():
    """Every key with neither default nor example appears in one of GROUP_TABLES, and each of
    those tables gives a valid case."""
    defaults = case_defaults()
    covered = set()
    for name, table in GROUP_TABLES.items():
        case_from_dict({"excitation": {"earthquake": copy.deepcopy(table)}}, f"{name}.toml")
        for key, value in table.items():
            entries = value if isinstance(value, list) else [value]
            for entry in entries:
                prefix = f"excitation.earthquake.{key}" + ("[]" if isinstance(value, list) else "")
                for inner, inner_value in entry.items():
                    covered.add(f"{prefix}.{inner}")
    left = {key.path for key in CASE_KEYS if key.path not in defaults
            and (key.example is NO_EXAMPLE or key.example is None)}
    # a bridge built elsewhere needs its folder or script (tests/test_bridge_import.py)
    imported = {"bridge.model", "bridge.opensees", "bridge.deck_line", "bridge.foundations"}
    assert left and left - imported <= covered, sorted(left - imported - covered)


def test_every_vehicle_key_is_in_the_built_in_files_and_the_loader_needs_or_defaults_it():
    text = (BUILTIN_DIR / "coach.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    written = {"name", "description"} | {f"parameters.{k}" for k in data["parameters"]}
    optional = {key.path for key in VEHICLE_KEYS if "required" not in key.allowed}
    assert written | optional == {key.path for key in VEHICLE_KEYS} and optional == {"description", "parameters.gravity"}
    vehicle_from_dict(data, "coach.toml")
    for key in VEHICLE_KEYS:
        if not key.path.startswith("parameters."):
            continue
        name = key.path.removeprefix("parameters.")
        fewer = copy.deepcopy(data)
        fewer["parameters"].pop(name, None)
        if "required" in key.allowed:
            with pytest.raises(InputError, match=name):
                vehicle_from_dict(fewer, "coach.toml")
        else:  # gravity: the default the reference states
            stated = float(key.allowed.rpartition("default ")[2].split()[0])
            assert vehicle_from_dict(fewer, "coach.toml").parameters[name] == pytest.approx(stated, rel=1e-12)


def test_the_example_sweep_uses_every_documented_sweep_key():
    path = ROOT / "examples" / "speed_sweep.toml"
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    sweep = sweep_from_dict(data, str(path), base_dir=path.parent)
    used = {k for k in data if k not in ("axes", "figures")} | {'axes."PATH"'} | {f"figures.{k}" for k in data["figures"]}
    assert used == accepted_sweep_keys()
    assert len(sweep.cases) == len(data["axes"]["train.speed_kmh"])
    with pytest.raises(InputError, match="mode_x"):
        sweep_from_dict(data | {"mode_x": "list"}, str(path), base_dir=path.parent)
