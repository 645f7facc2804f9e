"""PEM on the train–bridge system (issue 6): end to end, superposition, limits, steady start."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods.analysis import pem
from tbsym.solve.engine.frequency import uniform_grid
from tbsym.solve.excitation.inputs import GroundInput, TrackInput
from tbsym.solve.excitation.pseudo_inputs import PseudoEarthquake
from tbsym.solve.excitation.sources import EarthquakeSource, IrregularitySource
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.io.results import read_results
from tbsym.solve.methods.runner import build_model, frequency_grids, run_pem_case, time_axis

# small_case (tests/conftest.py): its "pem" table, locomotive + coach, 10 modes, 2 s at Δt = 3.5 ms


@pytest.fixture(scope="module")
def both(small_case):
    return run_pem_case(small_case())


@pytest.mark.slow
def test_superposition_of_sources(small_case, both):
    """SD² with both sources = SD²(earthquake only) + SD²(irregularity only)."""
    eq = run_pem_case(small_case(excitation__sources=["earthquake"]))
    irr = run_pem_case(small_case(excitation__sources=["irregularity"]))
    total = both.variance.sum(axis=0)
    np.testing.assert_allclose(total, eq.variance[0] + irr.variance[0], rtol=1e-10, atol=1e-30)
    assert both.sources == ("earthquake", "irregularity")


def test_single_precision_product_agrees_with_double(small_case, both):
    single = run_pem_case(small_case(analysis__precision="single"))
    scale = np.sqrt(both.variance).max(axis=2, keepdims=True)
    assert np.max(np.abs(np.sqrt(single.variance) - np.sqrt(both.variance)) / scale) < 1e-5
    assert np.max(np.abs(single.mean - both.mean) / np.abs(both.mean).max(axis=1, keepdims=True)) < 1e-4


def test_mean_is_the_gravity_response(small_case, both):
    """The gravity column of the PEM run equals a separate deterministic gravity run."""
    from tbsym.solve.methods.analysis import mean_response

    model = build_model(small_case())
    reference = mean_response(model.system, model.outputs, both.time)
    np.testing.assert_allclose(both.mean, reference, rtol=0, atol=1e-9 * np.abs(reference).max())


@pytest.mark.slow
def test_infinite_velocity_is_uniform_input(small_case):
    uniform = run_pem_case(small_case(excitation__sources=["earthquake"],
                                      excitation__earthquake={"apparent_velocity": "inf"}))
    fast = run_pem_case(small_case(excitation__sources=["earthquake"],
                                   excitation__earthquake={"apparent_velocity": 1e13}))
    np.testing.assert_allclose(fast.variance, uniform.variance, rtol=1e-6, atol=1e-20)
    slow = run_pem_case(small_case(excitation__sources=["earthquake"],
                                   excitation__earthquake={"apparent_velocity": 300.0}))
    assert np.max(np.abs(slow.variance - uniform.variance)) > 0.05 * uniform.variance.max()


def test_zero_intensity_source_contributes_nothing(small_case):
    case = small_case()
    model = build_model(case)
    grid = uniform_grid((1.0, 80.0), 9)
    inputs, node = EarthquakeSource(case.earthquake).pseudo_inputs(model.system, grid.omega)
    silent = PseudoEarthquake(inputs.omega, 0.0 * inputs.foundation_amplitude, inputs.foundation_lag,
                              inputs.modulation, inputs.apparent_velocity)

    class Silent(EarthquakeSource):
        def pseudo_inputs(self, system, omega):
            return silent, node

    t = np.arange(0.0, 1.0, 0.005)
    run = pem(model.system, [Silent(case.earthquake)], [grid], model.outputs, t, [0.5])
    assert run.sources == ("earthquake",) and np.all(run.variance == 0.0)


def test_fast_pseudo_loads_equal_general_path(small_case):
    """The phase-factored PEM loads equal the general input path (the input families' own
    loads from the ground motion of every ground point and the track under every wheelset)."""
    case = small_case(excitation__earthquake={"apparent_velocity": 300.0})
    model = build_model(case)
    eq = EarthquakeSource(case.earthquake).pseudo_inputs(model.system, uniform_grid((1.0, 80.0), 9).omega)[0]
    irr = IrregularitySource(case.irregularity, case.speed).pseudo_inputs(
        model.system, uniform_grid(case.irregularity.time_band(50.0), 9).omega)[0]
    problem = TrainBridgeProblem(model.system, [eq, irr])
    for t in (0.0, 1.3, 6.0, 12.0, 13.5):  # off, entering, on, leaving (wheelsets past the bridge)
        step = problem.at(t)
        general_eq = GroundInput._ground_points(eq, step)  # from foundation and free-field motion
        for fast, general in zip(eq.ground_points(step), general_eq):
            assert np.abs(fast - general).max() <= 1e-12 * np.abs(general).max()
        a, b = irr.loads(step), TrackInput.loads(irr, step)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


def test_steady_start_gives_stationary_vehicle_response(small_case, both):
    """Before the first wheelset reaches the bridge the irregularity SD is constant and equals
    the stationary value 2∫|H(ω)|²S(ω)dω of the vehicle on rigid ground (independent FRF)."""
    case = small_case()
    model = build_model(case)
    t_enter = case.lead_in / case.speed  # first wheelset reaches the bridge
    irr_index = both.sources.index("irregularity")
    out = both.outputs.index("locomotive.vertical_acceleration")
    before = both.time < t_enter - 0.05
    sd = np.sqrt(both.variance[irr_index, out, before])
    assert np.ptp(sd) < 1e-6 * sd.mean()
    # independent stationary value on a fine uniform grid from the vehicle's own FRF
    vehicle = model.train.vehicles[0].matrices
    lags = model.train.wheelset_lag[0]
    grid = uniform_grid(case.irregularity.time_band(case.speed), 4001)
    S = case.irregularity.psd_time(grid.omega, case.speed)  # (nω, 3)
    row = 3  # car-body vertical Z_c
    variance = 0.0
    for k, w in enumerate(grid.omega):
        H = np.linalg.solve(vehicle.Kvv - w**2 * vehicle.Mvv + 1j * w * vehicle.Cvv, np.eye(15))
        for m in range(3):
            r = np.zeros((4, 3), dtype=complex)
            r[:, m] = np.exp(-1j * w * lags)
            force = -(vehicle.Kvw + 1j * w * vehicle.Cvw) @ r.ravel()
            acc = -(w**2) * (H @ force)[row]
            variance += 2 * grid.weights[k] * abs(acc) ** 2 * S[k, m]
    assert sd[0] == pytest.approx(math.sqrt(variance), rel=2e-3)


@pytest.mark.slow
def test_start_from_rest_differs(small_case):
    """Start-from-rest (the option) begins at zero and overshoots (the start-up transient of
    docs/model.md §8); the default steady start does not."""
    rest = run_pem_case(small_case(excitation__sources=["irregularity"], analysis__steady_start=False))
    steady = run_pem_case(small_case(excitation__sources=["irregularity"]))
    out = rest.outputs.index("locomotive.lateral_acceleration")
    assert rest.variance[0, out, 0] == 0.0 and steady.variance[0, out, 0] > 0.0
    ratio = np.sqrt(rest.variance[0, out, :100] / steady.variance[0, out, :100])
    assert np.max(np.abs(ratio - 1.0)) > 0.1


@pytest.mark.slow
def test_default_grid_is_converged_to_one_percent(small_case):
    """Reduced case (one vehicle, six modes): the max SD over time of every output at the default
    grid against a grid with about twice the node density."""
    reduced = {"bridge__n_modes": 6, "train__vehicles": ["locomotive"], "analysis": {"duration": 1.6}}
    base = run_pem_case(small_case(grid={}, **reduced))
    fine = run_pem_case(small_case(grid={"n_base": 120, "points_per_halfwidth": 4.0}, **reduced))
    assert fine.attrs["n_columns"] > 1.8 * base.attrs["n_columns"]
    for source in range(len(base.sources)):
        a = np.sqrt(base.variance[source]).max(axis=1)
        b = np.sqrt(fine.variance[source]).max(axis=1)
        assert np.max(np.abs(a / b - 1)) < 0.01


def test_time_step_follows_highest_frequency(small_case):
    case = small_case()
    model = build_model(case)
    grids = frequency_grids(model)
    omega_max = max(g.omega[-1] for g in grids.values())
    t = time_axis(model, omega_max)
    coarse = small_case(analysis__dt=0.02)
    assert t[1] - t[0] == pytest.approx(0.0035)  # the case's own Δt is kept
    case = small_case(analysis={"duration": 2.0})
    model = build_model(case)
    t = time_axis(model, omega_max)
    # prewarped columns (docs/model.md §11): 1.5/ω_max, shortened to end at the duration
    assert omega_max * (t[1] - t[0]) <= 1.5 and omega_max * (t[1] - t[0]) == pytest.approx(1.5, rel=0.02)
    assert t[-1] == pytest.approx(2.0, rel=1e-12)
    plain = small_case(analysis={"duration": 2.0, "prewarp": False})
    assert omega_max * np.diff(time_axis(build_model(plain), omega_max)[:2])[0] == pytest.approx(0.5, rel=0.01)
    with pytest.warns(UserWarning, match="coarse"):
        time_axis(build_model(coarse), omega_max)


@pytest.mark.slow
def test_run_command_end_to_end(tmp_path, capsys):
    case_file = tmp_path / "small.toml"
    case_file.write_text(
        '[bridge]\nn_modes = 10\n[train]\nvehicles = ["locomotive", "coach"]\n'
        '[analysis]\nduration = 1.5\n[grid]\nn_base = 20\npoints_per_halfwidth = 1.0\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    data = read_results(out)
    for name, row in summary["outputs"].items():
        sd = data["sd"].sel(source="combined", output=name).values
        assert row["max_sd"] == pytest.approx(sd.max()) and row["max_sd"] > 0
    assert {"results.nc", "summary.json", "sd_vehicles.png", "sd_bridge.png", "psd_map_bridge.png",
            "psd_bridge.png"} <= {p.name for p in out.iterdir()}


def test_bad_case_lists_every_field_and_writes_nothing(tmp_path, capsys):
    case_file = tmp_path / "bad.toml"
    case_file.write_text(
        '[train]\nspeed = -3\ncolour = "red"\n[analysis]\ndt = 0\n[grid]\nn_base = []\n'
        '[excitation]\nsources = ["wind"]\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    for fragment in ("train.speed = -3", "train.colour", "analysis.dt = 0", "grid.n_base", "excitation.sources"):
        assert fragment in err
    assert not out.exists()


def test_missing_case_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such case file" in capsys.readouterr().err


def test_unknown_output_point(small_case):
    with pytest.raises(InputError, match="unknown point 'tender'"):
        small_case(outputs={"names": ["tender.lateral_acceleration"]})
