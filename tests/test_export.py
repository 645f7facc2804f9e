"""`tbsym export DIR -o OUT`: long-format CSV files whose numbers read back as exactly the netCDF
numbers (round trip), whose headers name the columns and units, and the error contract (one line,
exit code 2, nothing written)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.solve.io import csv_export
from tbsym.errors import InputError
from tbsym.solve.io.netcdf_files import write_netcdf
from tbsym.solve.io.results import RandomResponse, read_results, to_dataset
from tbsym.solve.methods.history import HistoryResult
from tbsym.solve.methods.history import to_dataset as history_dataset

SOURCES = ("earthquake", "ground, lateral \"A\"")  # a comma and quotes: CSV quoting must hold
OUTPUTS = ("locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement")
UNITS = ("m/s^2", "m")


def response(method: str = "pem") -> RandomResponse:
    """Values with full 17-digit mantissas (random), so a rounded export cannot pass."""
    rng = np.random.default_rng(11)
    time = np.cumsum(rng.uniform(0.01, 0.02, 23))
    variance = rng.uniform(0.1, 2.0, (2, 2, time.size)) * np.array([1.0, 1e-8])[None, :, None]
    common = dict(time=time, sources=SOURCES, outputs=OUTPUTS, units=UNITS, variance=variance,
                  mean=rng.normal(size=(2, time.size)), method=method)
    if method == "pem":
        omega = np.sort(rng.uniform(0.1, 40.0, 7))
        return RandomResponse(**common, omega=omega, psd_time=time[::5], psd=rng.uniform(0, 1, (2, 2, 7, 5)))
    sd = np.sqrt(np.concatenate([variance, variance.sum(axis=0, keepdims=True)]))
    return RandomResponse(**common, n_samples=4, seed=9, sd_lower=sd * rng.uniform(0.8, 0.9, sd.shape),
                          sd_upper=sd * rng.uniform(1.1, 1.2, sd.shape), confidence_level=0.95,
                          confidence_method="chi-square")


def result_directory(root: Path, method: str = "pem") -> Path:
    folder = root / method
    folder.mkdir()
    write_netcdf(to_dataset(response(method)), folder / "results.nc")
    return folder


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def numbers(rows: list[list[str]], column: int) -> np.ndarray:
    return np.array([float(row[column]) for row in rows])


def test_pem_export_round_trips_sd_max_sd_mean_and_psd_exactly(tmp_path, capsys):
    directory = result_directory(tmp_path)
    out = tmp_path / "csv"
    assert main(["export", str(directory), "--csv", "-o", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["max_sd.csv", "mean.csv", "psd.csv", "sd.csv"]
    assert f"wrote {out}/psd.csv (" in capsys.readouterr().out
    dataset = read_results(directory)
    nt = dataset.sizes["time"]

    header, rows = read_csv(out / "sd.csv")
    assert header == ["source", "output", "unit", "time [s]", "sd [unit]"]
    assert len(rows) == 3 * 2 * nt  # two sources and combined
    for k, (source, output) in enumerate((s, o) for s in [*SOURCES, "combined"] for o in OUTPUTS):
        block = rows[k * nt:(k + 1) * nt]
        assert {(row[0], row[1], row[2]) for row in block} == {(source, output, UNITS[OUTPUTS.index(output)])}
        np.testing.assert_array_equal(numbers(block, 3), dataset["time"].values)
        np.testing.assert_array_equal(numbers(block, 4), dataset["sd"].sel(source=source, output=output).values)

    header, rows = read_csv(out / "max_sd.csv")
    assert header == ["source", "output", "unit", "max_sd [unit]", "t_max [s]"]
    for row in rows:
        point = dict(source=row[0], output=row[1])
        assert float(row[3]) == float(dataset["max_sd"].sel(point)) and float(row[4]) == float(dataset["t_max"].sel(point))
    # max_sd is the maximum of the exported SD curve, found here independently
    sd_rows = read_csv(out / "sd.csv")[1]
    for row in rows:
        curve = [float(r[4]) for r in sd_rows if r[0] == row[0] and r[1] == row[1]]
        assert float(row[3]) == max(curve)

    header, rows = read_csv(out / "mean.csv")
    assert header == ["output", "unit", "time [s]", "mean [unit]"]
    np.testing.assert_array_equal(numbers(rows, 3), dataset["mean"].values.ravel())

    header, rows = read_csv(out / "psd.csv")
    assert header == ["source", "output", "psd_unit", "omega [rad/s]", "psd_time [s]", "psd [psd_unit]"]
    assert {row[2] for row in rows if row[1] == OUTPUTS[0]} == {"m2 s-3"}  # (m/s²)² per rad/s
    assert {row[2] for row in rows if row[1] == OUTPUTS[1]} == {"m2 s"}
    for row in rows[:: 7]:
        point = dict(source=row[0], output=row[1], omega=float(row[3]), psd_time=float(row[4]))
        assert float(row[5]) == float(dataset["psd"].sel(point))  # exact coordinates select exactly
    assert len(rows) == dataset["psd"].size
    np.testing.assert_array_equal(np.sort(numbers(rows, 5)), np.sort(dataset["psd"].values.ravel()))


def test_monte_carlo_export_carries_the_band_and_history_export_both_histories(tmp_path, capsys):
    directory = result_directory(tmp_path, "monte_carlo")
    out = tmp_path / "mc_csv"
    assert main(["export", str(directory), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert sorted(os.listdir(out)) == ["max_sd.csv", "mean.csv", "sd.csv"]  # no PSD in Monte Carlo
    header, rows = read_csv(out / "sd.csv")
    assert header[-2:] == ["sd_lower [unit]", "sd_upper [unit]"]
    dataset = read_results(directory)
    for column, name in ((5, "sd_lower"), (6, "sd_upper")):
        np.testing.assert_array_equal(numbers(rows, column), dataset[name].values.ravel())

    rng = np.random.default_rng(5)
    t = np.arange(30) * 0.01
    result = HistoryResult(time=t, outputs=OUTPUTS, units=UNITS, response=rng.normal(size=(2, 30)),
                           gravity=rng.normal(size=(2, 30)), attrs={"tbsym_version": "0", "ground_motion": "x.csv"})
    folder = tmp_path / "history"
    folder.mkdir()
    write_netcdf(history_dataset(result), folder / "history.nc")
    out = tmp_path / "history_csv"
    assert main(["export", str(folder), "-o", str(out), "--json"]) == 0
    assert '"history.csv": 60' in capsys.readouterr().out
    header, rows = read_csv(out / "history.csv")
    assert header == ["output", "unit", "time [s]", "response [unit]", "gravity [unit]"]
    assert [row[1] for row in rows] == ["m/s^2"] * 30 + ["m"] * 30
    np.testing.assert_array_equal(numbers(rows, 2), np.concatenate([t, t]))
    np.testing.assert_array_equal(numbers(rows, 3), result.response.ravel())
    np.testing.assert_array_equal(numbers(rows, 4), result.gravity.ravel())


def test_a_netcdf3_result_of_an_earlier_tbsym_exports_with_its_psd_unit_derived(tmp_path):
    folder = tmp_path / "earlier"
    folder.mkdir()
    old = to_dataset(response()).reset_coords(["unit"]).drop_vars(["variance_unit", "psd_unit"])
    old.to_netcdf(folder / "results.nc", engine="scipy")
    assert main(["export", str(folder), "-o", str(tmp_path / "csv"), "-q"]) == 0
    _, rows = read_csv(tmp_path / "csv" / "psd.csv")
    assert {row[2] for row in rows} == {"m2 s-3", "m2 s"}


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("tbsym export: error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    directory = result_directory(tmp_path)
    out = tmp_path / "out"
    not_result = tmp_path / "plain"
    not_result.mkdir()
    (not_result / "notes.txt").write_text("mine")
    assert main(["export", str(not_result), "-o", str(out)]) == 2
    assert "not a tbsym result directory (no results.nc or history.nc)" in one_line(capsys)
    assert main(["export", str(tmp_path / "missing"), "-o", str(out)]) == 2
    assert "no such directory" in one_line(capsys)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "results.nc").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    assert main(["export", str(broken), "-o", str(out)]) == 2
    assert "not a readable netCDF file" in one_line(capsys)
    assert main(["export", str(not_result / "history.nc"), "-o", str(out)]) == 2
    one_line(capsys)
    assert not out.exists()

    assert main(["export", str(directory), "-o", str(not_result)]) == 2
    assert f"--out {not_result}: exists and is not empty" in one_line(capsys)
    assert os.listdir(not_result) == ["notes.txt"]
    assert main(["export", str(directory), "-o", str(directory / "csv")]) == 2
    assert "inside the result directory" in one_line(capsys)
    assert os.listdir(directory) == ["results.nc"]
    assert main(["export", str(directory), "-o", str(directory / "results.nc")]) == 2
    one_line(capsys)
    with pytest.raises(SystemExit) as caught:  # argparse: -o is required
        main(["export", str(directory)])
    assert caught.value.code == 2
    assert not [name for name in os.listdir(tmp_path) if name.startswith(".")]  # no staging left


def test_a_failure_while_writing_leaves_no_output_directory(tmp_path, monkeypatch):
    directory = result_directory(tmp_path)

    def fail(dataset, folder, psd_times=None):
        (folder / "sd.csv").write_text("half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv_export, "write_results_csv", fail)
    assert main(["export", str(directory), "-o", str(tmp_path / "new" / "csv")]) == 2
    assert sorted(os.listdir(tmp_path)) == ["pem"]  # neither the output nor its parent nor staging


def test_the_reader_of_history_files_names_what_is_missing(tmp_path):
    folder = tmp_path / "history"
    folder.mkdir()
    import xarray as xr

    xr.Dataset({"response": ("time", np.zeros(3))}).to_netcdf(folder / "history.nc", engine="h5netcdf")
    with pytest.raises(InputError, match=r"history\.nc: not a tbsym history result: a netCDF file with no "
                                         r"attribute tbsym_version; no variable time, output, unit, gravity"):
        csv_export.read_result_directory(folder)


def test_psd_time_keeps_the_nearest_kept_times_and_is_checked_before_writing(tmp_path, capsys):
    directory = result_directory(tmp_path)
    kept = read_results(directory)["psd_time"].values
    wanted = [kept[1] + 0.3 * (kept[2] - kept[1]), kept[3], kept[3] + 1e-9]  # the last two: one time
    out = tmp_path / "some"
    assert main(["export", str(directory), "-o", str(out), "-q", *[f"--psd-time={float(t)!r}" for t in wanted]]) == 0
    _, rows = read_csv(out / "psd.csv")
    assert sorted({float(row[4]) for row in rows}) == [kept[1], kept[3]]
    assert len(rows) == 3 * 2 * 7 * 2  # sources + combined, outputs, omegas, two times
    dataset = read_results(directory)
    for row in rows:
        point = dict(source=row[0], output=row[1], omega=float(row[3]), psd_time=float(row[4]))
        assert float(row[5]) == float(dataset["psd"].sel(point))
    for bad, message in ((str(kept[-1] + 1.0), "--psd-time = "), ("soon", "expected a number")):
        assert main(["export", str(directory), "-o", str(tmp_path / "none"), "--psd-time", bad]) == 2
        assert message in one_line(capsys)
    mc = result_directory(tmp_path, "monte_carlo")
    assert main(["export", str(mc), "-o", str(tmp_path / "none"), "--psd-time", "0.1"]) == 2
    assert "keeps no PSD" in one_line(capsys)
    assert not (tmp_path / "none").exists()
