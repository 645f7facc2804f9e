"""`tbsym case [CASE] [--json]` and the one home of the case defaults (issue 13, item 5).

Cases are validated only; nothing here builds a bridge or runs an analysis.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tomllib

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.solve.model import defaults
from tbsym.solve.post.assessment import assess
from tbsym.solve.config.case import CASES_DIR, DEFAULT_CASE, case_from_dict, load_case
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.io.results import RandomResponse, to_dataset
from tbsym.solve.io.toml_writer import toml_text
from tbsym.solve.model.vehicle import BUILTIN_DIR

BUILT_IN = sorted(CASES_DIR.glob("*.toml"))


def printed(capsys, *argv) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["case", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def strict_json(text: str):
    """JSON as any reader takes it: no NaN or Infinity."""
    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def without_labels(table: dict) -> dict:
    return {key: value for key, value in table.items() if key != "case"}


def same_case(one, other) -> None:
    """Every field of two cases equal, but for where they were read from."""
    for field in dataclasses.fields(one):
        if field.name in ("text", "source", "name", "resolved"):  # resolved: compared by the callers
            continue
        a, b = getattr(one, field.name), getattr(other, field.name)
        if field.name == "spatial_earthquake" and a is not None:
            assert (a.base, a.coherency, a.sites) == (b.base, b.coherency, b.sites)
            np.testing.assert_array_equal(a.foundation_x, b.foundation_x)
        else:
            assert a == b, field.name


# ---------------------------------------------------------------------------------------
# The default case
# ---------------------------------------------------------------------------------------


def test_an_empty_case_file_is_the_built_in_default_case(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("", encoding="utf-8")
    case, built_in = load_case(empty), load_case()
    assert without_labels(case.resolved) == without_labels(built_in.resolved)
    same_case(case, built_in)
    assert case.name == "empty" and built_in.name == "sect61"
    assert case_from_dict({}).resolved | {"case": None} == built_in.resolved | {"case": None}


def test_the_defaults_are_the_sect61_values():
    case = case_from_dict({})
    assert case.earthquake.coherence == 0.0 == defaults.EARTHQUAKE["coherence"]
    assert case.vehicles == defaults.CHINA_STAR and len(case.vehicles) == 11
    assert case.vehicles.count("coach") == 9 and case.vehicles[0] == case.vehicles[-1] == "locomotive"
    assert (case.speed, case.lead_in, case.earthquake.apparent_velocity) == (50.0, 50.0, 1000.0)
    assert (case.n_base, case.points_per_halfwidth) == (30, 0.5)
    assert load_case(CASES_DIR / "sect62.toml").earthquake.coherence == 0.6  # states its own
    # a GroundMotion built in code keeps Eq. (9)'s factor of Sects. 6.2-6.3; a case sets its own
    assert GroundMotion.from_dict({}).coherence == defaults.EQ9_COHERENCE == 0.6
    assert case.earthquake == GroundMotion.paper(coherence=0.0)


def test_the_train_module_uses_the_same_china_star_train():
    from tbsym.solve.model.train import CHINA_STAR

    assert CHINA_STAR == defaults.CHINA_STAR


# ---------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------


def test_the_sect61_file_prints_as_the_default(capsys):
    code, default, err = printed(capsys, "--json")
    assert code == 0 and err == ""
    code, named, _ = printed(capsys, str(DEFAULT_CASE), "--json")
    assert code == 0 and named == default
    table = strict_json(default)
    assert table == load_case().resolved
    assert table["train"]["speed"] == 50.0 and "speed_kmh" not in table["train"]  # SI: m/s
    assert table["train"]["vehicles"] == list(defaults.CHINA_STAR)


def test_the_toml_output_carries_units_and_reads_back(capsys, tmp_path):
    code, text, _ = printed(capsys)
    assert code == 0
    lines = text.splitlines()
    assert "speed = 50.0  # m/s" in lines and "apparent_velocity = 1000.0  # m/s" in lines
    assert "coherence = 0.0" in lines and "n_base = 30" in lines
    assert tomllib.loads(text) == load_case().resolved


@pytest.mark.parametrize("path", BUILT_IN, ids=[p.stem for p in BUILT_IN])
@pytest.mark.parametrize("form", ["toml", "json"])
def test_the_printed_case_is_a_case_file_of_the_same_case(path, form, capsys, tmp_path):
    code, text, _ = printed(capsys, str(path), *(["--json"] if form == "json" else []))
    assert code == 0
    again = tmp_path / "again.toml"
    again.write_text(text if form == "toml" else toml_text(strict_json(text)), encoding="utf-8")
    case, reread = load_case(path), load_case(again)
    assert reread.resolved == case.resolved
    same_case(reread, case)


MEMORY_CASES = {
    "explicit spectra": {"excitation": {"earthquake": {
        "lateral": {"S0": 1e-3, "omega_g": 10.0, "zeta_g": 0.5}, "modulation": "none",
        "apparent_velocity": "inf", "target_pga": 1.0, "peak_factor": 3}}},
    "vertical spectrum, open strong phase": {"excitation": {"earthquake": {
        "vertical": {"S0": 1e-4, "omega_g": 20.0, "zeta_g": 0.6, "omega_f": 2.0}, "modulation": {"tc": "inf"},
        "truncation": 1e-4}}},
    "incoherent soft sites": {"excitation": {"earthquake": {
        "coherency": {"model": "luco_wong", "alpha": 5e-4}, "sites": [{"foundations": [3, 4], "omega_gh": 9}],
        "target_pga": 1.2}}},
    "bridge alone": {"train": {"vehicles": [], "speed_kmh": 200},
                     "outputs": {"names": ["bridge_midpoint.vertical_acceleration"], "points": {"q": {"x": 100}}}},
    "two vehicles": {
        "train": {"vehicles": ["locomotive", "coach"]}, "analysis": {"dt": 0.01, "duration": 3, "psd_times": [1, 2]},
        "outputs": {"points": {"tail": {"vehicle": 2, "body": "t1"}},
                    "names": ["tail.lateral_acceleration", "locomotive.vertical_acceleration"]},
        "assessment": {"vehicles": [1, 2], "thresholds": {"locomotive.vertical_acceleration": 1.5},
                       "comfort": False}},
    "assessment off": {"assessment": {"enabled": False}, "bridge": {"n_modes": 10, "deck": {"area": 10}}},
}


@pytest.mark.parametrize("data", MEMORY_CASES.values(), ids=MEMORY_CASES)
def test_a_resolved_case_reads_back_as_the_same_case(data):
    case = case_from_dict(data, "memory")
    for table in (tomllib.loads(toml_text(case.resolved)), strict_json(json.dumps(case.resolved))):
        again = case_from_dict(table, "memory")
        assert again.resolved == case.resolved
        same_case(again, case)


def test_vehicle_files_print_as_paths_that_read_back_from_anywhere(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copy(BUILTIN_DIR / "coach.toml", folder / "mine.toml")
    (folder / "case.toml").write_text('[train]\nvehicles = ["locomotive", "mine.toml"]\n', encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    code, text, _ = printed(capsys, str(folder / "case.toml"), "--json")
    assert code == 0
    vehicles = strict_json(text)["train"]["vehicles"]
    assert vehicles == ["locomotive", str((folder / "mine.toml").resolve())]
    (elsewhere / "again.toml").write_text(toml_text(strict_json(text)), encoding="utf-8")
    assert load_case(elsewhere / "again.toml").vehicles == tuple(vehicles)


@pytest.mark.parametrize("text", [
    "[train]\nspeed = -1\n[grid]\nn_base = 0\n",   # two bad fields
    "[train\n",                                     # not TOML
    "[colour]\nred = 1\n",                          # an unknown table
])
def test_a_bad_case_file_is_refused_in_one_line(text, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    for extra in ([], ["--json"]):
        code, out, err = printed(capsys, str(path), *extra)
        assert code == 2 and out == ""
        assert len(err.splitlines()) == 1 and err.startswith(f"tbsym case: error: {path}")


def test_a_missing_case_file_is_refused_in_one_line(tmp_path, capsys):
    code, out, err = printed(capsys, str(tmp_path / "none.toml"))
    assert code == 2 and out == "" and len(err.splitlines()) == 1 and "none.toml" in err


# ---------------------------------------------------------------------------------------
# A case built from a dict records its TOML, and the assessment keeps ride comfort
# ---------------------------------------------------------------------------------------


def test_a_case_built_from_a_dict_records_its_resolved_toml():
    case = case_from_dict({"train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 144.0}}, "memory")
    assert tomllib.loads(case.text) == case.resolved
    assert case.resolved["train"]["speed"] == 40.0
    written = "[train]\nspeed = 40.0\n"
    assert case_from_dict(tomllib.loads(written), "file.toml", written).text == written  # a file's own text


def test_the_assessment_of_a_dict_built_case_keeps_ride_comfort():
    case = case_from_dict({"bridge": {"n_modes": 6}, "train": {"vehicles": ["locomotive", "coach"]},
                           "outputs": {"names": ["locomotive.lateral_acceleration",
                                                 "locomotive.vertical_acceleration",
                                                 "bridge_midpoint.vertical_acceleration"]}}, "memory")
    omega = np.linspace(2 * math.pi * 0.2, 2 * math.pi * 30.0, 301)
    t = np.linspace(0.0, 3.0, 31)
    psd = np.full((1, 3, omega.size, 4), 1e-4)
    response = RandomResponse(
        time=t, sources=("irregularity",), outputs=case.outputs, units=("m/s^2",) * 3,
        variance=np.ones((1, 3, t.size)), mean=np.zeros((3, t.size)), method="pem",
        omega=omega, psd_time=t[::10], psd=psd, case_text=case.text,
    )
    dataset = to_dataset(response)
    # re-assessed from the result alone: the points come from the case it records
    report = assess(dataset, dataclasses.replace(case.assessment, vehicles=()))
    assert set(report["comfort"]) == {"locomotive"}
    assert report["comfort"] == assess(dataset, dataclasses.replace(case.assessment, vehicles=()),
                                       case.points)["comfort"]
