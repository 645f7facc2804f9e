"""Messages of bad case files: every field named by its full path as the user wrote it, the value
and what is allowed, on one line, before anything runs (issue 15, items 4, 12–15).

Cases are validated only (``case_from_dict`` / ``load_case``); nothing here builds a bridge or
runs an analysis, so the file runs in a few seconds.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.config.case import case_from_dict, load_case
from tbsym.solve.methods.runner import psd_times
from tbsym.solve.model.train import Train
from tbsym.solve.model.vehicle import BUILTIN_DIR

NAN = math.nan
# Values that are wrong for any number > 0: zero, a negative, NaN, a string.
POSITIVE_BAD = (0, -1, NAN, "x")
LATERAL = {"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5}
HARICHANDRAN = {"model": "harichandran_vanmarcke"}
LUCO_WONG = {"model": "luco_wong", "alpha": 5e-4}
SITE = {"foundations": [3]}

# (path of the key, the tables it sits in, bad values): the path as the message must name it.
EARTHQUAKE_KEYS = [
    ("coherence", (NAN, "x", 2, -1.5)),
    ("apparent_velocity", POSITIVE_BAD + (-math.inf,)),
    ("S0h", POSITIVE_BAD),
    ("omega_gh", POSITIVE_BAD + (-9.0,)),
    ("zeta_gh", POSITIVE_BAD + (1.5,)),
    ("filter_ratio", (-1, NAN, "x", 1.0)),
    ("vertical_intensity_ratio", POSITIVE_BAD),
    ("vertical_frequency_ratio", POSITIVE_BAD),
    ("target_pga", POSITIVE_BAD),
    ("band", POSITIVE_BAD + ([1.0], [5.0, 1.0], [1.0, math.inf])),
    ("modulation", (0, -1, NAN, "x")),
    ("modulation.tb", (-1, NAN, "x", 7.0)),
    ("modulation.tc", (-1, NAN, "x", 0)),
    ("modulation.c", (-1, NAN, "x")),
    ("lateral", (0, "x")),
    ("lateral.S0", POSITIVE_BAD),
    ("lateral.omega_g", POSITIVE_BAD),
    ("lateral.zeta_g", POSITIVE_BAD + (1.5,)),
    ("lateral.omega_f", (-1, NAN, "x", 10.0, 20.0)),
    ("lateral.zeta_f", POSITIVE_BAD + (1.5,)),
    ("vertical.S0", POSITIVE_BAD),
    ("vertical.zeta_g", POSITIVE_BAD),
]
SPATIAL_KEYS = [
    ("truncation", (-1, NAN, "x", 1.0)),
    ("coherency", (0, -1, NAN, "x")),
    ("coherency.model", (0, "x")),
    ("coherency.A", (-1, NAN, "x", 1.5)),
    ("coherency.alpha", POSITIVE_BAD),
    ("coherency.k", POSITIVE_BAD),
    ("coherency.omega0", POSITIVE_BAD),
    ("coherency.b", POSITIVE_BAD),
    ("sites", (0, "x")),
    ("sites[1].foundations", (-1, "x", [], [99], [True])),
]
SITE_KEYS = ["S0h", "omega_gh", "zeta_gh", "filter_ratio", "vertical_intensity_ratio", "vertical_frequency_ratio",
             "lateral", "lateral.omega_g", "lateral.zeta_g", "lateral.omega_f"]
IRREGULARITY_KEYS = [
    ("kind", (0, -1, NAN, "x", "german_medium")),
    ("band", POSITIVE_BAD + ([0.5], [2.0, 1.0])),
]


def _table_around(path: str) -> dict:
    """The earthquake table a key path needs besides the key itself (its siblings, its tables)."""
    table: dict = {}
    if path.startswith("lateral."):
        table["lateral"] = dict(LATERAL)
    if path.startswith("vertical."):
        table["vertical"] = dict(LATERAL)
    if path.startswith("modulation."):
        table["modulation"] = {}
    if path.startswith("coherency."):
        table["coherency"] = dict(HARICHANDRAN)
    if path.startswith("sites["):
        table["sites"] = [dict(SITE), {"foundations": [5]}]
    return table


def _put(table: dict, path: str, value) -> None:
    """Write ``value`` at a dotted path with list indices (``sites[1].lateral.omega_g``)."""
    parts = path.split(".")
    for part in parts[:-1]:
        match = re.fullmatch(r"(\w+)\[(\d+)\]", part)
        table = table[match[1]][int(match[2])] if match else table.setdefault(part, {})
    table[parts[-1]] = value


def _message(data: dict) -> str:
    with pytest.raises(InputError) as caught:
        case_from_dict(data, "file.toml")
    message = str(caught.value)
    assert "\n" not in message
    return message


def _expect_named(data: dict, path: str, value) -> None:
    message = _message(data)
    named = f"{path} = {value!r}: expected"
    assert message.startswith("file.toml: 1 invalid field(s): "), message
    assert named in message, f"{named!r} not in {message!r}"


def _earthquake_cases():
    for key, values in EARTHQUAKE_KEYS + SPATIAL_KEYS:
        for value in values:
            yield pytest.param(key, value, id=f"{key}={value!r}")


@pytest.mark.parametrize("key, value", list(_earthquake_cases()))
def test_every_earthquake_key_is_named_by_its_path(key, value):
    table = _table_around(key)
    _put(table, key, value)
    _expect_named({"excitation": {"earthquake": table}}, f"excitation.earthquake.{key}", value)


@pytest.mark.parametrize("value", POSITIVE_BAD)
def test_peak_factor_is_named_by_its_path(value):
    table = {"target_pga": 1.0, "peak_factor": value}
    _expect_named({"excitation": {"earthquake": table}}, "excitation.earthquake.peak_factor", value)


@pytest.mark.parametrize("value", (-1, NAN, "x", 0.5))
def test_luco_wong_alpha_is_named_by_its_path(value):
    table = {"coherency": {**LUCO_WONG, "alpha": value}}
    _expect_named({"excitation": {"earthquake": table}}, "excitation.earthquake.coherency.alpha", value)


@pytest.mark.parametrize("key", SITE_KEYS)
@pytest.mark.parametrize("value", (0, -1, NAN, "x"))
def test_every_site_key_is_named_by_its_path(key, value):
    if key == "filter_ratio" and value == 0:
        value = 1.0  # 0 is allowed (Kanai–Tajimi)
    if key == "lateral.omega_f" and value == 0:
        value = 10.0  # 0 is allowed (no filter); ωf must stay below ωg
    second = {"foundations": [5]}
    if key.startswith("lateral."):
        second["lateral"] = dict(LATERAL)
    _put(second, key, value)
    table = {"sites": [dict(SITE), second]}
    _expect_named({"excitation": {"earthquake": table}}, f"excitation.earthquake.sites[1].{key}", value)


@pytest.mark.parametrize("key, values", IRREGULARITY_KEYS)
def test_every_irregularity_key_is_named_by_its_path(key, values):
    for value in values:
        _expect_named({"excitation": {"irregularity": {key: value}}}, f"excitation.irregularity.{key}", value)


def test_omega_gh_as_the_user_wrote_it():
    message = _message({"excitation": {"earthquake": {"omega_gh": -9.0}}})
    assert message == ("file.toml: 1 invalid field(s): excitation.earthquake.omega_gh = -9.0: "
                       "expected a finite number > 0")
    message = _message({"excitation": {"earthquake": {"sites": [{"foundations": [1]}, {"foundations": [2]},
                                                                 {"foundations": [3], "omega_gh": 0}]}}})
    assert message.endswith("excitation.earthquake.sites[2].omega_gh = 0: expected a finite number > 0")
    assert "omega_g =" not in message


@pytest.mark.parametrize(
    "table, pattern",
    [
        ({"velocity": 3}, r"excitation\.earthquake\.velocity: unknown key; allowed coherence, .*, sites, truncation"),
        ({"modulation": {"tx": 1}}, r"excitation\.earthquake\.modulation\.tx: unknown key; allowed tb, tc, c"),
        ({"lateral": {**LATERAL, "zeta": 1}}, r"excitation\.earthquake\.lateral\.zeta: unknown key"),
        ({"lateral": {"S0": 1e-3, "zeta_g": 0.5}}, r"excitation\.earthquake\.lateral\.omega_g: missing key"),
        ({"coherency": {**LUCO_WONG, "beta": 1}}, r"excitation\.earthquake\.coherency\.beta: unknown key"),
        ({"coherency": {"model": "luco_wong"}}, r"excitation\.earthquake\.coherency\.alpha: missing key"),
        ({"coherency": "kriging"}, r"excitation\.earthquake\.coherency = 'kriging': expected a model name"),
        ({"sites": [SITE, {"foundations": [5], "soil": 1}]}, r"excitation\.earthquake\.sites\[1\]\.soil: unknown key"),
        ({"sites": [SITE, {"omega_gh": 9.0}]}, r"excitation\.earthquake\.sites\[1\]\.foundations missing: expected"),
        ({"sites": [SITE, {"foundations": [3]}]},
         r"excitation\.earthquake\.sites\[1\]\.foundations = \[3\]: foundation 3 already has a site "
         r"\(excitation\.earthquake\.sites\[0\]\)"),
        ({"lateral": LATERAL, "S0h": 1e-3}, r"excitation\.earthquake\.lateral and excitation\.earthquake\.S0h: give"),
        ({"peak_factor": 3.0}, r"excitation\.earthquake\.peak_factor = 3\.0: needs target_pga"),
        ({"target_pga": 1.5, "modulation": "none"}, r"excitation\.earthquake\.target_pga = 1\.5: the modulation "
                                                     r"has no finite strong phase"),
    ],
)
def test_other_earthquake_mistakes_name_their_path(table, pattern):
    assert re.search(pattern, _message({"excitation": {"earthquake": table}}))


def test_every_bad_key_of_a_table_is_counted_and_listed():
    message = _message({"excitation": {"earthquake": {
        "omega_gh": -9.0, "zeta_gh": 2.0, "coherency": {**HARICHANDRAN, "k": 0},
        "sites": [{"foundations": [1], "S0h": "x"}]}}})
    assert message.startswith("file.toml: 4 invalid field(s): ")
    for named in ("excitation.earthquake.omega_gh = -9.0", "excitation.earthquake.zeta_gh = 2.0",
                  "excitation.earthquake.coherency.k = 0", "excitation.earthquake.sites[0].S0h = 'x'"):
        assert named in message


def test_good_earthquake_tables_still_pass():
    case = case_from_dict({"excitation": {"earthquake": {
        "coherence": -1, "filter_ratio": 0, "modulation": {"tb": 0, "tc": "inf", "c": 0}, "apparent_velocity": "inf",
        "coherency": {"model": "luco_wong", "alpha": 0}, "truncation": 0,
        "sites": [{"foundations": 2, "omega_gh": 9.0}],
    }}}, "file.toml")
    assert case.spatial_earthquake.sites[2].lateral.omega_g == 9.0
    assert case.earthquake.modulation.tc == math.inf


# -- the bridge ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bridge, pattern",
    [
        ({"rayleigh_alpha": 0, "rayleigh_beta": 0},
         r"bridge\.rayleigh_alpha = 0, bridge\.rayleigh_beta = 0: expected a damped bridge, α ≥ 0 \(1/s\) and "
         r"β ≥ 0 \(s\) not both 0"),
        ({"rayleigh_alpha": 0.0, "rayleigh_beta": 0.0}, r"bridge\.rayleigh_alpha = 0\.0, bridge\.rayleigh_beta = 0\.0"),
        ({"rayleigh_alpha": -0.01}, r"bridge\.rayleigh_alpha = -0\.01: expected a finite number >= 0"),
        ({"rayleigh_beta": -1e-3}, r"bridge\.rayleigh_beta = -0\.001: expected a finite number >= 0"),
        ({"rayleigh_beta": NAN}, r"bridge\.rayleigh_beta = nan: expected"),
        ({"rayleigh_alpha": "x"}, r"bridge\.rayleigh_alpha = 'x': expected"),
        ({"n_modes": 0}, r"bridge\.n_modes = 0: expected an integer >= 1"),
    ],
)
def test_bridge_damping_is_refused_at_validation(bridge, pattern):
    message = _message({"bridge": bridge})
    assert message.startswith("file.toml: 1 invalid field(s): bridge.")
    assert re.search(pattern, message), message


def test_one_rayleigh_term_alone_is_damping_enough():
    assert case_from_dict({"bridge": {"rayleigh_alpha": 0}}, "file.toml").bridge.rayleigh_alpha == 0.0
    assert case_from_dict({"bridge": {"rayleigh_beta": 0}}, "file.toml").bridge.rayleigh_beta == 0.0


# -- other sections ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "data, expected",
    [
        ({"analysys": {}}, "analysys: unknown table; allowed case, bridge, train, excitation, analysis, grid, "
                           "outputs, assessment"),
        ({"train": {"speed": 0}}, "train.speed = 0: expected a finite number > 0"),
        ({"train": {"speed": NAN}}, "train.speed = nan: expected a finite number > 0"),
        ({"train": {"vehicles": [], "speed": 50.0}, "outputs": {"names": ["locomotive.lateral_acceleration"]}},
         "train.vehicles = []: expected at least one vehicle for outputs.names 'locomotive.lateral_acceleration' "
         "(the bridge alone has deck points only: bridge_midpoint)"),
        ({"train": {"vehicles": []}, "assessment": {"vehicles": [1]}},
         "assessment.vehicles = [1]: the train is empty (train.vehicles = []); expected []"),
        ({"train": {"vehicles": ["locomotive"]}, "outputs": {"points": {"tail": {"vehicle": 1, "body": "t3"}}}},
         "outputs.points.tail.body = 't3': expected one of c (car body), t1, t2 (front, rear bogie)"),
        ({"grid": {"n_base": 0}}, "grid.n_base = 0: expected an integer in [2, 100000]"),
        ({"grid": {"n_base": 10**6}}, "grid.n_base = 1000000: expected an integer in [2, 100000]"),
        ({"grid": {"points_per_halfwidth": 1e3}}, "grid.points_per_halfwidth = 1000.0: expected a number in (0, 100]"),
    ],
)
def test_case_fields_are_named(data, expected):
    assert _message(data) == f"file.toml: 1 invalid field(s): {expected}"


def test_an_empty_train_is_the_bridge_alone():
    case = case_from_dict({"train": {"vehicles": []}}, "file.toml")
    assert case.vehicles == () and all(name.startswith("bridge_midpoint.") for name in case.outputs)
    assert "vehicle0" not in _message({"train": {"vehicles": []},
                                       "outputs": {"names": ["vehicle1.vertical_acceleration"]}})


# -- PSD times --------------------------------------------------------------------------------


def test_psd_times_outside_the_run_are_refused_naming_the_case_file():
    case = case_from_dict({"analysis": {"psd_times": [100.0], "duration": 1.0}}, "run.toml")
    dt = 0.0039788735772973835
    t = np.arange(253) * dt  # the 1 s run of the campaign: its last step is 1.0027 s
    with pytest.raises(InputError) as caught:
        psd_times(case, t)
    assert str(caught.value) == (
        "run.toml: analysis.psd_times = [100.0]: 100 s is outside the run; expected times within 0 … 1.00268 s "
        "(the run ends at 1.00268 s: analysis.duration = 1 s)"
    )
    implicit = case_from_dict({"analysis": {"psd_times": [0.5, 30.0]}}, "run.toml")
    with pytest.raises(InputError, match=r"^run\.toml: analysis\.psd_times = \[0\.5, 30\.0\]: 30 s is outside .*"
                                         r"the last wheelset leaves the bridge; set analysis\.duration"):
        psd_times(implicit, t)


def test_psd_times_within_half_a_step_of_the_run_keep_their_nearest_step():
    dt = 0.01
    t = np.arange(101) * dt
    end = t[-1] + 0.49 * dt
    case = case_from_dict({"analysis": {"psd_times": [0.0, 0.333, end], "psd_decimation": 50}}, "run.toml")
    np.testing.assert_allclose(psd_times(case, t), [0.0, 0.33, 0.5, 1.0])
    late = case_from_dict({"analysis": {"psd_times": [t[-1] + 0.51 * dt]}}, "run.toml")
    with pytest.raises(InputError, match="outside the run"):
        psd_times(late, t)


# -- paths in a case file ---------------------------------------------------------------------


def _coach_file(path: Path, name: str = "coach2") -> Path:
    text = (BUILTIN_DIR / "coach.toml").read_text(encoding="utf-8").replace('name = "coach"', f'name = "{name}"')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def test_vehicle_files_are_found_from_the_case_file_folder(tmp_path, monkeypatch):
    folder = tmp_path / "sub"
    coach = _coach_file(folder / "coach2.toml")
    other = _coach_file(folder / "cars" / "coach3.toml", "coach3")
    case_file = folder / "case.toml"
    case_file.write_text('[train]\nvehicles = ["locomotive", "coach2.toml", "cars/coach3.toml", "coach2.toml"]\n',
                         encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    case = load_case(Path("..") / "sub" / "case.toml")
    assert case.vehicles == ("locomotive", str(coach.resolve()), str(other.resolve()), str(coach.resolve()))
    train = Train.from_names(case.vehicles, case.speed, case.lead_in)
    assert [v.name for v in train.vehicles] == ["locomotive", "coach2", "coach3", "coach2"]


def test_a_missing_vehicle_file_is_named_with_the_case_file(tmp_path, monkeypatch):
    case_file = tmp_path / "sub" / "case.toml"
    case_file.parent.mkdir()
    case_file.write_text('[train]\nvehicles = ["locomotive", "coach9.toml", "tram"]\n', encoding="utf-8")
    _coach_file(tmp_path / "coach9.toml")  # beside the current folder, not the case: not used
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as caught:
        load_case(case_file)
    message = str(caught.value)
    assert message.startswith(f"{case_file}: 2 invalid field(s): train.vehicles[1] = 'coach9.toml': "
                              f"{(case_file.parent / 'coach9.toml').resolve()}: no such vehicle file")
    assert "train.vehicles[2] = 'tram': unknown; built-in vehicles are coach, locomotive" in message


def test_a_case_in_memory_keeps_finding_vehicles_from_the_current_folder(tmp_path, monkeypatch):
    _coach_file(tmp_path / "coach2.toml")
    monkeypatch.chdir(tmp_path)
    case = case_from_dict({"train": {"vehicles": ["coach2.toml"]}}, "memory")
    assert case.vehicles == ("coach2.toml",)
    assert Train.from_names(case.vehicles, case.speed).vehicles[0].name == "coach2"


def test_the_command_prints_one_line_and_writes_nothing(tmp_path, capsys):
    case_file = tmp_path / "bad.toml"
    case_file.write_text("[excitation.earthquake]\nomega_gh = -9.0\n\n[analysys]\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"{case_file}: 2 invalid field(s): analysys: unknown table" in err
    assert "excitation.earthquake.omega_gh = -9.0: expected a finite number > 0" in err
    assert not out.exists()
