"""Prewarped pseudo excitations: Newmark's recurrence answers a load sampled at the carrier
frequency ω_c = (2/Δt)·arctan(ωΔt/2) with the continuous transfer function at ω itself, at any
step; sampled at ω it answers at the warped (2/Δt)·tan(ωΔt/2)."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.harmonic import carrier_frequency, discrete_frequency, harmonic_steady_state
from tbsym.solve.engine.linear_system import ConstantSystem
from tbsym.solve.methods.analysis import pem
from tbsym.solve.methods.runner import build_model, frequency_grids, psd_times, time_axis


def test_carrier_frequency_inverts_the_recurrence_frequency():
    dt = 0.01
    omega = np.array([1.0, 50.0, 150.0, 1000.0])  # the last beyond Nyquist of the step (π/Δt ≈ 314)
    carrier = carrier_frequency(omega, dt)
    assert np.all(carrier < np.pi / dt)  # every carrier below Nyquist, whatever ω
    np.testing.assert_allclose(discrete_frequency(carrier, dt), omega, rtol=1e-12)
    assert np.array_equal(carrier_frequency(omega, dt, 0.6, 0.3025), omega)  # other schemes: unchanged


@pytest.mark.parametrize("omega_dt", [0.3, 1.0, 2.0])
def test_a_prewarped_harmonic_load_is_answered_by_the_exact_transfer_function(omega_dt):
    omega0, zeta, omega = 10.0, 0.05, 12.0  # near resonance, where the warp matters most
    dt = omega_dt / omega
    M, C, K = np.eye(1), np.array([[2 * zeta * omega0]]), np.array([[omega0**2]])
    exact = 1.0 / (omega0**2 - omega**2 + 2j * zeta * omega0 * omega)  # H(ω) per unit load
    t = np.arange(400) * dt
    amplitudes = {}
    for name, sampled in (("prewarped", carrier_frequency(omega, dt)), ("plain", omega)):
        system = ConstantSystem(M, C, K, loads=lambda time, w=sampled: np.exp(1j * w * time) * np.ones((1, 1)))
        # start in the recurrence's own steady state, as PEM's steady start does
        u0, v0, _ = harmonic_steady_state(M, C, K, np.ones((1, 1)), discrete_frequency(sampled, dt))
        history = []
        newmark(system, t, u0, v0, observe=lambda step, _t, u, v, a: history.append(complex(u[0, 0])))
        amplitudes[name] = np.abs(np.array(history) * np.exp(-1j * sampled * t))
    # stationary from the first step, at |H(ω)| exactly
    np.testing.assert_allclose(amplitudes["prewarped"], abs(exact), rtol=1e-9)
    warped = discrete_frequency(omega, dt)
    plain = 1.0 / abs(omega0**2 - warped**2 + 2j * zeta * omega0 * warped)
    np.testing.assert_allclose(amplitudes["plain"], plain, rtol=1e-9)
    assert abs(plain / abs(exact) - 1.0) > 1e-3 * omega_dt**2  # the warp the prewarping removes


def test_a_vehicle_on_rigid_ground_gets_the_frequency_domain_variance_at_a_coarse_step(small_case):
    """A locomotive that never reaches the bridge is a time-invariant system under the stationary
    irregularity: prewarped PEM started steady is constant in time and equals the frequency-domain
    sum 2·Σ w_k·|H(ω_k)|²·S(ω_k) at any step; without prewarping it carries the step's warp."""
    case = small_case("pem", train__vehicles=["locomotive"], train__lead_in=500.0,
                      excitation__sources=["irregularity"], analysis__dt=0.012, analysis__duration=0.6,
                      outputs__names=["locomotive.vertical_acceleration", "locomotive.roll_displacement"],
                      assessment__enabled=False)
    model = build_model(case)
    grids = list(frequency_grids(model).values())
    with pytest.warns(UserWarning, match="coarse"):  # on purpose: ω_max·Δt = 1.5
        t = time_axis(model, max(g.omega[-1] for g in grids))
    source, grid = model.sources[0], grids[0]
    inputs, node = source.pseudo_inputs(model.system, grid.omega)
    omega = grid.omega[node]
    # frequency domain: the steady state of every column at its own ω, read by the output rows
    from tbsym.solve.methods.problem import TrainBridgeProblem
    from tbsym.solve.model.output_evaluator import OutputEvaluator

    problem = TrainBridgeProblem(model.system, [inputs])
    M, C, K = problem.matrices(0.0)
    u, v, a = harmonic_steady_state(M, C, K, problem.loads(0.0), omega)
    rows = OutputEvaluator(model.system, model.outputs).constant_rows
    y = rows[0] @ u + rows[1] @ v + rows[2] @ a
    expected = 2.0 * np.sum(grid.weights[node] * np.abs(y) ** 2, axis=1)
    runs = {flag: pem(model.system, model.sources, grids, model.outputs, t, psd_times(case, t), prewarp=flag)
            for flag in (True, False)}
    prewarped = runs[True].total_variance()
    np.testing.assert_allclose(prewarped, np.repeat(expected[:, None], t.size, axis=1), rtol=1e-9)
    plain = runs[False].total_variance()
    assert np.max(np.abs(plain[:, -1] / expected - 1.0)) > 5e-4  # the warp (0.07 % here) is gone
