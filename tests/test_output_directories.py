"""Output directories of `tbsym run`, `tbsym mc` and `tbsym history` (issue 15, items 6–10, 18):
refused before computing when they cannot or must not be written, replaced as a whole with
--overwrite, published in one step so that a kill leaves the old or the new complete result,
stale staging folders of killed writes removed, and results.nc free of run-to-run timing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import tbsym
from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.config import case as case_module
from tbsym.solve.io import figures, files
from tbsym.solve.post.assessment_files import write_assessment
from tbsym.solve.methods.history import HistoryResult, write_history
from tbsym.solve.io.results import RandomResponse, read_results, write_results

REPO = Path(__file__).resolve().parents[1]
TINY_CASE = (REPO / "tests" / "data" / "tiny.toml").read_text()

# the tiny case takes coarse steps on purpose
pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


def tiny_case(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_CASE)
    return path


def synthetic(method: str = "pem", wall_time_s: float = 1.5) -> RandomResponse:
    time_s = np.linspace(0.0, 1.0, 11)
    variance = (1.0 + time_s)[np.newaxis, np.newaxis] ** 2
    mean = np.zeros((1, time_s.size))
    if method == "pem":
        omega, psd_time = np.linspace(1.0, 10.0, 4), time_s[::5]
        return RandomResponse(time=time_s, sources=("earthquake",), outputs=("locomotive.roll",), units=("rad",),
                              variance=variance, mean=mean, method="pem", omega=omega, psd_time=psd_time,
                              psd=np.ones((1, 1, omega.size, psd_time.size)), wall_time_s=wall_time_s)
    sd = np.sqrt(np.concatenate([variance, variance]))
    return RandomResponse(time=time_s, sources=("earthquake",), outputs=("locomotive.roll",), units=("rad",),
                          variance=variance, mean=mean, method="monte_carlo", n_samples=4, seed=1,
                          sd_lower=0.9 * sd, sd_upper=1.1 * sd, confidence_level=0.95,
                          confidence_method="chi-square", wall_time_s=wall_time_s)


def earlier_result(directory: Path) -> dict[str, bytes]:
    """An earlier PEM result with an assessment.json, as {name: bytes}."""
    write_results(synthetic(), directory, overwrite=False)
    write_assessment({"method": "pem", "note": "earlier"}, directory)
    return contents(directory)


def contents(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(directory.iterdir())}


def staging_beside(directory: Path) -> list[str]:
    return sorted(path.name for path in directory.parent.iterdir() if path.name.startswith(f".{directory.name}."))


@pytest.fixture
def no_computation(monkeypatch):
    """Fail the test if a command gets as far as loading its case."""
    def refuse(*args, **kwargs):
        raise AssertionError("load_case was called: the output directory was not checked first")

    monkeypatch.setattr(case_module, "load_case", refuse)


COMMANDS = {
    "run": ["run"],
    "mc": ["mc", "--samples", "4", "--seed", "1"],
    "history": ["history", "--irregularity", "profile.csv"],
}


# ------------------------------------------------------------------ refused before computing


@pytest.mark.parametrize("command", COMMANDS)
def test_an_unusable_out_fails_on_one_line_before_the_case_is_loaded(command, tmp_path, capsys, no_computation):
    afile = tmp_path / "afile"
    afile.write_text("mine")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sd.png").write_bytes(b"my own figure")
    (mine / "notes.txt").write_text("my notes")
    result = tmp_path / "result"
    earlier_result(result)
    cases = [
        ("", [], "--out '': an empty path"),
        (str(afile), [], "exists and is not a directory"),
        (str(afile / "sub"), [], "afile is not a directory"),
        ("/proc/tbsym-out", [], "cannot write"),
        (str(mine), ["--overwrite"], "not empty and not a tbsym result (it holds notes.txt)"),
        (str(result), [], "holds an earlier tbsym result; give --overwrite"),
        (str(tmp_path), ["--overwrite"], "not a tbsym result"),
    ]
    before = {path: contents(path) for path in (mine, result)}
    for out, extra, message in cases:
        assert main([*COMMANDS[command], "--out", out, *extra]) == 2, out
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert {path: contents(path) for path in (mine, result)} == before
    assert sorted(path.name for path in tmp_path.iterdir()) == ["afile", "mine", "result"]


def test_the_current_directory_is_refused(tmp_path, monkeypatch, capsys, no_computation):
    earlier_result(tmp_path / "result")
    monkeypatch.chdir(tmp_path / "result")
    assert main(["run", "--out", ".", "--overwrite"]) == 2
    assert "is the current directory" in capsys.readouterr().err


def test_a_foreign_file_with_a_result_name_is_not_a_result(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "results.nc").write_bytes(b"somebody else's netCDF")
    assert files.result_folder_state(folder) == ("foreign", ["results.nc"])
    with pytest.raises(InputError, match="not empty and not a tbsym result"):
        write_results(synthetic(), folder, overwrite=True)
    assert contents(folder) == {"results.nc": b"somebody else's netCDF"}


# ------------------------------------------------------------------ replaced as a whole


def test_overwrite_replaces_an_earlier_result_as_a_whole_and_mc_results_are_reproducible(tmp_path):
    """Same-seed Monte Carlo runs give byte-identical results.nc: the wall time is in summary.json."""
    case_file = tiny_case(tmp_path)
    first, second = tmp_path / "first", tmp_path / "second"
    old = earlier_result(second)
    assert {"psd_vehicles.png", "psd_map_vehicles.png", "assessment.json"} <= set(old)
    assert main(["mc", str(case_file), "--samples", "3", "--seed", "5", "--out", str(first), "--quiet"]) == 0
    assert main(["mc", str(case_file), "--samples", "3", "--seed", "5", "--out", str(second), "--quiet",
                 "--overwrite"]) == 0
    assert sorted(path.name for path in second.iterdir()) == ["results.nc", "sd_vehicles.png", "summary.json"]
    assert (first / "results.nc").read_bytes() == (second / "results.nc").read_bytes()
    assert staging_beside(first) == [] and staging_beside(second) == []

    import h5py

    with h5py.File(second / "results.nc", "r") as handle:
        assert "wall_time_s" not in handle.attrs and "seed" in handle.attrs
    times = [json.loads((folder / "summary.json").read_text())["wall_time_s"] for folder in (first, second)]
    assert all(value > 0 for value in times)
    assert read_results(second).attrs["wall_time_s"] == times[1]  # put back for readers such as sweeps


def test_an_empty_directory_and_a_symlinked_result_are_replaced_where_they_are(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    write_results(synthetic(), empty, overwrite=False)
    assert (empty / "results.nc").is_file()
    real, link = tmp_path / "real", tmp_path / "link"
    earlier_result(real)
    link.symlink_to(real)
    write_results(synthetic("monte_carlo"), link, overwrite=True)
    assert link.is_symlink() and read_results(real).attrs["method"] == "monte_carlo"
    assert not (real / "assessment.json").exists()
    assert staging_beside(real) == [] and staging_beside(link) == []


def test_history_results_follow_the_same_rules(tmp_path):
    result = HistoryResult(time=np.linspace(0.0, 1.0, 5), outputs=("locomotive.roll",), units=("rad",),
                           response=np.zeros((1, 5)), gravity=np.zeros((1, 5)),
                           attrs={"tbsym_version": tbsym.__version__})
    out = tmp_path / "history"
    write_history(result, out)
    assert files.result_folder_state(out) == ("result", [])
    with pytest.raises(InputError, match="give --overwrite"):
        write_history(result, out)
    write_history(result, out, overwrite=True)
    assert sorted(path.name for path in out.iterdir()) == ["history.csv", "history.nc", "history.png"]


def test_a_failure_leaves_no_directory_and_no_parent_it_created(tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise RuntimeError("figure step failed")

    monkeypatch.setattr(figures, "plot_sd", fail)
    with pytest.raises(RuntimeError):
        write_results(synthetic(), tmp_path / "a" / "b" / "out", overwrite=False)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ stale staging folders


def test_a_write_removes_stale_staging_folders_that_no_live_process_owns(tmp_path):
    out = tmp_path / "out"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    tag = files._HOST_TAG
    # a killed writer's, an earlier tbsym's (no owner recorded), a set-aside old result
    stale = [f".out.tbsym-partial-{dead.pid}-{tag}-abc", ".out.tbsym-partial-k2j4_x9q",
             f".out.tbsym-old-{dead.pid}-{tag}-d"]
    # a live process's (pid 1), another host's, another directory's
    kept = [f".out.tbsym-partial-1-{tag}-live", f".out.tbsym-partial-{dead.pid}-0123abcd-elsewhere",
            f".other.tbsym-partial-{dead.pid}-{tag}-x"]
    for name in stale + kept:
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.nc").write_bytes(b"half")
    write_results(synthetic(), out, overwrite=False)
    assert sorted(path.name for path in tmp_path.iterdir()) == sorted(["out", *kept])


# ------------------------------------------------------------------ killed in the gap


def start_held_run(tmp_path, out: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    """`python -m tbsym run` on the tiny case, held just before publishing its result."""
    hold = tmp_path / "held"
    env = {**os.environ, files.HOLD_BEFORE_PUBLISH: str(hold)}
    process = subprocess.Popen(
        [sys.executable, "-m", "tbsym", "run", str(tiny_case(tmp_path)), "--out", str(out), "--quiet", *extra],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    while not hold.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    if not hold.exists():
        process.kill()
        raise AssertionError(f"the run never reached the hold: {process.communicate()[1].decode()}")
    return process, hold


def test_a_kill_before_publishing_leaves_no_result_and_the_next_write_cleans_up(tmp_path):
    out = tmp_path / "out"
    process, _ = start_held_run(tmp_path, out)
    [staging] = staging_beside(out)  # everything staged together, beside the output directory
    assert {"results.nc", "summary.json", "sd_vehicles.png"} <= set(os.listdir(tmp_path / staging))
    process.send_signal(signal.SIGKILL)
    process.communicate()
    assert not out.exists() and staging_beside(out) == [staging]
    write_results(synthetic(), out, overwrite=False)
    assert staging_beside(out) == [] and (out / "results.nc").is_file()


@pytest.mark.parametrize("how", ["SIGKILL", "SIGINT"])
def test_a_kill_before_replacing_an_earlier_result_leaves_it_whole(how, tmp_path):
    out = tmp_path / "out"
    old = earlier_result(out)
    process, _ = start_held_run(tmp_path, out, "--overwrite")
    assert not any(name.startswith(".") for name in os.listdir(out))  # staging never inside
    process.send_signal(getattr(signal, how))
    _, err = process.communicate(timeout=60)
    assert contents(out) == old
    if how == "SIGINT":
        assert process.returncode == 130 and "tbsym run: interrupted" in err.decode()
        assert staging_beside(out) == []
    else:
        assert len(staging_beside(out)) == 1

