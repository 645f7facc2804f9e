"""Issue 18 item 5: ``tbsym ground-motion [CASE] [--samples N --seed S] --out DIR``, and the example case."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "ec8_ground_c.toml"
EC8_CASE = """
[excitation.earthquake]
spectrum = { code = "EC8", type = 1, ground = "C", ag = 0.15, damping = 0.05, duration = 10.0 }
"""
FILES = ["ground_motion.json", "ground_motion.png"]


def _relative_error(summary: dict, component: str, key: str) -> float:
    periods = np.asarray(summary["periods_s"])
    keep = (periods >= 0.1) & (periods <= 4.0)
    values = np.asarray(summary[component][key], dtype=float)[keep]
    target = np.asarray(summary[component]["target_sa_m_s2"], dtype=float)[keep]
    return float(np.max(np.abs(values / target - 1.0)))


@pytest.fixture(scope="module")
def ec8_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ground_motion")
    case = folder / "ec8.toml"
    case.write_text(EC8_CASE)
    out = folder / "out"
    code = main(["ground-motion", str(case), "--samples", "20", "--seed", "3", "--out", str(out)])
    return code, out


def test_ec8_case_writes_the_input_and_its_spectra(ec8_run):
    code, out = ec8_run
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == FILES
    assert (out / "ground_motion.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "ground_motion.json").read_text())
    for key in ("periods_s", "omega_rad_s", "lateral", "vertical", "clough_penzien_fit", "unverified", "design",
                "damping", "duration_s", "band_rad_s", "samples", "target", "tbsym_result_format"):
        assert key in summary, key
    for component in ("lateral", "vertical"):
        for key in ("psd_m2_s3", "target_sa_m_s2", "implied_sa_m_s2", "samples_mean_sa_m_s2"):
            assert len(summary[component][key]) == len(summary["omega_rad_s" if key == "psd_m2_s3" else "periods_s"])
        assert _relative_error(summary, component, "implied_sa_m_s2") < 0.05
    periods = np.asarray(summary["periods_s"])
    assert periods[0] == pytest.approx(0.05) and periods[-1] == pytest.approx(4.0)
    assert summary["samples"] == {"n_samples": 20, "seed": 3, "dt_s": 0.005,
                                  "record_length_s": summary["samples"]["record_length_s"], "foundation": 0}
    assert summary["target"].startswith("EC8 Type 1 horizontal, ground C")
    assert any("Table 3.2" in note for note in summary["unverified"])
    fit = summary["clough_penzien_fit"]
    assert all(fit[k]["value"] > 0 for k in ("S0", "omega_g", "zeta_g", "zeta_f"))
    # 20 samples are noisy (their mean's SD is about 5 % per period) and modulated by Eq. (8)
    assert _relative_error(summary, "lateral", "samples_mean_sa_m_s2") < 0.35


def test_a_second_write_needs_overwrite(ec8_run, tmp_path, capsys):
    _, out = ec8_run
    before = (out / "ground_motion.json").read_bytes()
    assert main(["ground-motion", "--samples", "2", "--out", str(out)]) == 2
    assert "holds an earlier tbsym result" in capsys.readouterr().err
    assert (out / "ground_motion.json").read_bytes() == before


def test_paper_case_target_is_its_implied_spectrum(tmp_path):
    out = tmp_path / "paper"
    assert main(["ground-motion", "--samples", "4", "--out", str(out)]) == 0
    summary = json.loads((out / "ground_motion.json").read_text())
    assert summary["design"] is None and summary["unverified"] == []
    assert summary["lateral"]["target_sa_m_s2"] == summary["lateral"]["implied_sa_m_s2"]
    fit = summary["clough_penzien_fit"]  # the fit finds the paper's own parameters back
    assert fit["omega_g"]["value"] == pytest.approx(17.95, rel=0.02)
    assert fit["max_relative_error"] < 0.01


@pytest.mark.parametrize("case_text, arguments, message", [
    (EC8_CASE.replace('"C"', '"F"'), [], "excitation.earthquake.spectrum.ground = 'F': expected one of A, B, C, D, E"),
    (EC8_CASE.replace("duration = 10.0", "duration = -1.0"), [], "excitation.earthquake.spectrum.duration = -1.0"),
    (EC8_CASE.replace('code = "EC8"', 'code = "NZS1170"'), [], "excitation.earthquake.spectrum.code = 'NZS1170'"),
    (EC8_CASE, ["--samples", "0"], "--samples = 0: expected an integer >= 1"),
    (EC8_CASE, ["--seed", "x"], "--seed = 'x': expected an integer >= 0"),
])
def test_bad_input_exits_2_with_one_line_and_nothing_written(tmp_path, capsys, case_text, arguments, message):
    case = tmp_path / "bad.toml"
    case.write_text(case_text)
    out = tmp_path / "out"
    assert main(["ground-motion", str(case), *arguments, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # no staging folder left


def test_foreign_output_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["ground-motion", "--samples", "2", "--out", str(out), "--overwrite"]) == 2
    assert "not empty and not a tbsym result" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_the_example_case_loads_and_resolves():
    from tbsym.solve.config.case import case_from_dict, load_case

    case = load_case(EXAMPLE)
    paper = load_case(None)
    assert case.name == "ec8_ground_c"
    spectrum = case.resolved["excitation"]["earthquake"]["spectrum"]
    assert spectrum == {"code": "EC8", "type": 1, "ground": "C", "ag": 0.15, "importance_factor": 1.0,
                        "damping": 0.05, "duration": 10.0}
    assert case.earthquake.design.lateral_match.relative_error() < 0.05
    # the rest is the paper's case
    assert (case.vehicles, case.speed, case.sources, case.bridge) == (paper.vehicles, paper.speed, paper.sources,
                                                                       paper.bridge)
    # the paper's modulation with its strong phase stretched to the spectrum's duration
    modulation = case.earthquake.modulation
    assert (modulation.tb, modulation.c) == (paper.earthquake.modulation.tb, paper.earthquake.modulation.c)
    assert modulation.tc - modulation.tb == pytest.approx(10.0)
    assert case.earthquake.apparent_velocity == paper.earthquake.apparent_velocity
    assert case_from_dict(case.resolved).earthquake == case.earthquake
