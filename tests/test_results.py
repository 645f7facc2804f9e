"""The on-disk result of `tbsym run` / `tbsym mc`: results.nc round trip, summary.json against an
independent maximum search, atomic writing, the figures, and the errors of read_results."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import tbsym
from tbsym.errors import InputError
from tbsym.solve.io import figures, results
from tbsym.solve.io.results import PSD_CONVENTION, RandomResponse, read_results, to_dataset, write_results

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SOURCES = ("earthquake", "irregularity")
OUTPUTS = ("locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement", "locomotive.roll")
UNITS = ("m/s^2", "m", "rad")
CASE_TEXT = '[train]\nspeed = 180.0  # km/h, "Sect. 6.1"\nname = "China-Star é"\n'


def synthetic_pem(nt: int = 161, n_omega: int = 23, seed: int = 3) -> RandomResponse:
    """A PEM-shaped response with every dimension a different length (a transposed axis cannot
    pass) and a bump per source and output at its own time, so each maximum is somewhere else."""
    rng = np.random.default_rng(seed)
    time = np.linspace(0.0, 8.0, nt)
    centres = rng.uniform(1.0, 7.0, (len(SOURCES), len(OUTPUTS), 1))
    scales = np.array([1.0, 1e-6, 1e-3])[np.newaxis, :, np.newaxis] ** 2
    variance = scales * (0.1 + np.exp(-(((time - centres) / 0.8) ** 2))) * rng.uniform(0.5, 2.0, centres.shape)
    omega = np.linspace(0.1, 60.0, n_omega)
    psd_time = time[::20]
    psd = rng.uniform(0.0, 1.0, (len(SOURCES), len(OUTPUTS), n_omega, psd_time.size))
    mean = rng.normal(size=(len(OUTPUTS), nt))
    return RandomResponse(
        time=time, sources=SOURCES, outputs=OUTPUTS, units=UNITS, variance=variance, mean=mean,
        method="pem", omega=omega, psd_time=psd_time, psd=psd, case_text=CASE_TEXT, wall_time_s=12.5,
        attrs={
            "columns_per_step": 4321,
            "grid": {"n_omega": n_omega, "refined": True},
            "flag": True,
            "dt/omega_max": 0.25,
        },
    )


def synthetic_monte_carlo(base: RandomResponse, seed: int = 2**40 + 7) -> RandomResponse:
    variances = base.all_variances()
    sd = np.sqrt(variances)
    return RandomResponse(
        time=base.time, sources=base.sources, outputs=base.outputs, units=base.units,
        variance=base.variance, mean=base.mean, method="monte_carlo", n_samples=500, seed=seed,
        sd_lower=0.9 * sd, sd_upper=1.1 * sd,
        attrs={"confidence_level": 0.95, "confidence_method": "chi-square"},
    )


@pytest.fixture(scope="module")
def pem_response() -> RandomResponse:
    return synthetic_pem()


@pytest.fixture(scope="module")
def pem_directory(tmp_path_factory, pem_response):
    directory = tmp_path_factory.mktemp("pem") / "out" / "run"  # parents created too
    write_results(pem_response, directory)
    return directory


def test_round_trip_keeps_values_coordinates_units_and_attributes(pem_directory, pem_response):
    dataset = read_results(pem_directory)
    assert list(dataset["source"].values) == [*SOURCES, "combined"]
    assert list(dataset["output"].values) == list(OUTPUTS)
    assert list(dataset["unit"].values) == list(UNITS)
    np.testing.assert_array_equal(dataset["time"].values, pem_response.time)
    np.testing.assert_array_equal(dataset["omega"].values, pem_response.omega)
    np.testing.assert_array_equal(dataset["psd_time"].values, pem_response.psd_time)
    np.testing.assert_array_equal(dataset["mean"].values, pem_response.mean)
    for index, source in enumerate(SOURCES):
        np.testing.assert_array_equal(dataset["variance"].sel(source=source).values, pem_response.variance[index])
        np.testing.assert_array_equal(dataset["psd"].sel(source=source).values, pem_response.psd[index])
        sd = dataset["sd"].sel(source=source).values
        np.testing.assert_allclose(sd**2, pem_response.variance[index], rtol=1e-14)

    # Eq. 41: independent sources add in variance and in PSD.
    combined_variance = pem_response.variance[0] + pem_response.variance[1]
    np.testing.assert_allclose(dataset["variance"].sel(source="combined").values, combined_variance, rtol=1e-15)
    np.testing.assert_allclose(dataset["sd"].sel(source="combined").values, np.sqrt(combined_variance), rtol=1e-15)
    np.testing.assert_allclose(
        dataset["psd"].sel(source="combined").values, pem_response.psd[0] + pem_response.psd[1], rtol=1e-15
    )
    assert dataset["psd"].dims == ("source", "output", "omega", "psd_time")
    assert dataset["sd"].dims == ("source", "output", "time")

    attrs = dataset.attrs
    assert attrs["tbsym_version"] == tbsym.__version__
    assert attrs["psd_convention"] == PSD_CONVENTION
    assert attrs["method"] == "pem"
    assert attrs["case_toml"] == CASE_TEXT
    assert attrs["wall_time_s"] == 12.5
    assert attrs["columns_per_step"] == 4321
    assert json.loads(attrs["grid"]) == {"n_omega": 23, "refined": True}
    assert attrs["flag"] == 1
    assert attrs["dt_omega_max"] == 0.25  # netCDF names cannot hold '/'
    assert dataset["time"].attrs["units"] == "s" and dataset["omega"].attrs["units"] == "rad s-1"


def test_summary_maxima_equal_an_independent_search(pem_directory, pem_response):
    document = json.loads((pem_directory / "summary.json").read_text(encoding="utf-8"))
    assert document["method"] == "pem" and document["wall_time_s"] == 12.5
    assert document["sources"] == list(SOURCES)
    assert document["attrs"]["grid"] == {"n_omega": 23, "refined": True}
    assert document["attrs"]["dt/omega_max"] == 0.25
    for output_index, (name, unit) in enumerate(zip(OUTPUTS, UNITS)):
        entry = document["outputs"][name]
        # A plain loop over the raw variances, independent of the array code under test.
        best_sd, best_time = -1.0, None
        for step, time in enumerate(pem_response.time):
            earthquake, irregularity = pem_response.variance[:, output_index, step]
            sd = float(earthquake + irregularity) ** 0.5
            if sd > best_sd:
                best_sd, best_time = sd, float(time)
        assert entry["unit"] == unit
        assert entry["max_sd"] == pytest.approx(best_sd, rel=1e-14)
        assert entry["t_max"] == best_time
        for source_index, source in enumerate(SOURCES):
            curve = pem_response.variance[source_index, output_index]
            assert entry["max_sd_by_source"][source] == pytest.approx(float(curve.max()) ** 0.5, rel=1e-14)
            assert entry["t_max_by_source"][source] == float(pem_response.time[int(curve.argmax())])


PEM_FIGURES = ["psd_bridge.png", "psd_map_bridge.png", "psd_map_vehicles.png", "psd_vehicles.png",
               "sd_bridge.png", "sd_vehicles.png"]


def test_figures_are_png_files_one_per_group(pem_directory):
    for name in PEM_FIGURES:
        content = (pem_directory / name).read_bytes()
        assert content.startswith(PNG_SIGNATURE) and len(content) > 10_000
    assert sorted(path.name for path in pem_directory.iterdir()) == sorted(PEM_FIGURES + ["results.nc",
                                                                                          "summary.json"])


def test_plot_psd_uses_the_nearest_kept_time_and_plot_sd_overlays(tmp_path, pem_directory):
    dataset = read_results(pem_directory)
    kept = dataset["psd_time"].values
    requested = kept[2] + 0.4 * (kept[3] - kept[2])
    used = figures.plot_psd(dataset, OUTPUTS[:2], requested, tmp_path / "psd.png")
    assert used == kept[2]
    figures.plot_sd([dataset, dataset], OUTPUTS, tmp_path / "overlay.png", labels=["PEM", "again"])
    for name in ("psd.png", "overlay.png"):
        assert (tmp_path / name).read_bytes().startswith(PNG_SIGNATURE)
    with pytest.raises(InputError, match="'nowhere.lateral_acceleration'"):
        figures.plot_sd(dataset, ["nowhere.lateral_acceleration"], tmp_path / "bad.png")


def test_monte_carlo_result_keeps_samples_seed_and_band_and_has_no_psd(tmp_path, pem_response):
    directory = tmp_path / "run"
    write_results(pem_response, directory)  # an earlier PEM result in the same directory
    monte_carlo = synthetic_monte_carlo(pem_response)
    write_results(monte_carlo, directory, overwrite=True)
    # the earlier PEM result's PSD figures are gone: a Monte Carlo result keeps no PSD
    assert sorted(path.name for path in directory.iterdir()) == ["results.nc", "sd_bridge.png", "sd_vehicles.png",
                                                                 "summary.json"]

    dataset = read_results(directory)
    assert dataset.attrs["method"] == "monte_carlo"
    assert dataset.attrs["n_samples"] == 500
    assert dataset.attrs["seed"] == 2**40 + 7  # beyond netCDF3's 32-bit integers
    assert dataset.attrs["confidence_level"] == 0.95 and dataset.attrs["confidence_method"] == "chi-square"
    assert "psd" not in dataset and "omega" not in dataset.dims
    np.testing.assert_array_equal(dataset["sd_lower"].values, monte_carlo.sd_lower)
    np.testing.assert_array_equal(dataset["sd_upper"].values, monte_carlo.sd_upper)
    document = json.loads((directory / "summary.json").read_text())
    assert document["seed"] == 2**40 + 7 and document["n_samples"] == 500
    assert document["confidence_method"] == "chi-square"


def test_a_joint_ensemble_variance_replaces_the_sum(pem_response):
    joint = 0.7 * pem_response.variance.sum(axis=0)
    response = RandomResponse(
        time=pem_response.time, sources=SOURCES, outputs=OUTPUTS, units=UNITS, variance=pem_response.variance,
        mean=pem_response.mean, method="monte_carlo", combined_variance=joint,
    )
    dataset = to_dataset(response)
    np.testing.assert_array_equal(dataset["variance"].sel(source="combined").values, joint)
    assert "ensemble" in dataset.attrs["combined_rule"]


def _fail(*args, **kwargs):
    raise RuntimeError("figure step failed")


def test_failure_midway_leaves_a_new_directory_uncreated(tmp_path, monkeypatch, pem_response):
    monkeypatch.setattr(figures, "plot_psd", _fail)  # after sd.png is already on disk
    with pytest.raises(RuntimeError, match="figure step failed"):
        write_results(pem_response, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_failure_midway_leaves_an_existing_result_untouched(tmp_path, monkeypatch, pem_response):
    directory = tmp_path / "run"
    write_results(pem_response, directory)
    before = {path.name: path.read_bytes() for path in directory.iterdir()}

    monkeypatch.setattr(figures, "plot_psd", _fail)
    with pytest.raises(RuntimeError):
        write_results(synthetic_pem(seed=11), directory, overwrite=True)
    assert {path.name: path.read_bytes() for path in directory.iterdir()} == before
    assert [path.name for path in tmp_path.iterdir()] == ["run"]


def test_interrupt_while_writing_results_nc_leaves_nothing(tmp_path, monkeypatch, pem_response):
    def interrupted_write(self, path, *args, **kwargs):
        with open(path, "wb") as handle:
            handle.write(b"CDF\x02 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted_write)
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine")
    for directory in (tmp_path / "new", existing):
        with pytest.raises(KeyboardInterrupt):
            write_results(pem_response, directory)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["existing"]
    assert [path.name for path in existing.iterdir()] == ["notes.txt"]


def test_read_results_errors_name_the_directory(tmp_path):
    with pytest.raises(InputError, match="no such directory"):
        read_results(tmp_path / "missing")
    with pytest.raises(InputError, match="no results.nc"):
        read_results(tmp_path)
    (tmp_path / "results.nc").write_bytes(b"not a netCDF file at all")
    with pytest.raises(InputError, match="not a readable netCDF file"):
        read_results(tmp_path)
    xr.Dataset({"x": ("time", np.arange(3.0))}).to_netcdf(tmp_path / "results.nc", engine="scipy")
    with pytest.raises(InputError, match="not a tbsym result") as caught:
        read_results(tmp_path)
    assert "\n" not in str(caught.value)


def test_write_results_into_a_file_path_is_an_input_error(tmp_path, pem_response):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        write_results(pem_response, target)


def test_malformed_response_is_refused(pem_response):
    with pytest.raises(ValueError, match="variance has shape"):
        RandomResponse(time=pem_response.time, sources=SOURCES, outputs=OUTPUTS, units=UNITS,
                       variance=pem_response.variance[:, :, 1:], mean=pem_response.mean, method="pem")
    with pytest.raises(ValueError, match="reserved"):
        RandomResponse(time=pem_response.time, sources=("combined", "irregularity"), outputs=OUTPUTS, units=UNITS,
                       variance=pem_response.variance, mean=pem_response.mean, method="pem")
    with pytest.raises(ValueError, match="negative"):
        RandomResponse(time=pem_response.time, sources=SOURCES, outputs=OUTPUTS, units=UNITS,
                       variance=-pem_response.variance, mean=pem_response.mean, method="pem")
    with pytest.raises(ValueError, match="confidence_level"):
        sd = np.sqrt(pem_response.all_variances())
        RandomResponse(time=pem_response.time, sources=SOURCES, outputs=OUTPUTS, units=UNITS,
                       variance=pem_response.variance, mean=pem_response.mean, method="monte_carlo",
                       sd_lower=sd, sd_upper=sd)


def test_importing_the_results_module_loads_neither_xarray_nor_matplotlib():
    code = "import sys, tbsym.solve.io.results, tbsym.solve.io.figures, tbsym.solve.io.compare; " \
           "print(sorted(m for m in ('xarray', 'matplotlib', 'sympy') if m in sys.modules))"
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert completed.stdout.strip() == "[]"
    assert results.RESULTS_FILE == "results.nc"
