"""What sweeps, reports and comparisons say: an unreadable results.nc or sweep.nc is one line
naming the file; a sweep without [axes] says what is missing; sweep.nc records the sweep file; a
figure the axes leave out is a warning naming the axis and its values; an interrupted sweep on a
local cluster prints only that it was interrupted.

The sweeps here run no case: their cases are written beforehand as finished synthetic results
(recognised by their digest), so only the machinery around the cases runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods import task_execution
from tbsym.solve.io.results import RandomResponse, read_results, to_dataset
from tbsym.solve.io.netcdf_files import write_netcdf
from tbsym.solve.study.sweep import run_sweep
from tbsym.solve.study.sweep_dataset import read_sweep
from tbsym.solve.study.sweep_spec import load_sweep, sweep_from_dict
from tbsym.solve.study.sweep_tasks import DIGEST_ATTRIBUTE
from tbsym.solve.io.toml_writer import toml_text
from tbsym.solve.study.sweep_figures import SweepFigureWarning, figure_notes

REPO = Path(__file__).resolve().parents[1]
VELOCITY = "excitation.earthquake.apparent_velocity"
SPEED = "train.speed_kmh"
BASE = {
    "case": {"name": "reduced"},
    "bridge": {"n_modes": 10},
    "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 180.0, "lead_in": 10.0},
    "excitation": {"sources": ["earthquake"],
                   "earthquake": {"coherence": 0.6, "apparent_velocity": 1000.0, "band": [1.0, 25.0]}},
    "analysis": {"dt": 0.02, "duration": 1.0, "precision": "double"},
    "grid": {"n_base": 6, "points_per_halfwidth": 0.3},
    "outputs": {"names": ["locomotive.lateral_acceleration"]},
}
TIME = np.linspace(0.0, 1.0, 51)
OMEGA = np.linspace(1.0, 25.0, 49)
OUTPUTS = ("locomotive.lateral_acceleration",)


def sweep_text(axes: dict) -> str:
    lines = "\n".join(f'"{path}" = {json.dumps(values)}' for path, values in axes.items())
    return f'name = "messages"\n{toml_text({"base": BASE})}\n[axes]\n{lines}\n'


def synthetic_response(text: str = "", attrs: dict | None = None, scale: float = 1.0) -> RandomResponse:
    bump = scale * np.exp(-(((TIME - 0.5) / 0.2) ** 2))
    return RandomResponse(
        time=TIME, sources=("earthquake",), outputs=OUTPUTS, units=("m/s^2",), variance=bump[None, None] ** 2,
        mean=np.zeros((1, TIME.size)), method="pem", omega=OMEGA, psd_time=TIME[::10],
        psd=np.ones((1, 1, OMEGA.size, TIME[::10].size)), case_text=text, attrs=dict(attrs or {}),
    )


def finished_cases(sweep, out: Path) -> None:
    """Every case of ``sweep`` finished in ``out/cases`` with a synthetic result."""
    for k, case in enumerate(sweep.cases):
        directory = out / "cases" / case.name
        directory.mkdir(parents=True)
        response = synthetic_response(case.text, {DIGEST_ATTRIBUTE: case.digest}, scale=1.0 + k)
        to_dataset(response).to_netcdf(directory / "results.nc", engine="scipy")


def a_sweep(tmp_path: Path, axes: dict, name: str = "out") -> tuple[Path, Path]:
    """A sweep file along ``axes`` and its output directory with every case finished."""
    path = tmp_path / f"{name}.toml"
    path.write_text(sweep_text(axes))
    out = tmp_path / name
    finished_cases(load_sweep(path), out)
    return path, out


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err, err
    return err


# ---------------------------------------------------------------- unreadable files


def _results_bytes(tmp_path: Path, file_format: str = "netCDF4") -> bytes:
    """A whole results.nc as tbsym writes it now (netCDF4/HDF5) or wrote it before (netCDF3)."""
    if file_format == "netCDF4":
        write_netcdf(to_dataset(synthetic_response()), tmp_path / "whole.nc")
    else:
        to_dataset(synthetic_response()).to_netcdf(tmp_path / "whole.nc", engine="scipy")
    return (tmp_path / "whole.nc").read_bytes()


BROKEN = {
    "empty": (lambda whole: b"", "the file is empty"),
    "garbage": (lambda whole: bytes(range(256)) * 12, "it does not begin with a netCDF signature"),
    "truncated": (lambda whole: whole[: len(whole) // 2], "truncated or damaged"),
    "header only": (lambda whole: whole[:40], "truncated or damaged"),
}


@pytest.mark.parametrize("file_format", ["netCDF4", "netCDF3"])
@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_a_broken_results_nc_is_one_line_naming_the_file(tmp_path, capsys, kind, file_format):
    make, reason = BROKEN[kind]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "results.nc").write_bytes(make(_results_bytes(tmp_path, file_format)))
    with pytest.raises(InputError) as caught:
        read_results(broken)
    message = str(caught.value)
    assert message.startswith(f"{broken / 'results.nc'}: not a tbsym result: not a readable netCDF file")
    assert reason in message and "\n" not in message
    assert "pip" not in message and "netcdf4" not in message.lower()

    good = tmp_path / "good"
    good.mkdir()
    to_dataset(synthetic_response()).to_netcdf(good / "results.nc", engine="scipy")
    assert main(["compare", str(broken), str(good)]) == 2
    assert one_error_line(capsys) == f"tbsym compare: error: {message}"


def test_a_netcdf_file_that_is_not_a_result_and_a_folder_without_one(tmp_path, capsys):
    xr.Dataset({"sd": ("time", np.zeros(3))}).to_netcdf(tmp_path / "results.nc", engine="scipy")
    with pytest.raises(InputError, match=r"results\.nc: not a tbsym result: a netCDF file with no attribute "
                                         r"tbsym_result_format; no variable time, source, output, max_sd, t_max, "
                                         r"unit, mean; expected the results\.nc that `tbsym run`") as caught:
        read_results(tmp_path)
    assert "\n" not in str(caught.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["compare", str(empty), str(tmp_path)]) == 2
    assert one_error_line(capsys) == (f"tbsym compare: error: {empty}: no results.nc; expected the --out "
                                      "directory of `tbsym run` or `tbsym mc`")


def test_the_engines_error_stays_chained_and_tbsyms_own_errors_are_not_hidden(tmp_path, monkeypatch):
    (tmp_path / "results.nc").write_bytes(_results_bytes(tmp_path)[:60])
    with pytest.raises(InputError) as caught:
        read_results(tmp_path)
    assert caught.value.__cause__ is not None  # for a Python caller; the CLI prints the one line

    to_dataset(synthetic_response()).to_netcdf(tmp_path / "results.nc", engine="scipy")

    def broken_call(*args, **kwargs):
        raise AttributeError("a bug, not a bad file")

    monkeypatch.setattr(xr, "open_dataset", broken_call)
    with pytest.raises(AttributeError, match="a bug"):
        read_results(tmp_path)


@pytest.mark.parametrize("kind", ["empty", "garbage", "truncated", "foreign", "axes not JSON"])
def test_a_broken_sweep_nc_is_one_line_naming_the_file_in_report_and_sweep(tmp_path, capsys, kind):
    _, out = a_sweep(tmp_path, {VELOCITY: [600, 1200]})
    assert run_sweep(load_sweep(tmp_path / "out.toml"), out, serial=True, figures=False).computed == []
    path = out / "sweep.nc"
    whole = path.read_bytes()
    if kind == "foreign":
        xr.Dataset({"x": ("t", np.zeros(2))}).to_netcdf(path, engine="scipy")
        reason = "a netCDF file with no attribute sweep_name, axes, base_toml; no variable source"
    elif kind == "axes not JSON":
        dataset = read_sweep(out)
        dataset.attrs["axes"] = "apparent_velocity"
        dataset.to_netcdf(path, engine="scipy")
        reason = "its attribute axes = 'apparent_velocity' is not JSON"
    else:
        path.write_bytes(BROKEN[kind][0](whole))
        reason = "not a readable netCDF file (" + BROKEN[kind][1]
    with pytest.raises(InputError) as caught:
        read_sweep(out)
    message = str(caught.value)
    assert message.startswith(f"{path}: not a tbsym sweep result: ") and reason in message, message
    assert "\n" not in message and "pip" not in message

    assert main(["report", str(out)]) == 2
    assert one_error_line(capsys) == f"tbsym report: error: {message}"
    assert not (out / "report.md").exists()


# ---------------------------------------------------------------- sweep files


def test_a_sweep_without_axes_says_which_table_is_missing(tmp_path, capsys):
    with pytest.raises(InputError, match=r'^s\.toml: 1 invalid field\(s\): no \[axes\] table; expected one naming at least one case '
                                         r'field and its values, e\.g\. \[axes\] "train\.speed_kmh" = \[100, 180'):
        sweep_from_dict({"base": BASE}, "s.toml")
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\n{toml_text({"base": BASE})}')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--serial"]) == 2
    assert one_error_line(capsys).startswith(f"tbsym sweep: error: {path}: 1 invalid field(s): no [axes] table")
    assert not (tmp_path / "out").exists()


def test_sweep_nc_records_the_sweep_file_not_a_case(tmp_path):
    path, out = a_sweep(tmp_path, {VELOCITY: [600, 1200, 1800]})
    sweep = load_sweep(path)
    assert sweep.text == path.read_text()
    assert all(case.text.startswith(f"# case {case.label} of the sweep messages") for case in sweep.cases)
    run_sweep(sweep, out, serial=True, figures=False)
    assert read_sweep(out).attrs["sweep_toml"] == path.read_text()


# ---------------------------------------------------------------- figures left out


def test_a_two_by_two_sweep_says_why_it_draws_no_figure_in_sweep_and_report(tmp_path, capsys):
    path, out = a_sweep(tmp_path, {SPEED: [150, 200], VELOCITY: [600, "inf"]})
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    captured = capsys.readouterr()
    speed_note = ('no figure max_sd_vs_speed_kmh_by_apparent_velocity.png: the axis "train.speed_kmh" = [150, 200] '
                  "has 2 finite values; a figure against an axis needs at least 3")
    velocity_note = ("no figure max_sd_vs_apparent_velocity_by_speed_kmh.png: the axis "
                     f'"{VELOCITY}" = [600, inf] has 1 finite value; a figure against an axis needs at least 3')
    assert captured.err.splitlines() == [f"tbsym sweep: warning: {speed_note}",
                                         f"tbsym sweep: warning: {velocity_note}"]
    assert not list((out / "figures").glob("*.png"))
    assert read_sweep(out).attrs["sweep_toml"] == path.read_text()

    assert main(["report", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"tbsym report: warning: {out / 'sweep.nc'}: {speed_note}",
                   f"tbsym report: warning: {out / 'sweep.nc'}: {velocity_note}"]
    assert speed_note in (out / "report.md").read_text()


def test_one_axis_of_two_values_draws_the_curves_and_warns_of_the_max_sd_figure(tmp_path):
    path, out = a_sweep(tmp_path, {VELOCITY: [600, 1200]})
    with pytest.warns(SweepFigureWarning, match=r'no figure max_sd_vs_apparent_velocity\.png: the axis '
                                                r'"excitation\.earthquake\.apparent_velocity" = \[600, 1200\] has 2'):
        run = run_sweep(load_sweep(path), out, serial=True)
    assert {p.name for p in run.files} == {"sweep.nc", "sd_by_apparent_velocity.png", "psd_by_apparent_velocity.png"}


def test_figure_notes_for_three_varying_axes_for_a_sweep_that_varies_nothing_and_for_a_legend_axis(tmp_path):
    _, out = a_sweep(tmp_path, {SPEED: [150, 200], VELOCITY: [600, 1200], "train.lead_in": [10.0, 20.0]})
    run_sweep(load_sweep(tmp_path / "out.toml"), out, serial=True, figures=False)
    assert figure_notes(read_sweep(out)) == [
        "no figures: 3 axes vary (train.speed_kmh, excitation.earthquake.apparent_velocity, train.lead_in); "
        "the figures take one or two varying axes"]
    _, single = a_sweep(tmp_path, {VELOCITY: [600]}, name="single")
    run_sweep(load_sweep(tmp_path / "single.toml"), single, serial=True, figures=False)
    assert figure_notes(read_sweep(single)) == [
        "no figures: no axis has more than one value; the figures compare cases along an axis"]
    # Fig. 14's layout: max SD against the speed, a curve per ve; none against ve is wanted
    _, fig14 = a_sweep(tmp_path, {SPEED: [150, 200, 250], VELOCITY: [600, "inf"]}, name="fig14")
    run_sweep(load_sweep(tmp_path / "fig14.toml"), fig14, serial=True, figures=False)
    assert figure_notes(read_sweep(fig14)) == []


# ---------------------------------------------------------------- interrupting a local cluster


def _blocked_in_this_thread() -> bool:
    return signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def test_an_interrupt_while_held_comes_after_the_block_and_threads_keep_it_blocked():
    seen_by_thread = []
    finished = []
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with task_execution._sigint_held():
            signal.raise_signal(signal.SIGINT)  # pending: blocked in this thread
            thread = threading.Thread(target=lambda: seen_by_thread.append(_blocked_in_this_thread()))
            thread.start()
            thread.join()
            finished.append(True)
    assert finished == [True] and seen_by_thread == [True]
    assert not _blocked_in_this_thread()
    assert signal.getsignal(signal.SIGINT) is handler


def test_ctrl_c_on_a_two_worker_sweep_prints_only_interrupted_and_leaves_no_worker(tmp_path):
    pytest.importorskip("distributed")
    path = tmp_path / "s.toml"
    path.write_text(sweep_text({VELOCITY: [600, 1200]}))
    started = tmp_path / "started"
    started.mkdir()
    # A Dask preload runs in every worker: the case starts, says so with the worker's pid, hangs.
    preload = tmp_path / "hang.py"
    preload.write_text(textwrap.dedent(f"""
        import os, time
        from pathlib import Path
        import tbsym.solve.methods.runner as runner

        def run_pem_case(case, progress=None):
            Path({str(started)!r}, str(os.getpid())).write_text(case.name)
            time.sleep(600)

        runner.run_pem_case = run_pem_case
    """))
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(preload)])}
    process = subprocess.Popen(
        [sys.executable, "-m", "tbsym", "sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "2"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
            workers = [int(p.name) for p in started.iterdir()]
        assert len(workers) == 2, process.communicate(timeout=30)[1].decode() if process.poll() is not None else ""
        os.killpg(process.pid, signal.SIGINT)  # as Ctrl-C at a terminal: to the whole process group
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    lines = err.decode().splitlines()
    assert process.returncode == 130
    assert lines == ["messages: 2 cases, 0 finished already, 2 to run (Dask LocalCluster, 2 worker process(es))",
                     "tbsym sweep: interrupted"], lines
    deadline = time.monotonic() + 10
    alive = workers
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [pid for pid in workers if _alive(pid)]
    for pid in alive:  # never leave one behind, even when the test fails
        os.kill(pid, signal.SIGKILL)
    assert alive == []
    assert not (tmp_path / "out" / "sweep.nc").exists()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as handle:  # a zombie has ended; only its reaping is due
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
