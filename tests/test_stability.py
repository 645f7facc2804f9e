"""Unstable integration (issue 15): Newmark's stability limit against the spectral radius of the
engine's own step, the frequency bound of the coupled model, the refusal of unstable steps and of
γ < ½ before anything runs (``tbsym run``, ``mc``, ``history``, sweep cases), and the one-line
stop of a run that blows up anyway."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import eigvalsh

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import ConstantSystem
from tbsym.solve.engine.newmark_stability import (
    BOUND_CHECK_INTERVAL,
    NonFiniteStateError,
    bounded_displacements,
    newmark_spectral_radius,
    newmark_stability_limit,
)
from tbsym.solve.methods.runner import build_model, displacement_bounds, frequency_bound, natural_modes

# the tiny cases of the issue take coarse steps on purpose
pytestmark = pytest.mark.filterwarnings("ignore:analysis.dt")


# ---------------------------------------------------------------- the limit


def engine_spectral_radius(omega_dt: float, gamma: float, beta: float, damping_ratio: float = 0.0) -> float:
    """Spectral radius of one step of :func:`newmark` itself on ``ü + 2ζω·u̇ + ω²u = 0`` (Δt = 1 s):
    the amplification matrix on (u, u̇) from the two unit initial states."""
    omega = omega_dt
    system = ConstantSystem([[1.0]], [[2.0 * damping_ratio * omega]], [[omega**2]])
    result = newmark(system, [0.0, 1.0], u0=[[1.0, 0.0]], v0=[[0.0, 1.0]], gamma=gamma, beta=beta)
    amplification = np.vstack([result.u, result.v])
    return float(np.max(np.abs(np.linalg.eigvals(amplification))))


CONDITIONAL = [(0.5, 1e-6), (0.5, 1.0 / 12.0), (0.6, 0.2), (0.75, 0.1), (0.9, 0.44)]
UNCONDITIONAL = [(0.5, 0.25), (0.6, 0.3025), (0.6, 0.3), (0.7, 0.36), (1.0, 0.5)]  # 2β ≥ γ ≥ ½


@pytest.mark.parametrize("gamma, beta", CONDITIONAL)
def test_the_closed_form_limit_is_where_the_engines_step_starts_to_grow(gamma, beta):
    limit = newmark_stability_limit(gamma, beta)
    assert limit == pytest.approx(1.0 / math.sqrt(gamma / 2.0 - beta))
    for omega_dt in limit * np.array([0.01, 0.3, 0.9, 0.999]):
        assert engine_spectral_radius(omega_dt, gamma, beta) <= 1.0 + 1e-9
        # viscous damping does not lower the limit
        assert engine_spectral_radius(omega_dt, gamma, beta, damping_ratio=0.1) <= 1.0 + 1e-9
    for omega_dt in limit * np.array([1.001, 1.1, 3.0, 100.0]):
        assert engine_spectral_radius(omega_dt, gamma, beta) > 1.0 + 1e-6
    grid = limit * np.array([0.5, 0.999, 1.001, 2.0])
    assert newmark_spectral_radius(grid, gamma, beta) == pytest.approx(
        [engine_spectral_radius(w, gamma, beta) for w in grid], rel=1e-9)


@pytest.mark.parametrize("gamma, beta", UNCONDITIONAL)
def test_two_beta_at_least_gamma_at_least_a_half_is_stable_at_any_step(gamma, beta):
    assert newmark_stability_limit(gamma, beta) == math.inf
    for omega_dt in np.logspace(-2, 4, 25):
        assert engine_spectral_radius(omega_dt, gamma, beta) <= 1.0 + 1e-9


@pytest.mark.parametrize("gamma, beta", [(0.05, 0.25), (0.4, 0.3), (0.45, 1e-6)])
def test_gamma_below_a_half_grows_at_every_step(gamma, beta):
    for omega_dt in (0.05, 0.5, 1.0, 3.0):
        radius = engine_spectral_radius(omega_dt, gamma, beta)
        assert radius > 1.0
        if omega_dt < newmark_stability_limit(gamma, beta):  # complex roots: ρ² = A₂
            assert radius**2 == pytest.approx(1.0 + (0.5 - gamma) * omega_dt**2 / (1.0 + beta * omega_dt**2))


# ---------------------------------------------------------------- ω_max of the model


def tiny_data(vehicles=("locomotive",), **analysis) -> dict:
    """The issue's case: one locomotive (or a few vehicles), 10 modes, n_base = 5."""
    return {
        "bridge": {"n_modes": 10},
        "train": {"vehicles": list(vehicles), "lead_in": 10.0},
        "grid": {"n_base": 5},
        "analysis": analysis,
    }


def test_the_frequency_bound_is_above_the_coupled_systems_frequencies_at_every_instant():
    model = build_model(case_from_dict(tiny_data(("locomotive", "coach")), "tiny.toml"), assessment=False)
    bound, what = frequency_bound(model)
    system = model.system
    coupled = 0.0
    for t in np.linspace(0.0, model.train.time_to_clear(model.bridge.length), 40):
        matrices = system.matrices(system.contact(t))
        coupled = max(coupled, math.sqrt(eigvalsh(matrices.K, matrices.M)[-1]))
    assert coupled >= natural_modes(model)[0].max() * (1 - 1e-9)  # the coupled system is what counts
    assert coupled <= bound
    assert bound < 1.3 * coupled and "coach" in what


def test_the_displacement_bounds_are_a_kilometre_of_any_bridge_dof():
    model = build_model(case_from_dict(tiny_data(), "tiny.toml"), assessment=False)
    bounds = displacement_bounds(model)
    assert bounds.shape == (model.system.n_dof,)
    assert np.all(bounds[: model.system.n_vehicle_dof] == 1e3)
    peak = np.max(np.abs(model.bridge.mode_shapes * bounds[model.system.n_vehicle_dof:]), axis=0)
    assert peak == pytest.approx(1e3)


# ---------------------------------------------------------------- the engine's bound


def test_the_engine_stops_when_a_displacement_passes_its_bound():
    system = ConstantSystem([[1.0]], [[0.0]], [[9.0]])  # ω = 3 rad/s: Ω = 3 > 2 with β ≈ 0
    t = np.arange(200) * 1.0
    with pytest.raises(NonFiniteStateError, match="grew past the displacement bound") as raised:
        newmark(system, t, u0=[[1e-3]], beta=1e-6, displacement_bound=1e3)
    assert raised.value.dof == 0 and raised.value.time % BOUND_CHECK_INTERVAL == 0
    with bounded_displacements(np.array([1e3])), pytest.raises(NonFiniteStateError, match="DOF 0 reached"):
        newmark(system, t, u0=[[1e-3]], beta=1e-6)
    with pytest.raises(NonFiniteStateError, match="non-finite"):  # unbounded: only the overflow stops it
        newmark(system, np.arange(2000) * 1.0, u0=[[1e-3]], beta=1e-6)
    # γ = ½, β = ¼ keeps the amplitude (ũ, the predictor checked, reaches a few times it at Ω = 3)
    stable = newmark(system, t, u0=[[1e-3]], displacement_bound=1e-2)
    assert abs(stable.u[0, 0]) <= 1e-3 * (1 + 1e-9)
    with pytest.raises(InputError, match="displacement_bound"):
        newmark(system, t, u0=[[1e-3]], displacement_bound=[1.0, 2.0])


# ---------------------------------------------------------------- the CLI (items 1–3 of the issue)


def case_toml(tmp_path: Path, name: str, **analysis) -> Path:
    lines = [f"{key} = {str(value).lower() if isinstance(value, bool) else value}" for key, value in analysis.items()]
    path = tmp_path / f"{name}.toml"
    path.write_text('[bridge]\nn_modes = 10\n[train]\nvehicles = ["locomotive"]\n[grid]\nn_base = 5\n'
                    '[analysis]\n' + "\n".join(lines) + "\n")
    return path


ITEM_1A = {"dt": 0.1, "newmark_beta": 1e-6, "duration": 10}
ITEM_1B = {"dt": 0.05, "newmark_gamma": 0.05, "duration": 40}
ITEM_3 = {"dt": 0.02, "newmark_gamma": 0.05, "duration": 4}


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> Path:
    """A ground-acceleration record (time s, lateral, vertical m/s²) sampled at 0.01 s."""
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    pulse = np.exp(-(((t - 3.0) / 1.5) ** 2))
    path = tmp_path_factory.mktemp("record") / "record.csv"
    rows = ["time,lateral,vertical"] + [f"{a:.4f},{b:.6g},{c:.6g}" for a, b, c in zip(
        t, 0.5 * np.sin(2 * np.pi * 1.5 * t) * pulse, 0.3 * np.sin(2 * np.pi * 2.0 * t) * pulse)]
    path.write_text("\n".join(rows) + "\n")
    return path


def refused(capsys, argv, out: Path, command: str) -> str:
    """Run ``tbsym argv``: exit 2, one line on stderr (the error), no traceback, nothing written."""
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(f"tbsym {command}: error: ")
    assert "Traceback" not in error
    assert not out.exists()
    return error


@pytest.mark.parametrize("command", ["run", "mc"])
def test_item_1_an_unstable_step_is_refused_before_the_run(tmp_path, capsys, command):
    extra = ["--samples", "2", "--seed", "1"] if command == "mc" else []
    out = tmp_path / "out"
    error = refused(capsys, [command, str(case_toml(tmp_path, "beta", **ITEM_1A)), *extra, "--out", str(out)],
                    out, command)
    assert "beta.toml: analysis.dt = 0.1 s is too large for newmark_gamma = 0.5, newmark_beta = 1e-06" in error
    assert "Ω_crit = 1/√(γ/2 − β) = 2 " in error and "95.91 rad/s" in error and "locomotive" in error
    assert "expected analysis.dt <= 0.02085 s, or newmark_beta >= newmark_gamma/2 = 0.25" in error
    error = refused(capsys, [command, str(case_toml(tmp_path, "gamma", **ITEM_1B)), *extra, "--out", str(out)],
                    out, command)
    assert "gamma.toml: analysis.newmark_gamma = 0.05: expected >= 0.5" in error
    assert "allow_negative_numerical_damping = true" in error


def test_item_2_history_refuses_the_unstable_step_and_writes_no_csv(tmp_path, capsys, record):
    out = tmp_path / "out"
    error = refused(capsys, ["history", str(case_toml(tmp_path, "beta", **ITEM_1A)), "--ground-motion",
                             str(record), "--out", str(out)], out, "history")
    assert "analysis.dt = 0.1 s is too large for newmark_gamma = 0.5, newmark_beta = 1e-06" in error
    # without analysis.dt the step is the record's (0.1 s here), and named as what it is
    coarse = tmp_path / "coarse.csv"
    coarse.write_text("time,lateral,vertical\n" + "".join(f"{0.1 * k:.1f},0.1,0.0\n" for k in range(20)))
    error = refused(capsys, ["history", str(case_toml(tmp_path, "default_step", newmark_beta=1e-6, duration=1)),
                             "--ground-motion", str(coarse), "--out", str(out)], out, "history")
    assert "the analysis step Δt = 0.1 s (the largest multiple of the record's step 0.1 s" in error


def test_item_3_gamma_below_a_half_is_refused_naming_the_field(tmp_path, capsys):
    out = tmp_path / "out"
    error = refused(capsys, ["run", str(case_toml(tmp_path, "item3", **ITEM_3)), "--out", str(out)], out, "run")
    assert "item3.toml: analysis.newmark_gamma = 0.05: expected >= 0.5; γ < ½ is negative numerical damping" in error
    assert "over the 200 steps" in error


def test_the_new_key_must_be_a_boolean(tmp_path):
    with pytest.raises(InputError, match=r"analysis\.allow_negative_numerical_damping = 'yes': expected true or false"):
        case_from_dict(tiny_data(allow_negative_numerical_damping="yes"), "tiny.toml")
    assert case_from_dict(tiny_data(allow_negative_numerical_damping=True), "t").allow_negative_numerical_damping
    assert not case_from_dict(tiny_data(), "t").allow_negative_numerical_damping


# ---------------------------------------------------------------- a run that blows up anyway

# γ < ½ allowed: every mode grows by up to ×1.59 per step and passes the displacement bound long
# before the end. Earthquake only, on a coarse grid: a few dozen columns.
ALLOWED_GROWTH = {**ITEM_1B, "allow_negative_numerical_damping": True}


def fast_case_toml(tmp_path: Path, **analysis) -> Path:
    path = case_toml(tmp_path, "growth", **analysis)
    path.write_text(path.read_text() + '[excitation]\nsources = ["earthquake"]\n[excitation.earthquake]\n'
                    'band = [1.0, 40.0]\n[assessment]\nenabled = false\n')
    path.write_text(path.read_text().replace("n_base = 5", "n_base = 5\npoints_per_halfwidth = 0.3"))
    return path


@pytest.mark.parametrize("command", ["run", "mc", "history"])
def test_a_blow_up_stops_the_run_with_one_line_naming_time_dof_and_cause(tmp_path, capsys, recwarn, record,
                                                                          command):
    extra = {"run": [], "mc": ["--samples", "2", "--seed", "1"], "history": ["--ground-motion", str(record)]}[command]
    out = tmp_path / "out"
    assert main([command, str(fast_case_toml(tmp_path, **ALLOWED_GROWTH)), *extra, "--out", str(out), "--quiet"]) == 2
    error = capsys.readouterr().err
    # the warning goes to stderr, or to pytest where a command leaves the showing to the warnings module
    warned = "analysis.newmark_gamma = 0.05 < ½ (allowed by analysis.allow_negative_numerical_damping)"
    assert warned in error or any(warned in str(w.message) for w in recwarn)
    lines = [line for line in error.splitlines() if line.startswith(f"tbsym {command}: error:")]
    assert len(lines) == 1 and "Traceback" not in error and not out.exists()
    assert "grew past the displacement bound at t = " in lines[0] or "became non-finite at t = " in lines[0]
    assert ("vehicle 1 (locomotive)" in lines[0]) or ("bridge mode" in lines[0])
    assert "likely cause: newmark_gamma = 0.05 < ½ amplifies every mode" in lines[0]


# ---------------------------------------------------------------- sweep cases


def test_a_sweep_case_that_cannot_be_integrated_fails_with_a_one_line_outcome(tmp_path):
    from tbsym.solve.study.sweep import SweepFailed, run_sweep
    from tbsym.solve.study.sweep_spec import sweep_from_dict

    base = tiny_data(dt=0.1, duration=10.0)
    base["excitation"] = {"sources": ["earthquake"], "earthquake": {"band": [1.0, 40.0]}}
    base["grid"]["points_per_halfwidth"] = 0.3
    base["assessment"] = {"enabled": False}
    # case 1 refused before it runs (β ≈ 0 at Δt·ω_max = 9.6); case 2 (γ < ½ allowed) blows up
    axes = {"analysis.newmark_gamma": [0.5, 0.05], "analysis.newmark_beta": [1e-6, 0.25],
            "analysis.allow_negative_numerical_damping": [False, True]}
    sweep = sweep_from_dict({"name": "unstable", "base": base, "mode": "list", "axes": axes}, "unstable.toml")
    with pytest.raises(SweepFailed) as raised:
        run_sweep(sweep, tmp_path / "out", serial=True, figures=False)
    by_gamma = {outcome.label.split("_")[1]: outcome for outcome in raised.value.failures}
    refused_case, blown_case = by_gamma["gamma=0.5"], by_gamma["gamma=0.05"]
    assert all("\n" not in outcome.error for outcome in raised.value.failures)
    assert refused_case.error.startswith("InputError: case ") and \
        "analysis.dt = 0.1 s is too large for newmark_gamma = 0.5, newmark_beta = 1e-06" in refused_case.error
    assert blown_case.error.startswith("NonFiniteStateError: state ")
    assert "likely cause: newmark_gamma = 0.05 < ½" in blown_case.error
    assert not list((tmp_path / "out").rglob("results.nc"))


@pytest.mark.parametrize("analysis, phrase", [
    ({"dt": 0.01, "duration": 1e308}, "analysis.duration = 1e+308 s in steps of 0.01 s"),
    ({"dt": 1e-300, "duration": 0.3}, "analysis.duration = 0.3 s in steps of 1e-300 s is 3e+299 steps"),
])
def test_a_run_of_absurdly_many_steps_is_refused_before_anything_is_allocated(tmp_path, capsys, analysis, phrase):
    out = tmp_path / "out"
    error = refused(capsys, ["run", str(case_toml(tmp_path, "long", **analysis)), "--out", str(out)], out, "run")
    assert phrase in error and "expected at most 1000000" in error
