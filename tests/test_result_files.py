"""Every netCDF file tbsym writes (results.nc of `run` and `mc`, history.nc, sweep.nc), made by the
commands on a tiny case and opened through two independent readers (xarray's h5netcdf and netCDF4
engines): CF-1.10 global attributes, `units` and `long_name` on every variable and coordinate
(units that UDUNITS reads and that follow from each output's unit), the unit as a coordinate
along `output`, strings stored as strings, typed attributes, compression, no fill value on
coordinates, and files of earlier tbsym versions (netCDF3) still read."""

from __future__ import annotations

import json
import re
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import tbsym
from tbsym.cli import main
from tbsym.solve.io.netcdf_files import psd_unit, udunits, unit_power
from tbsym.solve.io.results import read_results

ENGINES = ("h5netcdf", "netcdf4")
OUTPUTS = ("locomotive.lateral_acceleration", "locomotive.roll_displacement", "bridge_midpoint.vertical_displacement")
ONE_OUTPUT = 'names = ["locomotive.lateral_acceleration"]'
TINY_CASE = (Path(__file__).parent / "data" / "tiny.toml").read_text().replace(
    ONE_OUTPUT, "names = " + json.dumps(list(OUTPUTS)))
assert all(name in TINY_CASE for name in OUTPUTS)
SEED = 2**62 + 3  # beyond 32 bits: must stay an integer
# base symbol -> exponents of (m, s, rad, N) for the dimension check of a UDUNITS string
BASE = {"m": (1, 0, 0, 0), "s": (0, 1, 0, 0), "rad": (0, 0, 1, 0), "N": (0, 0, 0, 1)}
# what the tiny case's outputs are in, written independently of tbsym's unit tables
OUTPUT_DIMENSIONS = {"locomotive.lateral_acceleration": (1, -2, 0, 0), "locomotive.roll_displacement": (0, 0, 1, 0),
                     "bridge_midpoint.vertical_displacement": (1, 0, 0, 0)}

pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")  # the tiny case's coarse step


def dimension(units: str) -> tuple[int, ...]:
    """Exponents of (m, s, rad, N) of a UDUNITS product like "m2 s-3" (an independent reader of
    the product-of-powers form CF uses; anything else fails)."""
    total = np.zeros(4, dtype=int)
    if units == "1":
        return tuple(total)
    for token in units.split(" "):
        match = re.fullmatch(r"(m|s|rad|N)(-?[1-9]\d*)?", token)
        assert match is not None, f"{units!r}: {token!r} is not a UDUNITS power of m, s, rad or N"
        total += int(match.group(2) or 1) * np.array(BASE[match.group(1)])
    return tuple(int(value) for value in total)


def synthetic_files(root: Path) -> dict[str, Path]:
    """The four kinds of file through tbsym's own writers (to_dataset + write_netcdf, the sweep by
    run_sweep over finished cases), with synthetic numbers: seconds, not a run."""
    from tbsym.solve.io import results
    from tbsym.solve.io.netcdf_files import write_netcdf
    from tbsym.solve.methods import history
    from tbsym.solve.study.sweep import run_sweep
    from tbsym.solve.study.sweep_spec import sweep_from_dict
    from tbsym.solve.study.sweep_tasks import DIGEST_ATTRIBUTE

    t = np.linspace(0.0, 1.0, 41)
    omega = np.linspace(0.5, 60.0, 17)
    variance = (1.0 + np.arange(3.0))[None, :, None] * (1.0 + np.sin(3 * t)) ** 2

    def response(method: str, attrs: dict | None = None, scale: float = 1.0):
        common = dict(time=t, sources=("earthquake",), outputs=OUTPUTS, units=("m/s^2", "rad", "m"),
                      variance=scale * variance, mean=np.zeros((3, t.size)), method=method, case_text=TINY_CASE,
                      attrs={"tbsym_version_run": tbsym.__version__, **(attrs or {})})
        if method == "pem":
            return results.RandomResponse(**common, omega=omega, psd_time=t[::10],
                                          psd=np.ones((1, 3, omega.size, t[::10].size)))
        sd = np.sqrt(np.concatenate([variance, variance]))
        return results.RandomResponse(**common, n_samples=3, seed=SEED, sd_lower=0.9 * sd, sd_upper=1.1 * sd,
                                      sample_max=np.ones((2, 3, 3)), sample_min=-np.ones((2, 3, 3)),
                                      confidence_level=0.95, confidence_method="chi-square")

    paths = {"run": root / "run" / "results.nc", "mc": root / "mc" / "results.nc",
             "history": root / "history" / "history.nc", "sweep": root / "sweep" / "sweep.nc"}
    for kind in ("run", "mc"):
        paths[kind].parent.mkdir()
        write_netcdf(results.to_dataset(response("pem" if kind == "run" else "monte_carlo")), paths[kind])
    paths["history"].parent.mkdir()
    record = history.HistoryResult(time=t, outputs=OUTPUTS, units=("m/s^2", "rad", "m"),
                                   response=np.cos(t)[None] * [[1.0], [2.0], [3.0]], gravity=np.zeros((3, t.size)),
                                   attrs={"tbsym_version": tbsym.__version__, "ground_motion": "record.csv",
                                          "irregularity": "", "dt_s": 0.025})
    write_netcdf(history.to_dataset(record), paths["history"])
    base = tomllib.loads(TINY_CASE)
    sweep = sweep_from_dict({"name": "tiny_sweep", "base": base, "axes": {
        "excitation.earthquake.apparent_velocity": [600.0, "inf"], "train.speed_kmh": [150.0]}}, "tiny_sweep.toml")
    for k, case in enumerate(sweep.cases):
        folder = paths["sweep"].parent / "cases" / case.name
        folder.mkdir(parents=True)
        write_netcdf(results.to_dataset(response("pem", {DIGEST_ATTRIBUTE: case.digest}, 1.0 + k)),
                     folder / "results.nc")
    assert run_sweep(sweep, paths["sweep"].parent, serial=True, figures=False).computed == []
    return paths


def command_files(root: Path) -> dict[str, Path]:
    """The four kinds of file, written by the commands on the tiny case."""
    case = root / "tiny.toml"
    case.write_text(TINY_CASE)
    record = root / "record.csv"
    t = np.arange(0.0, 0.2 + 1e-9, 0.005)
    record.write_text("time,lateral,vertical\n" + "".join(
        f"{x:.17g},{0.3 * np.sin(9 * x):.17g},{0.1 * np.cos(7 * x):.17g}\n" for x in t))
    sweep = root / "sweep.toml"
    sweep.write_text(f'name = "tiny_sweep"\nbase = "{case}"\n[axes]\n'
                     '"excitation.earthquake.apparent_velocity" = [600.0, "inf"]\n'
                     '"train.speed_kmh" = [150.0]\n')
    assert main(["run", str(case), "--out", str(root / "run"), "--quiet"]) == 0
    assert main(["mc", str(case), "--samples", "3", "--seed", str(SEED), "--out", str(root / "mc"), "--quiet"]) == 0
    assert main(["history", str(case), "--ground-motion", str(record), "--out", str(root / "history"),
                 "--quiet"]) == 0
    assert main(["sweep", str(sweep), "--out", str(root / "sweep"), "--serial"]) == 0
    return {"run": root / "run" / "results.nc", "mc": root / "mc" / "results.nc",
            "history": root / "history" / "history.nc", "sweep": root / "sweep" / "sweep.nc"}


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    return synthetic_files(tmp_path_factory.mktemp("files"))


@pytest.fixture(scope="module")
def commands_written(tmp_path_factory) -> dict[str, Path]:
    return command_files(tmp_path_factory.mktemp("commands"))


def open_with(path: Path, engine: str) -> xr.Dataset:
    with xr.open_dataset(path, engine=engine, decode_times=False) as opened:
        return opened.load()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kind", ["run", "mc", "history", "sweep"])
def test_every_file_is_cf_with_units_and_long_names_through_two_engines(written, kind, engine):
    check_cf_file(written[kind], kind, engine)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["run", "mc", "history", "sweep"])
def test_the_files_the_commands_write_are_cf_through_two_engines(commands_written, kind):
    for engine in ENGINES:
        check_cf_file(commands_written[kind], kind, engine)


def check_cf_file(path: Path, kind: str, engine: str) -> None:
    assert path.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"  # netCDF4/HDF5
    dataset = open_with(path, engine)

    attrs = dataset.attrs
    assert attrs["Conventions"] == "CF-1.10"
    assert attrs["source"].startswith(f"tbsym {tbsym.__version__}")
    assert "10.1016/j.engstruct.2011.07.018" in attrs["references"] and "Engineering Structures" in attrs["references"]
    assert attrs["title"] and "tbsym" in attrs["history"]
    assert not re.search(r"\d{4}-\d{2}-\d{2}|\d{2}:\d{2}", attrs["history"])  # no wall clock
    assert attrs["tbsym_version"] == tbsym.__version__
    assert not [name for name in attrs if "version" in name and name != "tbsym_version"]  # one version

    assert set(dataset["unit"].dims) == {"output"} and "unit" in dataset.coords
    output_dims = {str(o): OUTPUT_DIMENSIONS[str(o)] for o in dataset["output"].values}
    for name, variable in dataset.variables.items():
        assert variable.attrs.get("long_name"), f"{kind}: {name} has no long_name"
        is_text = variable.dtype.kind in "OUS"
        if is_text:
            assert all(isinstance(value, str) for value in variable.values.ravel()), f"{kind}: {name} not strings"
            assert "units" not in variable.attrs
            continue
        if "units" in variable.attrs:
            units = variable.attrs["units"]
            if name in ("time", "t_max", "psd_time", "psd_at_time", "wall_time_s"):
                assert units == "s", f"{kind}: {name} in {units!r}"
            elif name in ("omega",):
                assert units == "rad s-1"
            elif name == "speed_kmh":
                assert units == "km h-1"
            elif name == "apparent_velocity":
                assert units == "m s-1"
        else:
            # a variable along output whose outputs differ in unit names the coordinate holding them
            holder = variable.attrs["units_coordinate"]
            assert holder in dataset.coords and dataset[holder].dims == ("output",), f"{kind}: {name}"
            assert "output" in variable.dims and len(set(map(str, dataset[holder].values))) > 1
    for output, expected in output_dims.items():
        unit = str(dataset["unit"].sel(output=output).values)
        assert dimension(udunits(unit)) == expected
        # the mean, SD, PSD of this output carry its unit through the coordinates
        selected = dataset.sel(output=output)
        first = "response" if kind == "history" else ("max_sd" if kind == "sweep" else "sd")
        assert str(selected[first]["unit"].values) == unit  # kept by .sel: a coordinate
        if "psd_unit" in dataset.coords:
            assert dimension(str(dataset["psd_unit"].sel(output=output).values)) == tuple(
                2 * e + (1 if i == 1 else 0) for i, e in enumerate(expected))  # unit² per rad/s = unit² s
        if "variance_unit" in dataset.coords:
            assert dimension(str(dataset["variance_unit"].sel(output=output).values)) == tuple(2 * e for e in expected)

    if kind in ("run", "mc"):
        assert list(dataset["source"].values) == ["earthquake", "combined"]
        assert list(dataset["output"].values) == list(OUTPUTS)
    if kind == "mc":
        assert attrs["seed"] == SEED and np.issubdtype(type(attrs["seed"]), np.integer)
        assert attrs["n_samples"] == 3 and np.issubdtype(type(attrs["n_samples"]), np.integer)
    if kind == "sweep":
        assert dataset["apparent_velocity"].attrs["field"] == "excitation.earthquake.apparent_velocity"
        assert list(dataset["apparent_velocity"].values) == [600.0, np.inf]


@pytest.mark.parametrize("kind", ["run", "mc", "history", "sweep"])
def test_data_are_compressed_strings_variable_length_and_coordinates_without_fill_value(written, kind):
    import h5py

    with h5py.File(written[kind], "r") as handle:
        for name, item in handle.items():
            if not isinstance(item, h5py.Dataset) or item.dtype.kind == "O" or item.size < 2:
                continue
            is_dimension = item.attrs.get("CLASS") == b"DIMENSION_SCALE"
            if not is_dimension:
                assert item.compression == "gzip" and item.shuffle, f"{kind}: {name} not compressed"
        for name in ("output", "unit"):
            assert h5py.check_string_dtype(handle[name].dtype) is not None, f"{kind}: {name}"
            assert h5py.check_string_dtype(handle[name].dtype).length is None  # variable length
        for name in open_with(written[kind], "h5netcdf").coords:
            assert "_FillValue" not in handle[name].attrs, f"{kind}: coordinate {name} has a _FillValue"


def test_the_same_result_written_twice_a_second_apart_is_byte_identical(written, tmp_path):
    from tbsym.solve.io.netcdf_files import write_netcdf

    dataset = read_results(written["mc"].parent)
    dataset.attrs.pop("wall_time_s")
    write_netcdf(dataset, tmp_path / "a.nc")
    time.sleep(1.1)  # an HDF5 object time stamp would differ now
    write_netcdf(dataset, tmp_path / "b.nc")
    assert (tmp_path / "a.nc").read_bytes() == (tmp_path / "b.nc").read_bytes()


def test_udunits_forms_follow_from_the_units_by_exponent_arithmetic():
    assert [udunits(u) for u in ("m/s^2", "m²/s³", "1/s", "rad", "N", "km/h", "1")] == \
        ["m s-2", "m2 s-3", "s-1", "rad", "N", "km h-1", "1"]
    assert unit_power("m/s^2", 2) == "m2 s-4" and unit_power("rad", 2) == "rad2"
    # the acceleration PSD per rad/s of the issue; the radian of omega is dimensionless
    assert psd_unit("m/s^2") == "m2 s-3" and psd_unit("m") == "m2 s" and psd_unit("m/s") == "m2 s-1"


def test_a_netcdf3_result_of_an_earlier_tbsym_still_reads(written, tmp_path):
    """Earlier versions wrote netCDF3 with `unit` a data variable; readers take both."""
    current = read_results(written["run"].parent)
    earlier = current.reset_coords(["unit", "variance_unit", "psd_unit"]).drop_vars(["variance_unit", "psd_unit"])
    earlier.attrs = {key: value for key, value in current.attrs.items() if key != "wall_time_s"}
    folder = tmp_path / "earlier"
    folder.mkdir()
    earlier.to_netcdf(folder / "results.nc", engine="scipy")
    again = read_results(folder)
    assert list(again["unit"].values) == list(current["unit"].values)
    np.testing.assert_array_equal(again["sd"].values, current["sd"].values)
    assert main(["compare", str(folder), str(written["run"].parent)]) == 0
