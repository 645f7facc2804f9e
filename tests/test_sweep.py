"""Parameter sweeps: expansion and validation of sweep files, the same numbers serially and on a
real Dask LocalCluster, skipping finished cases after a kill or a failure, the combined Dataset
against the cases' own results and against linear superposition, and the figures."""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.study import sweep as sweeps
from tbsym.solve.methods import task_execution
from tbsym.solve.study import sweep_execution, sweep_spec, sweep_tasks
from tbsym.solve.config.case import PREWARPED_STEP_PER_RADIAN, case_from_dict
from tbsym.solve.io.results import read_results
from tbsym.solve.methods.runner import run_pem_case
from tbsym.solve.study.sweep import SweepFailed, run_sweep
from tbsym.solve.study.sweep_dataset import read_sweep
from tbsym.solve.study.sweep_spec import load_sweep, parameter_digest, sweep_from_dict
from tbsym.solve.io.toml_writer import toml_text

REPO = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
VELOCITY = "excitation.earthquake.apparent_velocity"

# Two vehicles, ten modes, 2 s at 0.02 s, narrow bands (ω ≤ 25 rad/s keeps ω·Δt ≤ 0.5, so no
# step warning) and a coarse grid: a case runs in a fraction of a second on a quiet core.
REDUCED_BASE = {
    "case": {"name": "reduced"},
    "bridge": {"n_modes": 10},
    "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 180.0, "lead_in": 10.0},
    "excitation": {
        "sources": ["earthquake", "irregularity"],
        "earthquake": {"coherence": 0.6, "apparent_velocity": 1000.0, "band": [1.0, 25.0]},
        "irregularity": {"band": [0.06, 0.5]},
    },
    "analysis": {"dt": 0.02, "duration": 2.0, "precision": "double"},
    "grid": {"n_base": 6, "points_per_halfwidth": 0.3},
    "outputs": {"names": ["locomotive.lateral_acceleration", "bridge_midpoint.vertical_acceleration"]},
}


def reduced_sweep(axes: dict, mode: str = "product", base: dict | None = None, **extra):
    data = {"name": "reduced", "base": base or REDUCED_BASE, "mode": mode, "axes": axes, **extra}
    return sweep_from_dict(data, "reduced.toml")


def sweep_file_text(axes_toml: str, base: dict | None = None) -> str:
    """A sweep file with an inline [base] table (written through toml_text)."""
    base_toml = toml_text({"base": base or REDUCED_BASE})
    return f'name = "reduced"\n{base_toml}\n[axes]\n{axes_toml}\n'


# ---------------------------------------------------------------- expansion


def test_product_expands_in_c_order_and_writes_every_value_into_its_case():
    sweep = reduced_sweep({VELOCITY: [600, 1800, "inf"], "train.speed_kmh": [150.0, 200.0]})
    assert sweep.dims == ("apparent_velocity", "speed_kmh") and sweep.shape == (3, 2)
    assert len(sweep.cases) == 6
    expected = [(v, s) for v in (600, 1800, "inf") for s in (150.0, 200.0)]
    for case, (velocity, speed) in zip(sweep.cases, expected):
        assert case.data["excitation"]["earthquake"]["apparent_velocity"] == velocity
        assert case.data["train"]["speed_kmh"] == speed
        validated = case_from_dict(case.data, "check")
        assert validated.speed == pytest.approx(speed / 3.6)
        assert validated.earthquake.apparent_velocity == pytest.approx(float(velocity))
        # the TOML text of the case reads back to the same table
        assert tomllib.loads(case.text) == case.data
    assert sweep.cases[0].label == "apparent_velocity=600_speed_kmh=150"
    assert np.isinf(sweep.axes[0].coordinate[2]) and sweep.axes[0].numeric
    assert len({case.name for case in sweep.cases}) == 6
    assert all(case.name.endswith(case.digest) for case in sweep.cases)
    # the base is not modified by the expansion
    assert REDUCED_BASE["excitation"]["earthquake"]["apparent_velocity"] == 1000.0


def test_list_mode_zips_equal_axes_and_speed_replaces_speed_kmh():
    base = {**REDUCED_BASE, "train": {**REDUCED_BASE["train"]}}
    sweep = reduced_sweep({"train.speed": [40.0, 50.0, 60.0], VELOCITY: [500, 1000, 1500]}, mode="list", base=base)
    assert sweep.dims == ("case",) and sweep.shape == (3,)
    for case, speed, velocity in zip(sweep.cases, (40.0, 50.0, 60.0), (500, 1000, 1500)):
        assert case.data["train"]["speed"] == speed and "speed_kmh" not in case.data["train"]
        assert case.data["excitation"]["earthquake"]["apparent_velocity"] == velocity
    sources = reduced_sweep({"excitation.sources": [["earthquake"], ["irregularity"], ["earthquake", "irregularity"]]})
    assert list(sources.axes[0].coordinate) == ["earthquake", "irregularity", "earthquake+irregularity"]


def test_digest_is_of_the_physics_only():
    data = sweep_spec.deep_copy(REDUCED_BASE)
    same = sweep_spec.deep_copy(REDUCED_BASE)
    same["case"] = {"name": "another name", "description": "words"}
    same["analysis"]["duration"] = 2  # an integer for the same number
    assert parameter_digest(data) == parameter_digest(same)
    data["excitation"]["earthquake"]["apparent_velocity"] = "inf"
    same["excitation"]["earthquake"]["apparent_velocity"] = math.inf
    assert parameter_digest(data) == parameter_digest(same)
    same["excitation"]["earthquake"]["apparent_velocity"] = 1e12
    assert parameter_digest(data) != parameter_digest(same)


def test_the_shipped_sweeps_cover_the_papers_studies():
    wave = load_sweep("wave_passage")
    assert [float(v) for v in wave.axes[0].coordinate] == [600.0, 1200.0, 1800.0, math.inf]
    velocity = load_sweep("wave_velocity").axes[0].coordinate
    assert velocity.size >= 10 and velocity.min() == 400.0 and velocity.max() == 4000.0
    speed = load_sweep("train_speed")
    assert speed.shape[0] >= 9 and speed.axes[0].coordinate.min() == 100.0 and speed.axes[0].coordinate.max() == 420.0
    assert set(speed.axes[1].coordinate) == {"earthquake", "irregularity", "earthquake+irregularity"}
    both = load_sweep("train_speed_velocity")
    assert [float(v) for v in both.axes[1].coordinate] == [600.0, 1800.0, math.inf]
    for sweep in (wave, speed, both):
        case = case_from_dict(sweep.cases[0].data, "check")
        assert case.earthquake.coherence == 0.6 and case.speed > 0 and len(case.vehicles) == 11
    # the ve = 600 m/s 'both' cases of Fig. 13 are the ve = 600 m/s cases of Fig. 14
    shared = {c.digest for c in speed.cases} & {c.digest for c in both.cases}
    assert len(shared) == speed.shape[0]


TOML_KEYS = st.text(min_size=1, max_size=6)
TOML_LEAVES = st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), st.floats(allow_nan=False), st.text(max_size=8))
TOML_VALUES = st.recursive(
    TOML_LEAVES,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(TOML_KEYS, inner, max_size=3)),
    max_leaves=12,
)


@settings(max_examples=80, deadline=None)
@given(st.dictionaries(TOML_KEYS, TOML_VALUES, max_size=4))
def test_toml_text_reads_back_to_the_same_table(table):
    assert tomllib.loads(toml_text(table)) == table


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("axes", "mode", "message"),
    [
        ({"excitation.earthquake.wave_speed": [600]}, "product", r'axes\."excitation\.earthquake\.wave_speed".*wave_speed'),
        ({"train.top_speed": [100]}, "product", r'axes\."train\.top_speed".*unknown key'),
        ({"train.speed_kmh": []}, "product", r'axes\."train\.speed_kmh" = \[\]: empty axis'),
        ({"train.speed_kmh": 180}, "product", r'axes\."train\.speed_kmh" = 180: expected a list'),
        ({"train.speed_kmh": [-5.0]}, "product", r'axes\."train\.speed_kmh" = -5.*speed_kmh'),
        ({"train.speed_kmh": [100, 200], VELOCITY: [600]}, "list", r'equal length.*"train\.speed_kmh" has 2'),
        ({"train.speed_kmh": [100, 100.0]}, "product", r'axes\."train\.speed_kmh": the value 100 repeats'),
        ({"train.vehicles.first": ["coach"]}, "product", r'axes\."train\.vehicles\.first".*not a table'),
        ({"excitation.earthquake": [{}], VELOCITY: [600]}, "product", r"one field contains the other"),
        ({"train.speed": [50.0], "train.speed_kmh": [180.0]}, "product", r"both set the train speed"),
        ({"train..speed": [50.0]}, "product", r'axes\."train\.\.speed": expected a dotted'),
        ({}, "product", r"axes = \{\}: expected a table"),
        ({"train.speed_kmh": [100]}, "zip", r'mode = \'zip\''),
    ],
)
def test_bad_axes_raise_one_line_errors_naming_the_axis(axes, mode, message):
    with pytest.raises(InputError, match=message) as error:
        reduced_sweep(axes, mode=mode)
    assert "\n" not in str(error.value)
    assert str(error.value).startswith("reduced.toml")


def test_bad_sweep_files_raise_one_line_errors(tmp_path):
    with pytest.raises(InputError, match=r"base = 'no_such_case': no such case file.*sect61"):
        sweep_from_dict({"base": "no_such_case", "axes": {VELOCITY: [600]}}, "s.toml", tmp_path)
    with pytest.raises(InputError, match=r"s.toml: 1 invalid field\(s\): runs: unknown key"):
        sweep_from_dict({"runs": 3, "axes": {VELOCITY: [600]}}, "s.toml", tmp_path)
    with pytest.raises(InputError, match=r"figures\.psd_time = -1"):
        sweep_from_dict({"axes": {VELOCITY: [600]}, "figures": {"psd_time": -1}}, "s.toml", tmp_path)
    broken = {**REDUCED_BASE, "grid": {"n_base": 0}}
    with pytest.raises(InputError, match=r"base \(inline \[base\]\).*grid\.n_base = 0"):
        sweep_from_dict({"base": broken, "axes": {VELOCITY: [600]}}, "s.toml", tmp_path)
    # a base file is found relative to the sweep file, and a missing sweep is named
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.toml").write_text(toml_text(REDUCED_BASE))
    (tmp_path / "sub" / "s.toml").write_text(f'base = "mine.toml"\n[axes]\n"{VELOCITY}" = [600, 700]\n')
    assert load_sweep(tmp_path / "sub" / "s.toml").base == REDUCED_BASE
    with pytest.raises(InputError, match=r"no such sweep file; built-in sweeps are .*wave_passage"):
        load_sweep(tmp_path / "absent.toml")


def test_cli_reports_a_bad_axis_on_one_line_with_exit_code_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(sweep_file_text('"train.no_such_field" = [1, 2]'))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and 'axes."train.no_such_field"' in err
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler_is_a_clear_error_not_a_hang(tmp_path):
    # In a subprocess with a hang guard: the error must come from the connection timeout
    # (CONNECT_TIMEOUT_S), well inside the 10 s the issue allows.
    assert task_execution.CONNECT_TIMEOUT_S + task_execution.WORKER_WAIT_S < 10.0
    path = tmp_path / "s.toml"
    path.write_text(sweep_file_text(f'"{VELOCITY}" = [600, 1800]'))
    started = time.perf_counter()
    completed = subprocess.run(
        [sys.executable, "-m", "tbsym", "sweep", str(path), "--out", str(tmp_path / "out"),
         "--scheduler", "tcp://127.0.0.1:9"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    elapsed = time.perf_counter() - started
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler tcp://127.0.0.1:9: cannot connect" in lines[0], completed.stderr
    print(f"unreachable scheduler reported after {elapsed:.1f} s")
    assert not (tmp_path / "out").exists()  # nothing left on disk
    with pytest.raises(InputError, match=r"not a scheduler address.*expected e.g. tcp://host:8786"):
        run_sweep(reduced_sweep({VELOCITY: [600]}), tmp_path / "out2", scheduler="not an address::")


def test_a_scheduler_without_workers_is_a_clear_error(tmp_path, monkeypatch):
    from distributed import LocalCluster

    monkeypatch.setattr(task_execution, "WORKER_WAIT_S", 0.5)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(InputError, match=r"the scheduler has no workers"):
            run_sweep(reduced_sweep({VELOCITY: [600]}), tmp_path / "out", scheduler=cluster.scheduler_address)
    assert not (tmp_path / "out").exists()


def test_without_dask_the_sweep_runs_serially(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` raises ImportError
    run, executor = sweep_execution.choose_executor(None, None, False, 3)
    assert run.executor.serial and "Dask not installed" in executor
    with pytest.raises(InputError, match=r"Dask is not installed"):
        sweep_execution.choose_executor("tcp://127.0.0.1:8786", None, False, 3)


def test_one_sweep_at_a_time_writes_into_a_directory(tmp_path):
    sweep = reduced_sweep({VELOCITY: [600]})
    (tmp_path / "cases").mkdir()
    with sweeps._exclusive(tmp_path):
        with pytest.raises(InputError, match=r"another sweep is writing"):
            run_sweep(sweep, tmp_path, serial=True)


# ---------------------------------------------------------------- running


def _case_results(run):
    return [read_results(directory) for directory in run.directories]


@pytest.mark.slow
def test_a_two_case_sweep_on_a_local_cluster_gives_the_serial_numbers(tmp_path):
    sweep = reduced_sweep({VELOCITY: [600, "inf"]})
    run_sweep(sweep, tmp_path / "serial", serial=True, figures=False)
    cluster = run_sweep(sweep, tmp_path / "dask", workers=2, figures=False)
    assert "LocalCluster, 2 worker" in cluster.executor
    assert sorted(cluster.computed) == sorted(case.name for case in sweep.cases)
    assert {outcome.host for outcome in cluster.outcomes} and all(o.error is None for o in cluster.outcomes)
    a, b = read_sweep(tmp_path / "serial"), read_sweep(tmp_path / "dask")
    for name in ("max_sd", "sd", "psd_at", "time", "omega"):
        np.testing.assert_allclose(b[name].values, a[name].values, rtol=1e-9, atol=0.0, equal_nan=True)
    # t_max jumps between near-equal maxima (a steady irregularity response is flat): compare
    # the serial SD at the cluster's t_max with the maximum instead of the times themselves
    step = np.abs(a["time"].values[:, None, None, :] - b["t_max"].values[..., None]).argmin(axis=-1)
    at_cluster_t_max = np.take_along_axis(a["sd"].values, step[..., None], axis=-1)[..., 0]
    np.testing.assert_allclose(at_cluster_t_max, a["max_sd"].values, rtol=1e-9)
    # the sweep changes nothing but the axis: a direct run of the ve = 600 m/s case agrees
    direct_data = sweep_spec.deep_copy(REDUCED_BASE)
    direct_data["excitation"]["earthquake"]["apparent_velocity"] = 600
    direct = run_pem_case(case_from_dict(direct_data, "direct"))
    sd = np.sqrt(direct.all_variances())
    np.testing.assert_allclose(
        a["sd"].sel(apparent_velocity=600.0).values[..., : direct.time.size], sd, rtol=1e-9, atol=0.0)
    # and wave passage does change the bridge's earthquake response (a lagged input is not uniform)
    bridge = a["max_sd"].sel(source="earthquake", output="bridge_midpoint.vertical_acceleration")
    assert abs(float(bridge.sel(apparent_velocity=600.0) / bridge.sel(apparent_velocity=math.inf)) - 1.0) > 0.05


@pytest.mark.slow
def test_fig13_sweep_obeys_superposition_and_draws_max_sd_against_speed(tmp_path):
    # Three speeds × the three excitation cases of Fig. 13, 1 s each, on a LocalCluster.
    base = {**REDUCED_BASE, "analysis": {"dt": 0.02, "duration": 1.0, "precision": "double"}}
    sweep = reduced_sweep({
        "train.speed_kmh": [150.0, 180.0, 216.0],
        "excitation.sources": [["earthquake"], ["irregularity"], ["earthquake", "irregularity"]],
    }, base=base)
    run = run_sweep(sweep, tmp_path, workers=2)
    dataset = read_sweep(tmp_path)
    assert dataset["max_sd"].dims == ("speed_kmh", "sources", "source", "output")
    assert list(dataset["source"].values) == ["earthquake", "irregularity", "combined"]
    one_source = dataset["max_sd"].sel(sources="earthquake")
    assert np.all(np.isnan(one_source.sel(source="irregularity").values))
    np.testing.assert_array_equal(one_source.sel(source="combined").values, one_source.sel(source="earthquake").values)
    # Eq. 41 across cases: the variance of 'both' is the sum of the one-source cases' variances
    # (same speed, same step: the runs share their time axis and grids)
    for speed in (150.0, 180.0, 216.0):
        at = dataset["sd"].sel(speed_kmh=speed, source="combined")
        both = at.sel(sources="earthquake+irregularity").values ** 2
        parts = at.sel(sources="earthquake").values ** 2 + at.sel(sources="irregularity").values ** 2
        np.testing.assert_allclose(both, parts, rtol=1e-9)
    names = {path.name for path in run.files}
    assert names == {"sweep.nc", "max_sd_vs_speed_kmh_by_sources.png"}
    assert (tmp_path / "figures" / "max_sd_vs_speed_kmh_by_sources.png").read_bytes().startswith(PNG_SIGNATURE)


@pytest.mark.slow
def test_cases_with_different_time_axes_keep_their_own_padded_with_nan(tmp_path):
    sweep = reduced_sweep({"train.speed_kmh": [150.0, 216.0], "analysis.duration": [1.0, 1.6]}, mode="list")
    run = run_sweep(sweep, tmp_path, serial=True)
    dataset = read_sweep(tmp_path)
    assert dataset["sd"].dims == ("case", "source", "output", "step") and dataset["time"].dims == ("case", "step")
    assert list(dataset["speed_kmh"].values) == [150.0, 216.0] and dataset["speed_kmh"].dims == ("case",)
    lengths = []
    for i, directory in enumerate(run.directories):
        own = read_results(directory)
        mine = dataset.isel(case=i)
        nt = own.sizes["time"]
        lengths.append(nt)
        np.testing.assert_array_equal(mine["time"].values[:nt], own["time"].values)
        assert np.all(np.isnan(mine["time"].values[nt:])) and np.all(np.isnan(mine["sd"].values[..., nt:]))
        for source in own["source"].values:
            np.testing.assert_array_equal(mine["sd"].sel(source=source).values[:, :nt], own["sd"].sel(source=source).values)
            np.testing.assert_array_equal(mine["max_sd"].sel(source=source).values, own["max_sd"].sel(source=source).values)
        # the PSD kept is the one of the case's own file at the time it names
        for output in own["output"].values:
            at = float(mine["psd_at_time"].sel(output=output))
            nw = own.sizes["omega"]
            np.testing.assert_array_equal(
                mine["psd_at"].sel(source="combined", output=output).values[:nw],
                own["psd"].sel(source="combined", output=output, psd_time=at).values)
    assert lengths[0] < lengths[1] == dataset.sizes["step"]
    assert {p.name for p in run.files} == {"sweep.nc", "sd_by_speed_kmh.png", "psd_by_speed_kmh.png"}


def _hanging_sweep_script(sweep_path: Path, out: Path, marker: Path, hang_label: str) -> str:
    return textwrap.dedent(f"""
        import time
        from pathlib import Path
        import tbsym.solve.methods.runner as runner
        from tbsym.solve.study.sweep import run_sweep
        from tbsym.solve.study.sweep_spec import load_sweep

        original = runner.run_pem_case

        def run_pem_case(case, progress=None):
            if {hang_label!r} in case.name:
                Path({str(marker)!r}).write_text("started")
                time.sleep(600)  # killed here, mid-case
            return original(case, progress)

        runner.run_pem_case = run_pem_case
        run_sweep(load_sweep({str(sweep_path)!r}), {str(out)!r}, serial=True)
    """)


@pytest.mark.slow
def test_a_killed_sweep_keeps_its_finished_cases_and_the_rerun_computes_only_the_rest(tmp_path, monkeypatch):
    sweep_path = tmp_path / "s.toml"
    sweep_path.write_text(sweep_file_text(f'"{VELOCITY}" = [600, 1200, 1800]'))
    sweep = load_sweep(sweep_path)
    out, marker = tmp_path / "out", tmp_path / "second-case-started"
    process = subprocess.Popen(
        [sys.executable, "-c", _hanging_sweep_script(sweep_path, out, marker, "apparent_velocity=1200")],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert marker.exists(), process.stderr.read().decode() if process.poll() is not None else "no start"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    first, second, third = (out / "cases" / case.name for case in sweep.cases)
    assert sweep_tasks.finished(first, sweep.cases[0].digest)
    assert not (second / "results.nc").exists() and not (third / "results.nc").exists()
    assert not (out / "sweep.nc").exists()
    first_mtime = (first / "results.nc").stat().st_mtime_ns

    computed = []
    original = sweep_execution.run_case_task

    def counting(task):
        computed.append(task.name)
        return original(task)

    monkeypatch.setattr(sweep_execution, "run_case_task", counting)
    run = run_sweep(sweep, out, serial=True, figures=False)
    assert computed == [sweep.cases[1].name, sweep.cases[2].name]
    assert run.skipped == [sweep.cases[0].name] and run.computed == computed
    assert (first / "results.nc").stat().st_mtime_ns == first_mtime
    assert not list((out / "cases").glob(".*tbsym-partial*")) and not list(out.glob("cases/*/.tbsym-partial*"))
    dataset = read_sweep(out)
    assert np.all(np.isfinite(dataset["max_sd"].sel(source="combined").values))
    # a third run computes nothing, and draws the figures of a single numeric axis
    computed.clear()
    again = run_sweep(sweep, out, serial=True)
    assert computed == [] and again.computed == [] and len(again.skipped) == 3
    assert {p.name for p in again.files} == {
        "sweep.nc", "sd_by_apparent_velocity.png", "psd_by_apparent_velocity.png", "max_sd_vs_apparent_velocity.png"}


@pytest.mark.slow
def test_a_failed_case_on_an_existing_cluster_loses_nothing_and_the_fixed_sweep_reuses_the_rest(tmp_path):
    from distributed import LocalCluster

    good, bad, fixed = ["locomotive", "coach"], ["locomotive", "no_such_vehicle"], ["locomotive", "locomotive"]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        failing = reduced_sweep({"train.vehicles": [good, bad]})
        with pytest.raises(SweepFailed, match=r"1 case\(s\) failed.*no_such_vehicle") as failure:
            run_sweep(failing, tmp_path, scheduler=address, figures=False)
        assert [f.label for f in failure.value.failures] == [failing.cases[1].label]
        assert sweep_tasks.finished(tmp_path / "cases" / failing.cases[0].name, failing.cases[0].digest)
        assert not (tmp_path / "sweep.nc").exists()
        kept = (tmp_path / "cases" / failing.cases[0].name / "results.nc").stat().st_mtime_ns

        repaired = reduced_sweep({"train.vehicles": [good, fixed]})
        assert repaired.cases[0].digest == failing.cases[0].digest
        run = run_sweep(repaired, tmp_path, scheduler=address, figures=False)
    assert run.skipped == [repaired.cases[0].name] and run.computed == [repaired.cases[1].name]
    assert "scheduler" in run.executor
    assert (tmp_path / "cases" / repaired.cases[0].name / "results.nc").stat().st_mtime_ns == kept
    assert read_sweep(tmp_path)["case_dir"].values.tolist() == [case.name for case in repaired.cases]


@pytest.mark.slow
def test_cli_runs_lists_and_skips(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(sweep_file_text(f'"{VELOCITY}" = [600, 1800]'))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--serial"]) == 0
    printed = capsys.readouterr()
    assert "wrote" in printed.out and "apparent_velocity" in printed.out and "2 computed, 0 skipped" in printed.err
    assert main(["sweep", str(path), "--out", str(out), "--list"]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert len(listing) == 2 and all(line.startswith("finished") for line in listing)
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    assert (out / "sweep.nc").is_file()
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0"]) == 2


@pytest.mark.slow
def test_a_case_with_both_sources_is_the_merge_of_its_one_source_cases_and_equals_its_own_run(tmp_path):
    # No analysis.dt: each case would take its own step; the one-source cases take the step of
    # the case with both sources (irregularities reach 30 rad/s at 216 km/h, the earthquake 25;
    # prewarped sources, so Δt·ω_max = PREWARPED_STEP_PER_RADIAN), so that case is their merge
    # and is not run at all.
    base = {**REDUCED_BASE, "train": {**REDUCED_BASE["train"], "speed_kmh": 216.0},
            "analysis": {"duration": 1.0, "precision": "double"}}
    sweep = reduced_sweep({"excitation.sources": [["earthquake"], ["irregularity"], ["earthquake", "irregularity"]]},
                          base=base)
    eq, irr, both = sweep.cases
    assert both.parts == (eq.name, irr.name) and eq.parts == irr.parts == ()
    step = PREWARPED_STEP_PER_RADIAN / 30.0
    assert eq.data["analysis"]["dt"] == pytest.approx(step) and irr.data["analysis"]["dt"] == pytest.approx(step)
    assert "dt" not in both.data["analysis"]  # the merged case is the plain case: its digest is shared

    computed = []
    run = run_sweep(sweep, tmp_path, serial=True, on_case=lambda outcome, done, total: computed.append(outcome.label))
    merged = read_results(run.directories[2])
    assert merged.attrs["merged_from"] == f"{eq.name} {irr.name}"

    own = run_pem_case(case_from_dict(both.data, "both"))
    assert own.time[1] - own.time[0] == pytest.approx(step)
    np.testing.assert_array_equal(merged["time"].values, own.time)
    np.testing.assert_allclose(merged["variance"].sel(source=["earthquake", "irregularity"]).values, own.variance,
                               rtol=1e-9, atol=1e-12 * own.variance.max())
    np.testing.assert_allclose(merged["mean"].values, own.mean, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(merged["psd"].sel(source=["earthquake", "irregularity"]).values, own.psd,
                               rtol=1e-9, atol=1e-12 * own.psd.max())
    np.testing.assert_array_equal(merged["omega"].values, own.omega)
    assert merged.attrs["n_columns"] == own.attrs["n_columns"]

    # a re-run finds all three finished; removing the merge recomputes only the merge
    again = run_sweep(sweep, tmp_path, serial=True)
    assert again.computed == [] and len(again.skipped) == 3
    shutil.rmtree(run.directories[2])
    third = run_sweep(sweep, tmp_path, serial=True)
    assert third.computed == [both.name]
