"""The example inputs under examples/ are what the README says: each is read by its loader, the
quick case runs through `tbsym run` (shortened here; in full under -m slow, timed), and the
ground-motion CSV drives `tbsym history`."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.solve.config.case import load_case
from tbsym.solve.excitation.records import read_ground_motion
from tbsym.solve.study.sweep_spec import load_sweep

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_quick_case_is_one_locomotive_on_the_paper_bridge_for_two_seconds():
    case = load_case(EXAMPLES / "quick.toml")
    paper = load_case()
    assert case.vehicles == ("locomotive",) and case.bridge.n_modes == 20 and case.duration == 2.0
    assert case.speed == pytest.approx(50.0) and case.lead_in == 0.0  # 180 km/h, at the abutment
    assert case.bridge.spans == paper.bridge.spans and case.earthquake == paper.earthquake
    assert case.assessment.vehicles == (0,) and len(case.outputs) == 4


def test_the_sweep_is_the_quick_case_at_three_speeds():
    sweep = load_sweep(EXAMPLES / "speed_sweep.toml")
    assert [case.values["train.speed_kmh"] for case in sweep.cases] == [120.0, 180.0, 240.0]
    speeds = [case.data["train"].get("speed_kmh", case.data["train"].get("speed", 0) * 3.6) for case in sweep.cases]
    assert speeds == pytest.approx([120.0, 180.0, 240.0])
    assert all(case.data["train"]["vehicles"] == ["locomotive"] for case in sweep.cases)
    assert sweep.psd_time == 1.5 and sweep.omega_max == 40.0


def test_the_ground_motion_record_reads_as_a_pulse_in_metres_per_second_squared():
    record = read_ground_motion(EXAMPLES / "ground_motion.csv")
    assert record.dt == pytest.approx(0.005) and record.duration == pytest.approx(4.0)
    lateral, vertical = record.acceleration
    # the Ricker pulse 1.5·(1 − 2u)·exp(−u), u = (π·2.6 Hz·(t − 1.2 s))², peaks at t = 1.2 s
    assert np.abs(lateral).max() == pytest.approx(1.5, rel=1e-3)
    assert record.dt * np.argmax(np.abs(lateral)) == pytest.approx(1.2, abs=1e-9)
    assert np.abs(vertical).max() == pytest.approx(0.5, rel=1e-3)
    assert abs(lateral[0]) < 1e-9 and abs(lateral[-1]) < 1e-9  # the ground at rest at both ends


def test_the_design_spectrum_example_reads():
    case = load_case(EXAMPLES / "ec8_ground_c.toml")
    assert case.earthquake.design is not None


def shortened(tmp_path: Path, duration: float) -> Path:
    text = (EXAMPLES / "quick.toml").read_text(encoding="utf-8")
    assert "duration = 2.0" in text
    path = tmp_path / "quick.toml"
    path.write_text(text.replace("duration = 2.0", f"duration = {duration}"), encoding="utf-8")
    return path


def test_the_quick_case_runs_through_tbsym_run_and_the_record_through_tbsym_history(tmp_path, capsys):
    case = shortened(tmp_path, 0.3)
    assert main(["run", str(case), "-o", str(tmp_path / "run"), "-q", "--no-assess", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    bridge = summary["outputs"]["bridge_midpoint.lateral_displacement"]
    # the earthquake's modulation rises from ge(0) = 0: the SD grows over the first 0.3 s
    assert bridge["t_max"] == pytest.approx(0.3, abs=0.01) and bridge["max_sd"] > 0
    assert main(["history", str(case), "--ground-motion", str(EXAMPLES / "ground_motion.csv"),
                 "-o", str(tmp_path / "history"), "-q", "--json"]) == 0
    peaks = json.loads(capsys.readouterr().out)["outputs"]
    assert set(peaks) == set(load_case(case).outputs)
    assert all(np.isfinite(row["max_abs_total"]) for row in peaks.values())


@pytest.mark.slow
def test_the_quick_example_runs_in_about_ten_seconds(tmp_path):
    """The README's quick example in full: its CPU time (s, this process) is about 10 s."""
    start = time.process_time()
    assert main(["run", str(EXAMPLES / "quick.toml"), "-o", str(tmp_path / "quick"), "-q"]) == 0
    cpu = time.process_time() - start
    names = {p.name for p in (tmp_path / "quick").iterdir()}
    assert {"assessment.json", "results.nc", "summary.json", "sd_vehicles.png", "sd_bridge.png"} <= names
    assert cpu < 20.0, f"{cpu:.1f} s of CPU"
