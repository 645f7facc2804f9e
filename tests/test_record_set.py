"""Issue 18 item 4: a set of records as the earthquake of ``tbsym history``, statistics over the set."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.excitation.records import read_ground_motion
from tbsym.solve.methods.record_set import run_record_set

OUTPUTS = ["locomotive.lateral_acceleration", "bridge_midpoint.lateral_displacement"]
CASE = """
[train]
vehicles = ["locomotive"]
speed = 50.0
lead_in = 20.0
[excitation.earthquake]
apparent_velocity = 500.0
band = [1.0, 40.0]
[excitation.irregularity]
band = [0.1, 0.8]
[analysis]
dt = 0.01
duration = 0.6
[outputs]
names = ["locomotive.lateral_acceleration", "bridge_midpoint.lateral_displacement"]
[assessment]
enabled = false
"""


def write_records(folder, count=3):
    """``count`` seeded band-limited noise records (CSV, m/s²) of 4 s at 0.005 s."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 4.0 + 1e-9, 0.005)
    envelope = np.minimum(1.0, t / 0.5) * np.exp(-np.maximum(t - 2.5, 0.0))
    paths = []
    for i in range(count):
        lines = ["time,lateral,vertical"]
        omega = rng.uniform(5.0, 30.0, 40)
        phase = rng.uniform(0.0, 2 * np.pi, 40)
        lateral = envelope * np.cos(np.outer(t, omega) + phase).sum(axis=1) * 0.1
        vertical = 0.5 * np.roll(lateral, 17)
        lines += [f"{a:.6f},{b:.9g},{c:.9g}" for a, b, c in zip(t, lateral, vertical)]
        path = folder / f"record{i}.csv"
        path.write_text("\n".join(lines) + "\n")
        paths.append(path)
    return paths


@pytest.fixture
def case():
    import tomllib

    return case_from_dict(tomllib.loads(CASE), "set.toml")


def test_statistics_over_the_set_are_those_of_the_single_histories(tmp_path, case):
    from tbsym.solve.methods.history import run_history

    paths = write_records(tmp_path)
    records = [read_ground_motion(p) for p in paths]
    summary = run_record_set(case, records)
    assert summary["n_records"] == 3 and list(summary["outputs"]) == OUTPUTS
    single = []
    for record in records:
        result = run_history(case, record)
        single.append(np.max(np.abs(result.response - result.gravity), axis=1))
    single = np.asarray(single)
    for k, name in enumerate(OUTPUTS):
        row = summary["outputs"][name]
        assert row["mean_peak"] == pytest.approx(single[:, k].mean(), rel=1e-12)
        assert row["sd_peak"] == pytest.approx(single[:, k].std(ddof=1), rel=1e-12)
        assert [r["peaks"][name] for r in summary["records"]] == pytest.approx(list(single[:, k]), rel=1e-12)
    fit = summary["clough_penzien_fit"]
    assert fit["S0"]["value"] > 0 and fit["target"].startswith("mean of 3 records")


def test_history_command_with_a_record_set_and_pem(tmp_path, capsys):
    case_path = tmp_path / "set.toml"
    case_path.write_text(CASE)
    paths = write_records(tmp_path, 2)
    out = tmp_path / "out"
    assert main(["history", str(case_path), "--record-set", *map(str, paths), "--pem", "--quiet",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["record_set.json"]
    summary = json.loads((out / "record_set.json").read_text())
    assert summary["n_records"] == 2 and summary["pem"]
    for name in OUTPUTS:
        row = summary["outputs"][name]
        assert row["pem_max_sd"] > 0 and row["mean_peak"] > 0 and row["sd_peak"] >= 0


@pytest.mark.parametrize("arguments, message", [
    (["--record-set", "A.csv"], "expected at least 2 records"),
    (["--record-set", "A.csv", "B.csv", "--irregularity", "p.csv"], "--record-set and --irregularity"),
    (["--pem", "--ground-motion", "A.csv"], "--pem applies to --record-set"),
])
def test_bad_record_set_input_exits_2(tmp_path, capsys, arguments, message):
    out = tmp_path / "out"
    assert main(["history", *arguments, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()
