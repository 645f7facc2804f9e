"""Deterministic histories (issue 5): reading and integrating a ground record, the step rule, the
run against an independent route, exact superposition and rigid shifts, the ``tbsym history``
command and its bad input."""

from __future__ import annotations

import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods.analysis import mean_response
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.newmark_stability import NonFiniteStateError
from tbsym.solve.methods.history import (
    GroundRecord,
    analysis_step,
    integrate_record,
    read_ground_motion,
    read_irregularity,
    run_history,
)
from tbsym.solve.excitation.inputs import GroundHistory
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.methods.runner import build_model

SPEED = 50.0  # m/s
OUTPUTS = ["locomotive.lateral_acceleration", "locomotive.vertical_displacement",
           "bridge_midpoint.lateral_displacement", "bridge_midpoint.vertical_acceleration"]


#: The table of small_case(SMALL): one locomotive entering the paper's bridge, 1.2 s in steps of 0.01 s.
SMALL = {
    "train": {"vehicles": ["locomotive"], "speed": SPEED, "lead_in": 20.0},
    # bands that make Δt = 0.01 s fine (0.5/ω_max): 40 rad/s
    "excitation": {"earthquake": {"apparent_velocity": 500.0, "band": [1.0, 40.0]},
                   "irregularity": {"band": [0.1, 0.8]}},
    "analysis": {"dt": 0.01, "duration": 1.2},
    "outputs": {"names": OUTPUTS},
}


def gaussian_cosine(t, amplitude, centre, width, omega):
    """d = amplitude·exp(−((t−c)/w)²)·cos(ω(t−c)) and its velocity and acceleration."""
    s = (t - centre) / width
    envelope = np.exp(-(s**2))
    de = -2 * s / width * envelope
    dde = (4 * s**2 - 2) / width**2 * envelope
    c, sn = np.cos(omega * (t - centre)), np.sin(omega * (t - centre))
    return (amplitude * envelope * c, amplitude * (de * c - envelope * omega * sn),
            amplitude * (dde * c - 2 * de * omega * sn - envelope * omega**2 * c))


def analytic_ground(t):
    """(d, v, a) of a smooth pulse, lateral and vertical, (2, nt) each (m, m/s, m/s²); quiet at 0."""
    lateral = gaussian_cosine(t, 0.02, 1.0, 0.2, 2 * np.pi * 1.5)
    vertical = gaussian_cosine(t, 0.01, 1.1, 0.2, 2 * np.pi * 2.0)
    return tuple(np.vstack([lateral[k], vertical[k]]) for k in range(3))


def write_record(path: Path, t, lateral, vertical, header="time,lateral,vertical") -> Path:
    rows = [header] + [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, lateral, vertical)]
    path.write_text("\n".join(rows) + "\n")
    return path


def write_profile(path: Path, x, ry, rtheta, rz) -> Path:
    rows = ["x,ry,rtheta,rz"] + [f"{a:.17g},{b:.17g},{c:.17g},{d:.17g}" for a, b, c, d in zip(x, ry, rtheta, rz)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture
def record_file(tmp_path):
    t = np.arange(0.0, 2.2 + 1e-9, 0.005)
    _, _, a = analytic_ground(t)
    return write_record(tmp_path / "record.csv", t, a[0], a[1])


# --------------------------------------------------------------------------------------------
# The record: reading, integration, step rule
# --------------------------------------------------------------------------------------------


def test_reading_a_record_keeps_its_step_and_columns_in_any_order(tmp_path):
    t = np.arange(0.0, 0.1, 0.01)
    path = tmp_path / "r.csv"
    lines = ["# comment", "Vertical, time ,lateral,note"] + [f"{-k},{x:g},{2 * k},n" for k, x in enumerate(t)]
    path.write_text("\n".join(lines) + "\n")
    record = read_ground_motion(path)
    assert record.dt == pytest.approx(0.01) and record.source == str(path)
    np.testing.assert_array_equal(record.acceleration, [2 * np.arange(t.size), -np.arange(t.size)])


def test_integration_is_exact_for_piecewise_linear_acceleration():
    h = 0.01
    t = np.arange(0.0, 1.0 + 1e-9, h)
    a = np.vstack([0.3 + 2.0 * t, -1.5 * t])  # linear: trapezoid and the cubic rule are exact
    history = integrate_record(GroundRecord(h, a), until=1.0, baseline="none")
    n = t.size
    d, v = history.displacement[:, :n, 0], history.velocity[:, :n, 0]
    np.testing.assert_allclose(v, np.vstack([0.3 * t + t**2, -0.75 * t**2]), atol=1e-12)
    np.testing.assert_allclose(d, np.vstack([0.15 * t**2 + t**3 / 3, -0.25 * t**3]), atol=1e-12)


def test_integration_of_a_smooth_record_converges_at_second_order_and_the_baseline_zeroes_the_drift():
    errors = []
    for h in (0.02, 0.01, 0.005):
        t = np.arange(0.0, 2.2 + 1e-9, h)
        d, v, a = analytic_ground(t)
        history = integrate_record(GroundRecord(h, a), until=2.2, baseline="none")
        errors.append(np.abs(history.displacement[:, : t.size, 0] - d).max())
        np.testing.assert_allclose(history.velocity[:, : t.size, 0], v, atol=1e-2 * np.abs(v).max())
    np.testing.assert_allclose(errors[0] / errors[1], 4.0, rtol=0.1)
    np.testing.assert_allclose(errors[1] / errors[2], 4.0, rtol=0.1)
    # A record with an offset drifts; the constant baseline removes exactly that offset.
    h = 0.005
    t = np.arange(0.0, 2.2 + 1e-9, h)
    d, v, a = analytic_ground(t)
    offset = np.array([[0.05], [-0.02]])  # m/s², e.g. an instrument bias
    corrected = integrate_record(GroundRecord(h, a + offset), until=3.0, baseline="constant")
    assert np.abs(corrected.velocity[:, t.size - 1 :, 0]).max() < 1e-12  # no drift after the record
    np.testing.assert_allclose(corrected.displacement[:, : t.size, 0], d, atol=1e-3 * np.abs(d).max())
    raw = integrate_record(GroundRecord(h, a + offset), until=3.0, baseline="none")
    np.testing.assert_allclose(raw.velocity[:, -1, 0], offset[:, 0] * 2.2, rtol=1e-3)  # drift = offset·T


def test_analysis_step_is_a_multiple_of_the_record_step(small_case):
    case = small_case(SMALL)
    record = GroundRecord(0.005, np.zeros((2, 10)), "rec.csv")
    assert analysis_step(case, record, False)[0] == pytest.approx(0.01)  # the case's dt = 2 × 0.005
    # without analysis.dt: the largest multiple of the record step up to 0.5/ω_max = 0.5/40 s
    automatic = replace(case, dt=None)
    assert analysis_step(automatic, record, False) == pytest.approx((0.01, 40.0))
    assert analysis_step(automatic, GroundRecord(0.001, np.zeros((2, 10))), False)[0] == pytest.approx(0.012)
    assert analysis_step(automatic, GroundRecord(0.02, np.zeros((2, 10))), False)[0] == pytest.approx(0.02)
    assert analysis_step(automatic, None, True) == pytest.approx((0.0125, 40.0))  # irregularity alone
    with pytest.raises(InputError, match=r"rec\.csv: time step 0\.005 s does not divide .*analysis\.dt = 0\.0125"):
        analysis_step(replace(case, dt=0.0125), record, False)
    with pytest.raises(InputError, match="does not divide"):
        analysis_step(replace(case, dt=0.002), record, False)  # finer than the record
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(InputError, match=r"analysis\.dt"):
            analysis_step(case, record, False, dt=bad)


# --------------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------------


def test_recorded_ground_motion_run_equals_an_independent_run_with_the_analytic_ground(small_case, record_file):
    case = small_case(SMALL)
    result = run_history(case, ground_motion=record_file)
    assert result.outputs == tuple(OUTPUTS) and result.time[1] == pytest.approx(0.01)
    # Independent route: the analytic ground displacement, velocity and acceleration (no
    # integration) on the engine directly, from rest; gravity from mean_response.
    model = build_model(case, assessment=False)
    h = 0.0005
    tg = np.arange(0.0, 2.2, h)
    exact = GroundHistory(h, *(x[:, :, None] for x in analytic_ground(tg)), model.bridge.foundation_x,
                          case.earthquake.apparent_velocity)
    problem = TrainBridgeProblem(model.system, [exact])
    dynamic = np.zeros((len(OUTPUTS), result.time.size))

    def observe(step, t, u, v, a):
        dynamic[:, step] = problem.evaluate(model.outputs, t, u, v, a)[:, 0]

    newmark(problem, result.time, observe=observe)
    gravity = mean_response(model.system, model.outputs, result.time)
    np.testing.assert_allclose(result.gravity, gravity, rtol=0, atol=1e-9 * np.abs(gravity).max())
    peak = np.abs(dynamic).max(axis=1, keepdims=True)
    assert np.all(peak > 0)
    assert np.all(np.abs(result.response - result.gravity - dynamic) < 2e-3 * peak)
    assert result.attrs["gravity"].startswith("included")


def test_inputs_superpose_and_a_constant_track_offset_only_lifts_the_train(small_case, tmp_path, record_file):
    case = small_case(SMALL)
    x = np.arange(-100.0, 200.0, 0.1)
    offset = 5e-3  # m, the same everywhere: the vehicles ride a rigidly raised track
    constant = write_profile(tmp_path / "flat.csv", x, 0 * x, 0 * x, np.full_like(x, offset))
    wavy = write_profile(tmp_path / "wavy.csv", x, 2e-3 * np.sin(x / 3), 2e-4 * np.cos(x / 5), 3e-3 * np.sin(x / 4 + 1))
    lifted = run_history(case, irregularity=constant)
    lift = lifted.response - lifted.gravity
    np.testing.assert_allclose(lift[OUTPUTS.index("locomotive.vertical_displacement")], offset, rtol=1e-9)
    for name in OUTPUTS:
        if name != "locomotive.vertical_displacement":
            assert np.abs(lift[OUTPUTS.index(name)]).max() < 1e-9 * max(1.0, np.abs(lifted.gravity).max())
    both = run_history(case, ground_motion=record_file, irregularity=wavy)
    ground = run_history(case, ground_motion=record_file)
    track = run_history(case, irregularity=wavy)
    np.testing.assert_allclose(both.gravity, ground.gravity, rtol=0, atol=1e-12 * np.abs(ground.gravity).max())
    superposed = (ground.response - ground.gravity) + (track.response - track.gravity)
    scale = np.abs(superposed).max(axis=1, keepdims=True)
    assert np.all(np.abs(both.response - both.gravity - superposed) < 1e-9 * scale)


def test_the_bridge_alone_rides_a_slow_uniform_ground_motion_quasi_statically(tmp_path):
    case = case_from_dict({
        "train": {"vehicles": []},
        "excitation": {"earthquake": {"apparent_velocity": "inf", "band": [0.5, 20.0]}},
        "analysis": {"dt": 0.02, "duration": 10.0},
        "outputs": {"names": ["bridge_midpoint.lateral_displacement", "bridge_midpoint.vertical_displacement"]},
    }, "alone.toml")
    h = 0.02
    t = np.arange(0.0, 10.0 + 1e-9, h)
    slow = [gaussian_cosine(t, amplitude, 5.0, 1.5, 2 * np.pi * 0.2) for amplitude in (0.1, 0.05)]
    result = run_history(case, ground_motion=write_record(tmp_path / "slow.csv", t, slow[0][2], slow[1][2]))
    # a 0.2 Hz uniform support motion is quasi-static for a bridge whose first mode is at 11.4 rad/s:
    # the deck moves with the ground, up to the inertia term (ω/ω1)² ≈ 1 %
    ground = np.vstack([slow[0][0], slow[1][0]])
    np.testing.assert_allclose(result.response - result.gravity, ground, rtol=0, atol=0.03 * np.abs(ground).max())
    np.testing.assert_allclose(result.gravity, 0.0, atol=1e-15)


def test_histories_of_a_run_are_keyed_by_output_name(small_case, record_file):
    result = run_history(small_case(SMALL, analysis__duration=0.2), ground_motion=record_file)
    series = result.histories()
    assert list(series) == ["time", *OUTPUTS]
    np.testing.assert_array_equal(series[OUTPUTS[1]], result.response[1])


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def case_file(tmp_path, text_extra="") -> Path:
    path = tmp_path / "case.toml"
    path.write_text(f"""
[train]
vehicles = ["locomotive"]
speed = {SPEED}
lead_in = 20.0
[excitation.earthquake]
apparent_velocity = 500.0
band = [1.0, 40.0]
[excitation.irregularity]
band = [0.1, 0.8]
[analysis]
duration = 0.5
{text_extra}
[outputs]
names = {OUTPUTS!r}
""".replace("'", '"'))
    return path


def test_history_command_writes_csv_netcdf_and_png_atomically(tmp_path, record_file, capsys):
    import xarray as xr

    out = tmp_path / "out"
    assert main(["history", str(case_file(tmp_path, "dt = 0.01")), "--ground-motion", str(record_file),
                 "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["history.csv", "history.nc", "history.png"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left behind
    table = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header == ["time [s]"] + [f"{name} [{unit}]" for name, unit in zip(
        OUTPUTS, ["m/s^2", "m", "m", "m/s^2"])]
    with xr.open_dataset(out / "history.nc", engine="h5netcdf") as dataset:
        dataset = dataset.load()
    np.testing.assert_allclose(dataset["time"].values, np.arange(51) * 0.01, atol=1e-12)
    np.testing.assert_allclose(dataset["response"].values[:, :], np.array([table[n] for n in table.dtype.names[1:]]),
                               rtol=1e-9, atol=1e-15)
    assert list(dataset["unit"].values) == ["m/s^2", "m", "m", "m/s^2"]
    assert dataset.attrs["ground_motion"] == str(record_file) and dataset.attrs["baseline"] == "constant"
    assert (out / "history.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a second run into the same directory needs --overwrite and replaces the result as a whole
    shorter = case_file(tmp_path, "dt = 0.01").read_text().replace("duration = 0.5", "duration = 0.25")
    (tmp_path / "shorter.toml").write_text(shorter)
    again = ["history", str(tmp_path / "shorter.toml"), "--ground-motion", str(record_file), "--out", str(out),
             "--quiet"]
    assert main(again) == 2 and "give --overwrite" in capsys.readouterr().err
    assert main([*again, "--overwrite"]) == 0
    assert np.genfromtxt(out / "history.csv", delimiter=",", names=True).size == 26
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    # a directory with the user's own files in it is never written into
    (out / "notes.txt").write_text("mine")
    assert main([*again, "--overwrite"]) == 2 and "not a tbsym result" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


BAD_RECORDS = {
    "non-monotonic time": ("time,lateral,vertical\n0,0,0\n0.01,1,1\n0.005,0,0\n0.02,0,0\n0.03,0,0\n",
                           r"line 4: time = 0\.005 s after 0\.01 s; expected strictly increasing time"),
    "nan": ("time,lateral,vertical\n0,0,0\n0.01,nan,1\n0.02,0,0\n0.03,0,0\n",
            r"line 3: lateral = nan; expected a finite number \(m/s\^2\)"),
    "missing column": ("time,lateral\n0,0\n0.01,1\n0.02,0\n0.03,0\n",
                       r"missing column\(s\) vertical; expected a header row with time \(s\), lateral"),
    "not a number": ("time,lateral,vertical\n0,0,0\n0.01,x,1\n0.02,0,0\n0.03,0,0\n", r"line 3: lateral = 'x' is not a number"),
    "short row": ("time,lateral,vertical\n0,0,0\n0.01,1\n0.02,0,0\n0.03,0,0\n", r"line 3: 2 fields; expected 3"),
    "non-uniform step": ("time,lateral,vertical\n0,0,0\n0.01,1,1\n0.02,0,0\n0.035,0,0\n0.045,0,0\n",
                         r"line 5: time step 0\.015 s; expected a uniform step"),
    "late start": ("time,lateral,vertical\n1,0,0\n1.01,1,1\n1.02,0,0\n1.03,0,0\n", r"time = 1 s; expected the record to start at 0 s"),
    "too short": ("time,lateral,vertical\n0,0,0\n0.01,1,1\n", r"2 data rows; expected at least 4"),
    "step not dividing": ("time,lateral,vertical\n" + "".join(f"{k * 0.003:.3f},0,0\n" for k in range(100)),
                          r"time step 0\.003 s does not divide the analysis step analysis\.dt = 0\.01 s"),
}


@pytest.mark.parametrize("name", list(BAD_RECORDS))
def test_bad_ground_motion_files_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, name):
    text, message = BAD_RECORDS[name]
    record = tmp_path / "bad.csv"
    record.write_text(text)
    out = tmp_path / "out"
    assert main(["history", str(case_file(tmp_path, "dt = 0.01")), "--ground-motion", str(record),
                 "--out", str(out), "--quiet"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and str(record) in error, error
    assert re.search(message, error), error
    assert not out.exists()


def test_missing_files_and_no_input_are_one_line_errors(tmp_path, capsys):
    case = str(case_file(tmp_path))
    assert main(["history", case, "--out", str(tmp_path / "out")]) == 2
    assert "give --ground-motion FILE, --irregularity FILE or both" in capsys.readouterr().err
    assert main(["history", case, "--ground-motion", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "nope.csv: no such ground-motion file" in error and error.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_an_irregularity_profile_must_cover_the_route(tmp_path, capsys):
    x = np.arange(0.0, 400.0, 1.0)  # the bridge only: the train starts 20 m before it
    profile = write_profile(tmp_path / "bridge_only.csv", x, 0 * x, 0 * x, 0 * x)
    assert main(["history", str(case_file(tmp_path, "dt = 0.01")), "--irregularity", str(profile),
                 "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "bridge_only.csv: x covers [0, 399] m but the wheelsets run over" in error
    assert not (tmp_path / "out").exists()
    unsorted = tmp_path / "unsorted.csv"
    unsorted.write_text("x,ry,rtheta,rz\n0,0,0,0\n2,0,0,0\n1,0,0,0\n3,0,0,0\n")
    with pytest.raises(InputError, match=r"unsorted\.csv line 4: x = 1 m after 2 m"):
        read_irregularity(unsorted)


def test_a_non_positive_step_is_an_input_error(small_case, tmp_path, capsys, record_file):
    assert main(["history", str(case_file(tmp_path, "dt = 0.0")), "--ground-motion", str(record_file),
                 "--out", str(tmp_path / "out")]) == 2
    assert "analysis.dt = 0.0: expected a finite number > 0" in capsys.readouterr().err
    with pytest.raises(InputError, match=r"analysis\.dt = -0\.01"):
        run_history(small_case(SMALL), ground_motion=record_file, dt=-0.01)


def test_a_blow_up_names_the_time_and_the_quantity_and_writes_nothing(tmp_path, capsys, record_file):
    # β ≈ 0 is only conditionally stable: Δt = 0.2 s is refused before the run (issue 15) ...
    with pytest.raises(InputError, match=r"analysis\.dt = 0\.2 s is too large for newmark_gamma = 0\.5"):
        run_history(case_from_dict(tomllib.loads(case_file(tmp_path, "dt = 0.2\nnewmark_beta = 1e-9").read_text()),
                                   "unstable.toml"), ground_motion=record_file)
    # ... while γ < ½, asked for, grows every mode until the run stops
    unstable = case_file(tmp_path, "dt = 0.2\nnewmark_gamma = 0.05\nallow_negative_numerical_damping = true")
    unstable = unstable.read_text().replace("duration = 0.5", "duration = 80.0")
    path = tmp_path / "unstable.toml"
    path.write_text(unstable)
    t = np.arange(0.0, 0.2 * 5, 0.2)
    record = write_record(tmp_path / "kick.csv", t, [0, 0.5, -0.5, 0.3, 0], [0, 0.2, 0.1, -0.3, 0])
    with pytest.raises(NonFiniteStateError) as raised, pytest.warns(UserWarning, match="coarse"):
        run_history(case_from_dict(tomllib.loads(unstable), "unstable.toml"), ground_motion=record)
    assert f"t = {raised.value.time:.6g} s" in str(raised.value)
    assert ("vehicle 1 (locomotive)" in str(raised.value)) or ("bridge mode" in str(raised.value))
    out = tmp_path / "out"
    with pytest.warns(UserWarning, match="coarse"):
        assert main(["history", str(path), "--ground-motion", str(record), "--out", str(out), "--quiet"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("tbsym history: error:")]
    assert len(errors) == 1 and "nothing written" in errors[0]
    assert "state grew past the displacement bound at t = " in errors[0] or "state became non-finite at t = " in errors[0]
    assert not out.exists()
